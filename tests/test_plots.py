"""Plots (mjx_bird.viz.plots): each function writes a non-empty PNG; helpers agree with the JAX code.

Uses a synthetic record (qpos0 with a flapping dihedral; one wingbeat in 48 steps), so no MJX step
is compiled.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from mjx_bird.io.record import save_record
from mjx_bird.physics.constants import JOINT_NAMES
from mjx_bird.physics.mjcf import build_mjcf
from mjx_bird.viz import figures, ga_plots, plots

N_STEPS, STEPS_PER_BEAT = 60, 48


@pytest.fixture(scope="module")
def mj():
    return mujoco.MjModel.from_xml_string(build_mjcf())


@pytest.fixture(scope="module")
def rec(mj):
    n = N_STEPS
    theta = np.mod(np.arange(n) * 2 * math.pi / STEPS_PER_BEAT, 2 * math.pi)
    t = np.arange(n) / (1.5 * STEPS_PER_BEAT)
    qpos = np.tile(mj.qpos0, (n, 1))
    qpos[:, 0] = 7.0 * t
    qpos[:, 2] = 10.0 + 0.05 * np.sin(theta)
    pitch = 0.2 * np.sin(theta)  # nose-up about +y is a negative rotation: q = (c, 0, -s, 0)
    qpos[:, 3], qpos[:, 5] = np.cos(pitch / 2), -np.sin(pitch / 2)
    q = np.zeros((n, len(JOINT_NAMES)))
    q[:, 0] = q[:, 6] = -0.7 * np.sin(theta)
    for i, nm in enumerate(JOINT_NAMES):
        qpos[:, mj.jnt_qposadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, nm)]] = q[:, i]
    xfrc = np.zeros((n, mj.nbody, 6))
    xfrc[:, 1:, 2] = 1.0 + np.cos(theta)[:, None]
    return {
        "time": t,
        "qpos": qpos,
        "qvel": np.zeros((n, mj.nv)),
        "ctrl": np.zeros((n, mj.nu)),
        "xfrc_applied": xfrc,
        "q_d": q + 0.02,
        "theta": theta,
        "com": qpos[:, :3].copy(),
    }


def _png_ok(path) -> None:
    with open(path, "rb") as f:
        head = f.read(8)
    assert head == b"\x89PNG\r\n\x1a\n"
    import imageio.v3 as iio

    img = iio.imread(path)
    assert img.shape[0] > 100 and img.shape[1] > 100 and img[..., :3].std() > 5


def test_path_3d(tmp_path, rec):
    des = rec["com"] + np.array([0.0, 0.2, 0.1])
    via = {"A": des[10], "B": des[30], "C": des[50]}
    _png_ok(plots.path_3d(des, rec["com"], str(tmp_path / "p.png"), via_points=via))
    _png_ok(plots.path_3d(None, rec["com"], str(tmp_path / "p2.png")))


def test_time_series(tmp_path, rec, mj):
    _png_ok(plots.time_series(rec, str(tmp_path / "t.png"), mj_model=mj))


def test_joints_wingbeat(tmp_path, rec, mj):
    _png_ok(plots.joints_wingbeat((rec, mj), str(tmp_path / "j.png")))
    _png_ok(
        plots.joints_wingbeat(rec, str(tmp_path / "j2.png"), names=JOINT_NAMES[:4], mj_model=mj)
    )


def test_coefficients(tmp_path):
    _png_ok(plots.coefficients(str(tmp_path / "c.png")))


def test_aero_per_surface(tmp_path, rec, mj):
    F = plots.surface_forces(rec, mj)
    assert F.shape == (N_STEPS, 9, 3)
    np.testing.assert_allclose(F[:, :, 2], np.repeat((1.0 + np.cos(rec["theta"]))[:, None], 9, 1))
    _png_ok(plots.aero_per_surface(rec, mj, str(tmp_path / "a.png")))


def test_ga_fitness_inputs(tmp_path):
    best = np.geomspace(1e-2, 1e-6, 360)
    _png_ok(ga_plots.ga_fitness(best, str(tmp_path / "g1.png")))
    hist = best[:, None] * np.geomspace(10, 1, 5)[None, :]
    _png_ok(ga_plots.ga_fitness(hist, str(tmp_path / "g2.png")))
    # a GA run's per_degree.csv layout
    csv = tmp_path / "per_degree.csv"
    rows = "\n".join(f"{d},{d % 360},{d / 540:.4f},{best[d]:.6e},100" for d in range(360))
    csv.write_text("degree,theta_deg,time_s,best_fitness_m2,evaluations\n" + rows + "\n")
    deg, b, h = ga_plots.load_ga(str(csv))
    np.testing.assert_allclose(b, best, rtol=1e-5)
    assert h is None and deg[-1] == 359
    _png_ok(ga_plots.ga_fitness(str(csv), str(tmp_path / "g3.png")))
    # long format with generations
    long = tmp_path / "hist.csv"
    long.write_text(
        "degree,generation,best\n"
        + "\n".join(f"{d},{g},{10.0 ** -(d + g)}" for d in range(3) for g in range(4))
        + "\n"
    )
    deg, b, h = ga_plots.load_ga(str(long))
    assert h.shape == (3, 4)
    np.testing.assert_allclose(b, [1e-3, 1e-4, 1e-5])


def test_record_folder_input(tmp_path, rec, mj):
    save_record(str(tmp_path / "r"), rec, build_mjcf())
    _png_ok(plots.time_series(str(tmp_path / "r"), str(tmp_path / "t.png")))


def test_euler_matches_frames():
    from mjx_bird.physics.frames import euler_rpy

    rng = np.random.default_rng(0)
    q = rng.normal(size=(50, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    np.testing.assert_allclose(figures.euler_rpy_np(q), np.asarray(euler_rpy(q)), atol=1e-5)


def test_continuous_rpy_through_a_loop():
    """A pitch loop (rotation about y) reads as pitch running to 360 deg, roll and yaw at 0."""
    p = np.linspace(0, 2 * math.pi, 181)
    quat = np.stack([np.cos(p / 2), 0 * p, -np.sin(p / 2), 0 * p], axis=1)  # nose-up
    rpy = figures.continuous_rpy(figures.euler_rpy_np(quat))
    np.testing.assert_allclose(rpy[:, 1], p, atol=1e-6)
    np.testing.assert_allclose(rpy[:, [0, 2]], 0.0, atol=1e-6)


def _conftest_flight(request):
    """The shared session fixtures ``cruise_flight`` and ``compiled`` (tests/conftest.py), or a
    skip where that conftest is absent."""
    try:
        return request.getfixturevalue("cruise_flight"), request.getfixturevalue("compiled")
    except pytest.FixtureLookupError:
        pytest.skip("needs the cruise_flight and compiled fixtures of tests/conftest.py")


def test_real_wingbeat_record(request, tmp_path):
    """The record of one simulated wingbeat (conftest) plots as it is."""
    (_, recs), compiled = _conftest_flight(request)
    _png_ok(plots.joints_wingbeat((recs, compiled.mj), str(tmp_path / "j.png")))
    _png_ok(plots.aero_per_surface(recs, compiled.mj, str(tmp_path / "a.png")))
    _png_ok(plots.time_series(recs, str(tmp_path / "t.png"), mj_model=compiled.mj))
    F = plots.surface_forces(recs, compiled.mj)
    np.testing.assert_allclose(
        F.sum(axis=1), recs["xfrc_applied"][:, :, :3].sum(axis=1), rtol=1e-5, atol=1e-5
    )
