"""Rendering: contact sheet, frames, videos, tail fan (mjx_bird.viz.render).

A synthetic record (the model's qpos0 with a flapping dihedral, an opening tail and a forward
drift; one wingbeat in 48 steps) stands in for a flight, so no MJX step is compiled. Tests that
draw skip when no OpenGL context can be made; with MUJOCO_GL=egl (the default set by
mjx_bird.viz.scene) they run headless.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np
import pytest

from mjx_bird.io.record import save_record
from mjx_bird.physics.constants import JOINT_NAMES
from mjx_bird.physics.mjcf import build_mjcf
from mjx_bird.viz import (
    render,  # defaults MUJOCO_GL to egl (switching the GL context if needed)
    wingbeats,
)
from mjx_bird.viz import scene as viz_scene

N_STEPS = 60
STEPS_PER_BEAT = 48


def synthetic_record(mj: mujoco.MjModel) -> dict:
    """Record-format arrays (record.py) of a made-up flight: Theta advances 7.5 deg a step."""
    n = N_STEPS
    theta = np.mod(np.arange(n) * 2 * math.pi / STEPS_PER_BEAT, 2 * math.pi)
    t = np.arange(n) / (1.5 * STEPS_PER_BEAT)  # 1.5 Hz wingbeat
    qpos = np.tile(mj.qpos0, (n, 1))
    qpos[:, 0] = 7.0 * t
    qpos[:, 2] = 10.0 + 0.05 * np.sin(theta)
    adr = {
        nm: mj.jnt_qposadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, nm)]
        for nm in JOINT_NAMES
    }
    q = np.zeros((n, len(JOINT_NAMES)))
    q[:, 0] = q[:, 6] = -0.7 * np.sin(theta)  # dihedral, Eq. (4) shape
    q[:, 5] = q[:, 11] = 0.4 * (1 + np.cos(theta)) / 2  # wrist fold
    q[:, 14] = math.radians(40) * (1 - np.sin(theta)) / 2  # tail spread
    for i, nm in enumerate(JOINT_NAMES):
        qpos[:, adr[nm]] = q[:, i]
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


@pytest.fixture(scope="module")
def record_dir(tmp_path_factory):
    xml = build_mjcf()
    mj = mujoco.MjModel.from_xml_string(xml)
    d = tmp_path_factory.mktemp("record")
    save_record(str(d), synthetic_record(mj), xml)
    return str(d)


@pytest.fixture(scope="module")
def gl(record_dir):
    """Skip drawing tests where no OpenGL context can be created."""
    mj = mujoco.MjModel.from_xml_string(build_mjcf())
    try:
        r = mujoco.Renderer(mj, 32, 32)
    except Exception as e:  # noqa: BLE001 - any backend failure means "no GL here"
        pytest.skip(f"no OpenGL context (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}): {e}")
    r.close()


# ---------------------------------------------------------------------------- no GL needed


def test_wingbeats_and_angles():
    theta = np.mod(np.arange(N_STEPS) * 2 * math.pi / STEPS_PER_BEAT, 2 * math.pi)
    assert wingbeats.wingbeats(theta) == [(0, STEPS_PER_BEAT)]
    assert wingbeats.pick_wingbeat(theta) == (0, STEPS_PER_BEAT, True)
    ks = wingbeats.steps_at_angles(theta, 0, STEPS_PER_BEAT, render.SHEET_ANGLES)
    np.testing.assert_array_equal(ks, np.arange(0, 48, 6))  # 45 deg = 6 steps of 7.5 deg
    # Without a complete beat: the whole record; a missing beat number is an error.
    assert wingbeats.pick_wingbeat(theta[:20]) == (0, 20, False)
    with pytest.raises(ValueError):
        wingbeats.pick_wingbeat(theta, 3)


def test_frame_indices_count():
    t = np.arange(541) / 540.0  # 1 s at 540 steps/s
    ks = render.frame_indices(t, 30.0)
    assert len(ks) == 31 and ks[0] == 0 and ks[-1] == 540
    assert np.all(np.diff(ks) == 18)
    assert len(render.frame_indices(t, 30.0, speed=2.0)) == 16


def test_tail_fan_follows_spread(record_dir):
    """The fan's outer feathers span phi = 1.78 q15 + 30 deg (Eq. 12, aero.tail_area)."""
    rp = viz_scene.load(record_dir)
    d = mujoco.MjData(rp.mj)
    scene = mujoco.MjvScene(rp.mj, maxgeom=200)
    for q15_deg in (0.0, 20.0, 40.0):
        d.qpos[:] = rp.mj.qpos0
        d.qpos[rp.spread_qpos] = math.radians(q15_deg)
        mujoco.mj_forward(rp.mj, d)
        scene.ngeom = 0
        viz_scene.add_tail_fan(scene, rp, d)
        assert scene.ngeom == viz_scene.TAIL_FEATHERS
        axes = [scene.geoms[i].mat[:, 0] for i in (0, scene.ngeom - 1)]  # feather long axes
        phi = math.degrees(math.acos(np.clip(np.dot(*axes), -1, 1)))
        assert phi == pytest.approx(1.78 * q15_deg + 30.0, abs=0.01)
        assert math.degrees(viz_scene.fan_opening(rp, d.qpos)) == pytest.approx(phi, abs=0.01)
    # The model's tail box is hidden behind the fan (geom group 3 is not drawn by default).
    assert np.all(rp.mj.geom_group[rp.mj.geom_bodyid == rp.tail_body] == 3)


def test_load_does_not_touch_callers_model(record_dir):
    from mjx_bird.io.record import load_record

    rec, mj = load_record(record_dir)
    before = mj.geom_group.copy()
    viz_scene.load((rec, mj))
    np.testing.assert_array_equal(mj.geom_group, before)


# ---------------------------------------------------------------------------- drawing


def test_frame_size_and_not_blank(record_dir, gl):
    img = viz_scene.frame(record_dir, step=10, width=160, height=120)
    assert img.shape == (120, 160, 3) and img.dtype == np.uint8
    assert img.std() > 10.0
    # The vehicle is in the middle: the centre differs from the plain ground/sky around it.
    centre = img[40:80, 50:110].astype(float)
    assert np.abs(centre - np.median(img.reshape(-1, 3), axis=0)).max() > 60


def test_contact_sheet(record_dir, gl, tmp_path):
    import imageio.v3 as iio

    out = render.contact_sheet(record_dir, str(tmp_path / "sheet.png"), width=96, height=72)
    img = iio.imread(out)
    assert img.shape[1] >= 8 * 96 and img.shape[0] >= 2 * 72
    assert img[..., :3].std() > 10.0


@pytest.mark.parametrize("ext", [".gif", ".mp4"])
@pytest.mark.filterwarnings("ignore:os.fork")  # imageio-ffmpeg reads via fork+exec
def test_video_frame_count(record_dir, gl, tmp_path, ext):
    import imageio.v2 as iio2
    import imageio.v3 as iio3

    from mjx_bird.io.record import load_record

    rec, _ = load_record(record_dir)
    des = rec["com"] + np.array([0.0, 0.3, 0.0])
    path = render.video(
        record_dir, str(tmp_path / f"f{ext}"), fps=10, width=96, height=64, desired_path=des
    )
    n = len(render.frame_indices(rec["time"], 10))
    if ext == ".gif":
        frames = iio3.imread(path, index=None)
        assert frames.shape[0] == n and frames.shape[1:3] == (64, 96)
    else:
        with iio2.get_reader(path) as r:
            assert r.count_frames() == n
            assert r.get_data(0).shape[:2] == (64, 96)


def test_render_all(record_dir, gl, tmp_path):
    out = render.render_all(
        record_dir, str(tmp_path / "out"), width=96, height=64, sheet_size=(64, 48), fps=10
    )
    assert set(out) == {"contact_sheet", "mp4", "gif"}
    for name in ("contact_sheet.png", "flight.mp4", "flight.gif"):
        p = tmp_path / "out" / name
        assert p.exists() and p.stat().st_size > 0


def _conftest_flight(request):
    """The shared session fixtures ``cruise_flight`` and ``compiled`` (tests/conftest.py), or a
    skip where that conftest is absent."""
    try:
        return request.getfixturevalue("cruise_flight"), request.getfixturevalue("compiled")
    except pytest.FixtureLookupError:
        pytest.skip("needs the cruise_flight and compiled fixtures of tests/conftest.py")


def test_real_wingbeat_contact_sheet(request, gl, tmp_path):
    """One simulated wingbeat (conftest) saved as a record renders as a contact sheet."""
    import imageio.v3 as iio

    (_, recs), compiled = _conftest_flight(request)
    save_record(str(tmp_path / "rec"), recs, compiled.bird.xml)
    out = render.contact_sheet(str(tmp_path / "rec"), str(tmp_path / "s.png"), width=96, height=72)
    assert iio.imread(out)[..., :3].std() > 10.0
