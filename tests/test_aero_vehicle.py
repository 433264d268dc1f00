"""The unsteady aerodynamic model on the vehicle: selectable beside the paper's, mirror-symmetric,
carried in the simulation state and the record, differentiable, and within the independent
vortex-lattice solver's (PteraSoftware's) loads in the wind tunnel."""

from __future__ import annotations

import json
import math
from importlib import resources

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mujoco import mjx

from mjx_bird import presets
from mjx_bird.cosine.generator import CosineParams, cosine_controller
from mjx_bird.physics import model, sim
from mjx_bird.physics.aero import vehicle
from mjx_bird.runs import flight, tunnel


@pytest.fixture(scope="module")
def ubird():
    return model.build(physics=model.Physics(aero="unsteady")).bird


def test_paper_is_the_default_and_unknown_models_are_refused():
    assert model.Physics().aero == "paper"
    with pytest.raises(ValueError, match="aero must be one of paper, unsteady"):
        model.Physics(aero="vlm").validate()


def _kin(bird, qpos, qvel):
    d = mjx.make_data(bird.mx).replace(qpos=jnp.asarray(qpos), qvel=jnp.asarray(qvel))
    return mjx.fwd_velocity(bird.mx, mjx.fwd_position(bird.mx, d))


def _symmetric_state(bird, rng):
    """A mirror-symmetric flapping state: trunk in the symmetry plane, left joints = right."""
    qpos = np.array(bird.mx.qpos0, np.float64)
    qvel = np.zeros(bird.mx.nv)
    qpos[2] = 10.0
    pitch = rng.uniform(-0.3, 0.3)
    qpos[3:7] = [math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0]
    qvel[0], qvel[2], qvel[4] = rng.uniform(4, 9), rng.uniform(-1, 1), rng.uniform(-1, 1)
    right_q, right_v = rng.uniform(-0.3, 0.3, 6), rng.uniform(-3, 3, 6)
    qpos[7:13] = qpos[13:19] = right_q
    qvel[6:12] = qvel[12:18] = right_v
    qpos[19], qpos[21] = rng.uniform(-0.2, 0.2), rng.uniform(0.0, 0.3)  # tail bend, spread
    qvel[18], qvel[20] = rng.uniform(-1, 1), rng.uniform(-1, 1)
    return qpos.astype(np.float32), qvel.astype(np.float32)


def test_symmetric_flapping_gives_no_side_force_roll_or_yaw(ubird):
    """A symmetric state meets mirror-symmetric forces: no side force, no roll or yaw moment
    about the mass centre (the lattice is solved with pivoting, the tail strip keeps the
    symmetry plane while its fan opens)."""
    rng = np.random.default_rng(3)

    @jax.jit
    def forces(qp, qv):  # the developed flow's forces, their points, the mass centre
        d = _kin(ubird, qp, qv)
        out, _ = vehicle.aero(ubird, d, vehicle.initial_state(ubird, d))
        return out["force"], out["pos"], d.subtree_com[ubird.trunk_id]

    for _ in range(3):
        f, pos, com = map(np.asarray, forces(*_symmetric_state(ubird, rng)))
        total = f.sum(0)
        assert abs(total[1]) < 1e-4 * np.abs(total).max() + 1e-6
        torque = np.cross(pos - com, f).sum(0)
        assert abs(torque[0]) < 1e-4 * np.abs(torque).max() + 1e-6
        assert abs(torque[2]) < 1e-4 * np.abs(torque).max() + 1e-6
        # strip by strip: the left wing's strips are the right wing's mirrored (strips 0-7, 8-15,
        # each wing's segments root to tip: right j is left's 2 k + (1 - j % 2) mirrored)
        right = f[:8].reshape(4, 2, 3)[:, ::-1].reshape(8, 3)
        left = f[8:16]
        np.testing.assert_allclose(left[:, [0, 2]], right[:, [0, 2]], atol=1e-4 * np.abs(f).max())
        np.testing.assert_allclose(left[:, 1], -right[:, 1], atol=1e-4 * np.abs(f).max())


@pytest.fixture(scope="module")
def short_flight(ubird):
    """0.1 s of the cosine generator (Delta 0.4) from 7 m/s forward, unsteady air."""
    qvel = np.zeros(ubird.mx.nv, np.float32)
    qvel[0] = 7.0
    s0 = sim.init(ubird, qvel=qvel)
    params = CosineParams.make(0.4)

    def ctrl(bird, s, cs):
        out, _ = cosine_controller(bird, s, params)
        return out, cs

    n = int(round(0.1 / ubird.dt))
    fn = jax.jit(lambda s: sim.rollout(ubird, s, ctrl, jnp.zeros(()), n))
    s1, _, rec = fn(s0)
    return s0, s1, jax.tree.map(np.asarray, rec)


def test_state_is_carried_and_recorded(ubird, short_flight):
    s0, s1, rec = short_flight
    n_strips = len(vehicle.layout(ubird).site)
    assert rec["aero_state"].shape == (rec["qpos"].shape[0], n_strips, len(vehicle.STATE_COLUMNS))
    assert np.all(np.isfinite(rec["aero_state"])) and np.all(np.isfinite(rec["xfrc_applied"]))
    assert int(s1.fail) == sim.OK
    # the record's first state is the developed flow the simulation started from
    np.testing.assert_array_equal(rec["aero_state"][0], np.asarray(vehicle.pack(s0.aero)))
    # the lags move: the state is not frozen at its start
    assert np.abs(rec["aero_state"][-1] - rec["aero_state"][0]).max() > 1e-3
    # a record's state restarts the simulation where it was (init takes the packed array)
    s_again = sim.init(
        ubird, qpos=rec["qpos"][5], qvel=rec["qvel"][5], aero_state=rec["aero_state"][5]
    )
    np.testing.assert_array_equal(np.asarray(vehicle.pack(s_again.aero)), rec["aero_state"][5])


def test_paper_model_has_no_aero_state(bird):
    assert sim.init(bird).aero is None


def test_gradient_through_the_unsteady_air_is_finite(ubird):
    """Forward-mode derivative of the climb rate after 20 steps with respect to the wingbeat
    amplitude: finite and non-zero (the lags, the lattice solve and the stall are smooth)."""
    qvel = np.zeros(ubird.mx.nv, np.float32)
    qvel[0] = 7.0
    s0 = sim.init(ubird, qvel=qvel)

    def vz(delta):
        params = CosineParams.make(delta)

        def ctrl(bird, s, cs):
            out, _ = cosine_controller(bird, s, params)
            return out, cs

        s1, _, _ = sim.rollout(ubird, s0, ctrl, jnp.zeros(()), 20, record=False)
        return s1.data.qvel[2]

    val, dval = jax.jit(lambda d: jax.jvp(vz, (d,), (jnp.ones(()),)))(jnp.asarray(0.4))
    assert np.isfinite(float(val)) and np.isfinite(float(dval)) and abs(float(dval)) > 0


# --- the wind tunnel against the independent solver -------------------------------------------


def _uvlm_cases():
    path = resources.files("mjx_bird") / "data" / "uvlm" / "cases.json"
    return json.loads(path.read_text())["cases"]


def test_tunnel_flap_kinematics_by_hand():
    t = np.array([0.0, 1 / 6, 0.25])
    q, qd = tunnel.flap_kinematics(30.0, 1.5, t)
    j = tunnel.JOINT_NAMES.index("r_arm_dihedral")
    np.testing.assert_allclose(q[:, j], np.radians(30) * np.sin(2 * np.pi * 1.5 * t))
    np.testing.assert_allclose(
        qd[2, j], np.radians(30) * 2 * np.pi * 1.5 * np.cos(2 * np.pi * 1.5 * 0.25), atol=1e-12
    )
    assert np.count_nonzero(q.any(axis=0)) == 2  # both arms' dihedral only


def test_tunnel_held_wing_lift_slope_matches_the_lattice(ubird):
    """With the wings held, the unsteady model in the tunnel is steady: its lift grows with the
    trunk's alpha at the finite wing's slope (the steady lattice, ``planform``), within 10 %.
    Three cycles at 1.5 Hz: the tunnel program of the PteraSoftware cases at that frequency (the
    amplitude, the speed and alpha are its inputs), compiled once for both tests."""
    from mjx_bird.physics.aero import planform

    r0 = tunnel.run(ubird, 10.0, 0.0, 1.5, 0.0, cycles=3, inviscid=True)
    r5 = tunnel.run(ubird, 10.0, 5.0, 1.5, 0.0, cycles=3, inviscid=True)
    q = 0.5 * 1.225 * 100.0
    a, b, c = planform.vehicle_strips(2)
    area = float(np.sum(np.linalg.norm(b - a, axis=1) * c))
    slope = (
        (r5["summary"]["wing"]["mean_lift_N"] - r0["summary"]["wing"]["mean_lift_N"])
        / q
        / area
        / math.radians(5)
    )
    ref = planform.planform_figures(a, b, c)["lift_slope"]
    assert abs(slope / ref - 1) < 0.10, (slope, ref)
    # held: the lift does not change over the cycle once the start-up has passed
    assert r5["summary"]["wing"]["lift_amplitude_N"] < 0.01 * r5["summary"]["wing"]["mean_lift_N"]


@pytest.mark.slow
def test_the_unsteady_preset_flies_60_s_in_the_perch_band():
    """``mjx-bird fly --aero unsteady --seconds 60``'s flight: every step flown, back in the perch
    band (-1 to +2 m) after 15 s, level, every joint inside its stops; its wings feathered less
    than the paper's generator (the preset's twist gain), which the paper's preset keeps at 1."""
    s = presets.flight("seagull_vehicle", "unsteady")
    assert s.gains.twist_gain != 1.0 and presets.gains("seagull_vehicle").twist_gain == 1.0
    bird = model.build(physics=presets.physics("seagull_vehicle", "unsteady")).bird
    rec, summary = flight.fly(bird, 60.0, gains=s.gains, progress=False)
    f, z0 = summary["flight"], bird.morph.perch_height
    assert len(rec["time"]) == round(60.0 / bird.dt)
    assert f["min_z_m"] > 0.0
    assert z0 - 1.0 < f["min_z_after_m"] and f["max_z_after_m"] < z0 + 2.0
    assert f["max_abs_roll_after_deg"] < 10.0 and f["max_abs_pitch_after_deg"] < 25.0
    assert f["joint_limits"]["inside_mechanical_stops"]


@pytest.mark.slow
def test_tunnel_against_pterasoftware_every_case(ubird):
    """Every tunnel case of the committed PteraSoftware reference (inviscid, attached: the model
    without separation or profile drag): cycle-mean lift within 15 %, lift amplitude within 20 %,
    phase of peak lift within 20 deg; cycle-mean thrust of the right sign and within 30 % where
    it is more than 0.5 N (smaller means are within 0.3 N)."""
    bad, birds = [], {ubird.physics.flap_frequency_hz: ubird}
    for name, c in _uvlm_cases().items():
        f = c["frequency_hz"]
        if f not in birds:  # one vehicle per frequency: its tunnel program compiles once
            birds[f] = model.build(physics=model.Physics(aero="unsteady", flap_frequency_hz=f)).bird
        bird = birds[f]
        s = tunnel.run(
            bird, c["speed_m_s"], c["alpha_deg"], f, c["amplitude_deg"], 3, inviscid=True
        )
        m, u = s["summary"]["wing"], c["summary_last_cycle"]
        dphase = (m["peak_lift_phase_deg"] - u["peak_lift_phase_deg"] + 180) % 360 - 180
        t_m, t_u = m["mean_thrust_N"], u["mean_thrust_N"]
        ok = (
            abs(m["mean_lift_N"] / u["mean_lift_N"] - 1) <= 0.15
            and abs(m["lift_amplitude_N"] / u["lift_amplitude_N"] - 1) <= 0.20
            and abs(dphase) <= 20
            and (
                (np.sign(t_m) == np.sign(t_u) and abs(t_m / t_u - 1) <= 0.30)
                if abs(t_u) > 0.5
                else abs(t_m - t_u) <= 0.3
            )
        )
        if not ok:
            bad.append((name, m, u))
    assert not bad, bad


@pytest.mark.parametrize(
    "text, message",
    [
        ("time_s,r_arm_dihedral\n0,0\n", "at least 2 are needed"),
        ("time_s,r_arm_dihedral,r_arm_dihedral\n0,0,0\n1,0,0\n", "duplicate column"),
        ("time_s,wing\n0,0\n1,0\n", "unknown column"),
        ("time_s,r_arm_dihedral\n0,0\n0,0.1\n", "increase strictly"),
        ("time_s,r_arm_dihedral\n0,0\n1,1_0\n", "is not a number"),
        ("time_s,r_arm_dihedral\n0,0\n1,4\n", "outside"),
    ],
)
def test_tunnel_kinematics_file_errors(tmp_path, text, message):
    p = tmp_path / "k.csv"
    p.write_text(text)
    with pytest.raises(ValueError, match=message):
        tunnel.load_kinematics(str(p))


def test_tunnel_kinematics_table_interpolates(tmp_path):
    p = tmp_path / "k.csv"
    p.write_text("time_s,l_elbow_bend\n0,0\n1,0.5\n")
    table = tunnel.load_kinematics(str(p))
    q, qd = tunnel.table_kinematics(table, [0.5])
    j = tunnel.JOINT_NAMES.index("l_elbow_bend")
    assert q[0, j] == pytest.approx(0.25) and qd[0, j] == pytest.approx(0.5)
    assert np.count_nonzero(q) == 1


def test_tunnel_cli_refuses_bad_values(tmp_path):
    import subprocess
    import sys

    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "mjx_bird.cli",
            "tunnel",
            "--speed",
            "0",
            "--frequency",
            "1.5",
            "--out",
            str(tmp_path / "t"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "--speed must be in (0, 30]" in r.stderr
    assert "Traceback" not in r.stderr
