"""Simulation step and rollout: MJX against C MuJoCo, free fall, symmetry, batching, gradients,
divergence checks and replay of records."""

from __future__ import annotations

import math
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_bird.cosine.generator import CosineParams
from mjx_bird.io import record
from mjx_bird.physics import model, sim
from mjx_bird.physics.aero import paper_numpy as ref

#: MJX (float32) vs C MuJoCo (float64), aero off, 300 steps of the same PD law. Positions sit
#: ~10 m from the origin, where a float32 ulp is ~1e-6 m; measured drift is <= 2e-6 in qpos and
#: <= 4e-6 in qvel (joint rates reach ~20 rad/s), so allow 10x.
QPOS_ATOL = 2e-5  # m, rad
QVEL_ATOL = 5e-5  # m/s, rad/s
#: Torques: kp <= 76 N m/rad and kd <= 2.1 N m s/rad times joint errors of ~1e-7 rad and ~1e-6
#: rad/s (joint angles are O(1), so their ulp is far below the trunk's); measured 3e-6 N m.
CTRL_ATOL = 5e-5  # N m
#: C replay of aero-on records (the recorded float32 ctrl and xfrc applied in float64): after 50
#: steps the two integrations differ by float32 rounding of the MJX side only.
REPLAY_QPOS_ATOL = 2e-5
REPLAY_QVEL_ATOL = 1e-4
#: Rigid free fall: z_k = z_0 - g dt^2 k (k + 1) / 2 exactly (semi-implicit Euler); the float32
#: sum of 300 increments at z ~ 10 m carries a few ulps (1e-6 m each).
FREE_FALL_ATOL = 2e-5  # m
#: Mirror symmetry of a symmetric wingbeat: 1e-6 of the largest wing force on one state; over a
#: wingbeat float32 rounding (not mirror-exact) feeds back through the dynamics, measured 4e-7
#: of the largest force and 3e-6 of each body's own largest force.
MIRROR_RTOL_STATE = 1e-6
MIRROR_RTOL_FLIGHT = 1e-5
#: No roll, yaw or side-slip after one symmetric wingbeat: quaternion x, z and position y.
SYMMETRY_DRIFT = 1e-5
#: vmap vs single runs, 360 steps: batched and unbatched XLA kernels round differently (measured
#: 2e-6 in qpos at z ~ 10 m and 3e-5 in qvel).
BATCH_RTOL = 1e-5
BATCH_QPOS_ATOL = 2e-5
BATCH_QVEL_ATOL = 2e-4
#: d(CoM z)/d(Delta) vs central differences at eps = 1e-2 around Delta = 0.15 (no torque
#: saturation there, so the loss is smooth): truncation measured at 0.05 %; 2 % allows for it.
GRAD_DELTA = 0.15
GRAD_EPS = 1e-2
GRAD_RTOL = 2e-2

MIRROR_FORCE = np.array([1.0, -1.0, 1.0])  # a force (polar vector) under y -> -y
MIRROR_TORQUE = np.array([-1.0, 1.0, -1.0])  # a torque (axial vector) under y -> -y
WING_LINKS = ("upper_arm", "forearm", "forearm_twist", "hand")


def _body(mj, name):
    return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, name)


def _c_pd_rollout(mj, bird, qpos0, qvel0, q_target, n):
    """C MuJoCo, float64: Eqs. (26)-(27) in NumPy, saturated, then mj_step; states before each."""
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = qpos0, qvel0
    kp, kd, lim = (np.asarray(a, float) for a in (bird.kp, bird.kd, bird.torque_limit))
    qa, va = list(bird.qpos_adr), list(bird.dof_adr)
    qpos, qvel, ctrl = [], [], []
    for _ in range(n):
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
        u = np.clip(kp * (q_target - d.qpos[qa]) + kd * (0.0 - d.qvel[va]), -lim, lim)
        ctrl.append(u)
        d.ctrl[:] = u
        mujoco.mj_step(mj, d)
    return np.array(qpos), np.array(qvel), np.array(ctrl), d


# ---------------------------------------------------------------------------------------------
# MJX vs C MuJoCo, aero off
# ---------------------------------------------------------------------------------------------


def test_mjx_matches_c_mujoco_aero_off(mj, bird, hold_rollout, helpers):
    lo, hi = np.asarray(bird.q_min, float), np.asarray(bird.q_max, float)
    target = lo + 0.8 * (hi - lo)  # far from the rest pose: torques saturate at first
    qvel0 = np.zeros(mj.nv)
    qvel0[:6] = (3.0, 0.5, 1.0, 0.5, -1.0, 0.3)  # tumbling trunk
    s, recs = hold_rollout(sim.init(bird, qvel=qvel0), jnp.asarray(target, jnp.float32))
    qpos_c, qvel_c, ctrl_c, d_end = _c_pd_rollout(mj, bird, mj.qpos0, qvel0, target, helpers.N_HOLD)
    np.testing.assert_allclose(np.asarray(recs["qpos"]), qpos_c, atol=QPOS_ATOL)
    np.testing.assert_allclose(np.asarray(recs["qvel"]), qvel_c, atol=QVEL_ATOL)
    np.testing.assert_allclose(np.asarray(recs["ctrl"]), ctrl_c, atol=CTRL_ATOL)
    np.testing.assert_allclose(np.asarray(s.data.qpos), d_end.qpos, atol=QPOS_ATOL)
    np.testing.assert_allclose(np.asarray(s.data.qvel), d_end.qvel, atol=QVEL_ATOL)
    # The run must actually exercise the dynamics: saturated torques, large joint swings.
    lim = np.asarray(bird.torque_limit, float)
    assert np.any(np.isclose(np.abs(ctrl_c), lim))
    assert np.abs(qpos_c[-1, list(bird.qpos_adr)] - target).max() < 0.2
    assert np.all(np.asarray(recs["xfrc_applied"]) == 0)  # aero off
    assert int(s.fail) == sim.OK


# ---------------------------------------------------------------------------------------------
# Free fall at g with aero off
# ---------------------------------------------------------------------------------------------


def test_free_fall_at_g_aero_off(bird, hold_rollout, helpers):
    """Rigid free fall (joints held at their rest angle): the mass centre follows semi-implicit
    Euler exactly, z_k = z_0 - g dt^2 k (k + 1)/2, which differs from 0.5 g t^2 by g t dt / 2."""
    s, recs = hold_rollout(sim.init(bird), jnp.zeros(15, jnp.float32))
    com = np.asarray(recs["com"], float)
    k = np.arange(helpers.N_HOLD)
    g, dt = bird.physics.gravity, bird.dt
    want = com[0, 2] - g * dt * dt * k * (k + 1) / 2
    np.testing.assert_allclose(com[:, 2], want, atol=FREE_FALL_ATOL)
    # The tolerance separates the discrete law from the continuous one (which is off by g t dt/2).
    t = k * dt
    assert np.abs(com[:, 2] - (com[0, 2] - 0.5 * g * t * t)).max() > 20 * FREE_FALL_ATOL
    # ... and from a wrong gravity (1 % off).
    assert np.abs(com[:, 2] - (com[0, 2] - 0.99 * g * dt * dt * k * (k + 1) / 2)).max() > 1e-3
    # No horizontal motion, no rotation, joints at rest.
    np.testing.assert_allclose(com[:, :2], np.broadcast_to(com[0, :2], com[:, :2].shape), atol=1e-6)
    np.testing.assert_allclose(np.asarray(s.data.qpos)[3:7], [1, 0, 0, 0], atol=1e-6)
    assert np.abs(np.asarray(s.data.qpos)[list(bird.qpos_adr)]).max() < 1e-6
    # The final velocity is -g t_N.
    assert float(s.data.qvel[2]) == pytest.approx(-g * dt * helpers.N_HOLD, rel=1e-5)
    # Time and wingbeat angle advance by dt and omega dt per step.
    np.testing.assert_allclose(np.asarray(recs["time"]), k * dt, rtol=1e-5, atol=1e-7)
    theta = np.unwrap(np.asarray(recs["theta"], float))
    np.testing.assert_allclose(np.diff(theta), helpers.omega(bird) * dt, rtol=1e-4)


# ---------------------------------------------------------------------------------------------
# Mirror symmetry of a symmetric wingbeat
# ---------------------------------------------------------------------------------------------


def _wing_bodies(mj):
    right = [_body(mj, f"r_{s}") for s in WING_LINKS]
    left = [_body(mj, f"l_{s}") for s in WING_LINKS]
    return right, left


def test_symmetric_state_gives_mirror_forces(mj, bird, forward_aero):
    """A mirror-symmetric state (equal wing angles, motion in the x-z plane) gives mirror forces."""
    rng = np.random.default_rng(21)
    lo, hi = np.asarray(bird.q_min, float), np.asarray(bird.q_max, float)
    for _ in range(4):
        qpos = mj.qpos0.copy()
        qpos[2] = 10.0
        pitch = rng.uniform(-0.3, 0.3)
        qpos[3:7] = (math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0)
        q = rng.uniform(lo, hi)
        q[6:12] = q[:6]
        q[13] = 0.0  # tail twist breaks the symmetry
        qpos[list(bird.qpos_adr)] = q
        qvel = np.zeros(mj.nv)
        qvel[[0, 2, 4]] = (rng.uniform(4, 8), rng.normal(), rng.normal())  # vx, vz, pitch rate
        rate = rng.normal(size=15)
        rate[6:12] = rate[:6]
        rate[13] = 0.0
        qvel[list(bird.dof_adr)] = rate
        out = forward_aero(
            jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32), jnp.zeros(3)
        )
        f = np.asarray(out["lift"] + out["drag"], float)
        scale = np.abs(f[:8]).max()
        np.testing.assert_allclose(f[:4], f[4:8] * MIRROR_FORCE, atol=MIRROR_RTOL_STATE * scale)
        assert abs(f[8, 1]) <= MIRROR_RTOL_STATE * scale  # no side force on the tail


def test_symmetric_wingbeat_has_mirror_forces_and_no_drift(mj, bird, cruise_flight):
    s, recs = cruise_flight
    x = recs["xfrc_applied"].astype(float)  # (steps, nbody, 6); one aero site per wing body
    right, left = _wing_bodies(mj)
    f_r, f_l = x[:, right, :3], x[:, left, :3] * MIRROR_FORCE
    scale = np.abs(f_r).max()
    assert scale > 1.0  # the wings are loaded (N)
    np.testing.assert_allclose(f_r, f_l, atol=MIRROR_RTOL_FLIGHT * scale)
    t_r, t_l = x[:, right, 3:], x[:, left, 3:] * MIRROR_TORQUE
    # Torque about xipos: plus the float32 lever-arm quantisation at z ~ 10 m, 1e-5 m x |F|max.
    np.testing.assert_allclose(t_r, t_l, atol=MIRROR_RTOL_FLIGHT * np.abs(t_r).max() + 1e-5 * scale)
    # The tail, on the plane of symmetry, gets no side force, roll or yaw torque.
    tail = _body(mj, "tail")
    assert np.abs(x[:, tail, :3]).max() > 0.01 * scale
    assert np.abs(x[:, tail, [1, 3, 5]]).max() <= MIRROR_RTOL_FLIGHT * scale
    # The wings track the same angles (mirrored axes), and the vehicle neither rolls, yaws nor
    # slips sideways over the wingbeat.
    qpos = np.concatenate([recs["qpos"], np.asarray(s.data.qpos)[None]]).astype(float)
    qa = np.array(bird.qpos_adr)
    np.testing.assert_allclose(qpos[:, qa[:6]], qpos[:, qa[6:12]], atol=1e-5)
    assert np.abs(qpos[:, [1, 4, 6]]).max() < SYMMETRY_DRIFT
    # ... while it does pitch and move in x and z (the test is not vacuous).
    assert np.abs(qpos[:, 5]).max() > 0.01 and qpos[-1, 0] > 1.0
    assert int(s.fail) == sim.OK


# ---------------------------------------------------------------------------------------------
# vmap batch equals single runs
# ---------------------------------------------------------------------------------------------


def test_vmap_batch_equals_single_runs(bird, wingbeat_fn, wingbeat_rollout, helpers):
    speeds = np.array([4.0, 5.0, 6.5, 8.0])
    states = [helpers.forward_velocity_state(bird, v) for v in speeds]
    batch = jax.tree.map(lambda *a: jnp.stack(a), *states)
    params = CosineParams.make(helpers.DELTA_CRUISE)
    sb, rb = jax.jit(jax.vmap(wingbeat_fn, in_axes=(0, None)))(batch, params)
    finals = []
    for i, s0 in enumerate(states):
        si, ri = wingbeat_rollout(s0, params)
        finals.append(np.asarray(si.data.qpos))
        np.testing.assert_allclose(
            sb.data.qpos[i], si.data.qpos, rtol=BATCH_RTOL, atol=BATCH_QPOS_ATOL
        )
        np.testing.assert_allclose(
            sb.data.qvel[i], si.data.qvel, rtol=BATCH_RTOL, atol=BATCH_QVEL_ATOL
        )
        np.testing.assert_allclose(rb["qpos"][i], ri["qpos"], rtol=BATCH_RTOL, atol=BATCH_QPOS_ATOL)
        assert int(sb.fail[i]) == int(si.fail) == sim.OK
    # Different initial speeds really give different flights.
    assert np.ptp(np.array(finals)[:, 0]) > 0.5


# ---------------------------------------------------------------------------------------------
# Gradient of a wingbeat w.r.t. Delta
# ---------------------------------------------------------------------------------------------


def _params(delta):
    """Delta on both wings, tail still (Eqs. 2-3), no offsets."""
    return CosineParams(jnp.stack([delta, delta, 0.0 * delta]), jnp.zeros(15, jnp.float32))


def _check_gradient(value_and_derivative):
    """value_and_derivative: Delta -> (CoM z after one wingbeat (m), its derivative (m))."""
    _, g = value_and_derivative(jnp.float32(GRAD_DELTA))
    fp, _ = value_and_derivative(jnp.float32(GRAD_DELTA + GRAD_EPS))
    fm, _ = value_and_derivative(jnp.float32(GRAD_DELTA - GRAD_EPS))
    fd = (float(fp) - float(fm)) / (2 * GRAD_EPS)
    assert np.isfinite(float(g))
    assert abs(fd) > 1.0  # m per unit Delta: a real sensitivity, not noise
    assert float(g) == pytest.approx(fd, rel=GRAD_RTOL)
    # Where the shoulder torque saturates (cruise Delta) the derivative is still finite.
    _, g_cruise = value_and_derivative(jnp.float32(0.45))
    assert np.isfinite(float(g_cruise))
    return float(g)


@pytest.fixture(scope="module")
def com_z_forward_mode(bird, helpers, wingbeat_jvp):
    """Delta -> (CoM z, dz/dDelta) by forward mode through sim.rollout (the shared compile)."""
    s0 = helpers.forward_velocity_state(bird)

    def f(delta):
        primal, tangent = wingbeat_jvp(s0, _params(delta), _params(jnp.ones_like(delta)))
        return primal[2][2], tangent[2][2]

    return f


def test_wingbeat_gradient_matches_finite_differences(com_z_forward_mode):
    _check_gradient(com_z_forward_mode)


@pytest.mark.skipif(
    os.environ.get("MJX_BIRD_SLOW_TESTS") != "1",
    reason="reverse mode through the 360-step scan compiles for 1-3 min on CPU; "
    "set MJX_BIRD_SLOW_TESTS=1",
)
def test_wingbeat_reverse_mode_gradient(bird, helpers, wingbeat_fn, com_z_forward_mode):
    """jax.grad through sim.rollout: matches finite differences and the forward-mode value."""
    s0 = helpers.forward_velocity_state(bird)

    def loss(delta):
        s, _ = wingbeat_fn(s0, _params(delta))
        return sim.mass_centre_of(bird, s.data)[2]

    g = _check_gradient(jax.jit(jax.value_and_grad(loss)))
    assert g == pytest.approx(com_z_forward_mode(jnp.float32(GRAD_DELTA))[1], rel=1e-4)


# ---------------------------------------------------------------------------------------------
# A jitted vmapped step at batch 1000 completes
# ---------------------------------------------------------------------------------------------


def test_jitted_vmapped_step_batch_1000_completes(bird, batch_step_run):
    """jit(vmap(step)) at batch 1000, 5 steps, in a subprocess started at collection (conftest):
    on one device, then split across one CPU device per core (what the command line uses)."""
    run = batch_step_run
    assert run.returncode == 0, run.stderr[-3000:]
    lines = [ln.split() for ln in run.stdout.splitlines() if ln.startswith("BATCH_DONE")]
    assert [ln[1] for ln in lines] == ["one", "all"], run.stdout[-2000:]
    for _, label, ok, nfail, t, ndev, used in lines:
        assert ok == "True" and nfail == "0", label
        assert float(t) == pytest.approx(run.steps * bird.dt, rel=1e-5)
        assert int(used) == (1 if label == "one" else int(ndev))
    assert int(lines[0][5]) == (os.cpu_count() or 1)
    # splitting the batch across devices changes nothing but where each member is computed
    diff = [float(ln.split()[1]) for ln in run.stdout.splitlines() if ln.startswith("BATCH_DIFF")]
    assert diff and diff[0] <= 1e-6, run.stdout[-2000:]


# ---------------------------------------------------------------------------------------------
# Divergence checks
# ---------------------------------------------------------------------------------------------


def test_check_raises_on_nan_with_time_and_reason(mj, bird, hold_rollout):
    qvel = np.zeros(mj.nv)
    qvel[bird.dof_adr[3]] = np.nan
    s0 = sim.init(bird)  # sim.init refuses a NaN: put it in by hand
    s0 = s0.replace(data=s0.data.replace(qvel=jnp.asarray(qvel, s0.data.qvel.dtype)))
    with pytest.raises(sim.SimulationDiverged, match="not finite"):
        sim.check(s0)  # a NaN state that never stepped has no failure code yet
    s, _ = hold_rollout(s0, jnp.zeros(15, jnp.float32))
    assert int(s.fail) == sim.FAIL_NAN
    with pytest.raises(sim.SimulationDiverged, match=r"diverged at t = 0\.0000 s.*NaN"):
        sim.check(s)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"qpos": np.zeros(3)}, r"qpos must have shape"),
        ({"qvel": np.zeros((2, 21))}, r"qvel must have shape"),
        ({"qvel": "fast"}, r"qvel must have shape"),
        ({"theta": np.inf}, r"theta must be finite"),
        ({"time": float("nan")}, r"time must be finite"),
    ],
)
def test_init_refuses_wrong_shapes_and_non_finite_values(bird, kwargs, match):
    with pytest.raises(ValueError, match=match):
        sim.init(bird, **kwargs)


def test_init_refuses_a_nan_qpos(mj, bird):
    qpos = mj.qpos0.copy()
    qpos[2] = np.nan
    with pytest.raises(ValueError, match="qpos must be finite"):
        sim.init(bird, qpos=qpos)


@pytest.mark.parametrize("n", [0, -1, 2.5, True])
def test_rollout_refuses_a_step_count_below_one(bird, helpers, n):
    with pytest.raises(ValueError, match="n_steps must be an integer >= 1"):
        sim.rollout(bird, sim.init(bird), helpers.hold_controller, jnp.zeros(15), n)


def test_check_raises_on_runaway_qvel(mj, bird, hold_rollout):
    qvel = np.zeros(mj.nv)
    qvel[bird.dof_adr[0]] = 5.0 * bird.physics.qvel_limit
    s, _ = hold_rollout(sim.init(bird, qvel=qvel), jnp.zeros(15, jnp.float32))
    assert int(s.fail) == sim.FAIL_QVEL
    with pytest.raises(sim.SimulationDiverged, match=r"t = 0\.0000 s.*qvel"):
        sim.check(s, "test flight")


def test_check_raises_below_ground_at_the_right_time(mj, bird, hold_rollout):
    """Start low and at rest: the rigid fall crosses z = 0 at a step computed by hand."""
    g, dt, k_hit = bird.physics.gravity, bird.dt, 100
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    com_offset = d.subtree_com[_body(mj, "trunk"), 2] - d.qpos[2]
    # Put the mass centre halfway between its heights at steps k_hit - 1 and k_hit of the fall.
    drop = g * dt * dt * ((k_hit - 1) * k_hit / 2 + k_hit * (k_hit + 1) / 2) / 2
    qpos = mj.qpos0.copy()
    qpos[2] = drop - com_offset
    s, recs = hold_rollout(sim.init(bird, qpos=qpos), jnp.zeros(15, jnp.float32))
    com_z = np.asarray(recs["com"])[:, 2]
    assert com_z[k_hit - 1] > 0 > com_z[k_hit]
    assert int(s.fail) == sim.FAIL_GROUND
    assert float(s.fail_time) == pytest.approx(k_hit * dt, rel=1e-5)
    with pytest.raises(sim.SimulationDiverged, match=rf"t = {k_hit * dt:.4f} s.*below the ground"):
        sim.check(s)


def _failed_batch():
    # check() reads only fail and fail_time.
    return sim.State(
        data=None,
        theta=jnp.zeros(4),
        fail=jnp.asarray([0, 0, sim.FAIL_GROUND, sim.FAIL_NAN], jnp.int32),
        fail_time=jnp.asarray([np.nan, np.nan, 1.25, 0.5], jnp.float32),
    )


def test_check_passes_a_healthy_flight_and_reports_a_failed_batch(cruise_flight):
    s, _ = cruise_flight
    sim.check(s)  # no exception
    with pytest.raises(sim.SimulationDiverged, match=r"t = 1\.2500 s .*below the ground") as e:
        sim.check(_failed_batch())
    assert "batch member" in str(e.value) and "2 of 4 runs failed" in str(e.value)


def test_check_names_the_batch_member_plainly():
    with pytest.raises(sim.SimulationDiverged) as e:
        sim.check(_failed_batch())
    assert "(batch member (2,))" in str(e.value)


# ---------------------------------------------------------------------------------------------
# Replay of records in C MuJoCo
# ---------------------------------------------------------------------------------------------

N_REPLAY = 50


def test_records_replay_in_c_mujoco(mj, bird, compiled, cruise_flight, tmp_path):
    _, recs = cruise_flight
    # Through the file format: record.npz + model.xml, loaded back.
    record.save_record(str(tmp_path), recs, bird.xml)
    rec, mj_file = record.load_record(str(tmp_path))
    assert mj_file.nq == mj.nq and mj_file.opt.timestep == pytest.approx(mj.opt.timestep)
    for start in (0, 200):
        out = record.replay_c(mj_file, rec, start=start, n=N_REPLAY)
        np.testing.assert_allclose(out["qpos"], out["qpos_rec"], atol=REPLAY_QPOS_ATOL)
        np.testing.assert_allclose(out["qvel"], out["qvel_rec"], atol=REPLAY_QVEL_ATOL)
    # The replay is not trivially equal: the states move and the forces matter. Replaying
    # without the aerodynamic wrench must depart from the record by far more than the tolerance.
    no_aero = dict(rec, xfrc_applied=np.zeros_like(rec["xfrc_applied"]))
    out = record.replay_c(mj_file, no_aero, start=0, n=N_REPLAY)
    assert np.abs(out["qvel"] - out["qvel_rec"]).max() > 100 * REPLAY_QVEL_ATOL


def test_recorded_xfrc_equals_aero_of_recorded_state(mj, bird, cruise_flight, forward_aero):
    _, recs = cruise_flight
    d = mujoco.MjData(mj)
    wind = jnp.asarray(bird.physics.wind, jnp.float32)
    for k in range(0, len(recs["time"]), 40):
        qpos, qvel = recs["qpos"][k], recs["qvel"][k]
        x_rec = recs["xfrc_applied"][k].astype(float)
        x_jax = np.asarray(forward_aero(jnp.asarray(qpos), jnp.asarray(qvel), wind)["xfrc"], float)
        scale = np.abs(x_rec[:, :3]).max()
        # Same float32 computation on the same inputs.
        np.testing.assert_allclose(x_jax, x_rec, rtol=1e-5, atol=1e-6 * scale)
        # And the float64 reference on C MuJoCo kinematics (tolerances of tests/test_aero.py).
        d.qpos[:], d.qvel[:] = qpos, qvel
        mujoco.mj_forward(mj, d)
        *_, x_ref = ref.aero(mj, d, bird.morph, bird.physics.air_density, bird.physics.wind)
        np.testing.assert_allclose(x_rec[:, :3], x_ref[:, :3], rtol=1e-5, atol=1e-5 * scale)
        np.testing.assert_allclose(x_rec[:, 3:], x_ref[:, 3:], rtol=1e-5, atol=2e-5 * scale)


# ---------------------------------------------------------------------------------------------
# State dtypes under x64
# ---------------------------------------------------------------------------------------------


def test_step_keeps_state_dtypes_under_x64():
    with jax.enable_x64(True):
        b = model.build().bird
        s0 = sim.init(b)
        q = jnp.zeros(15)
        out = jax.eval_shape(lambda s: sim.step(b, s, q, q, False)[0], s0)
        in_dtypes = [x.dtype for x in jax.tree.leaves(s0)]
        out_dtypes = [x.dtype for x in jax.tree.leaves(out)]
    assert in_dtypes == out_dtypes


def test_population_chunks_fly_exactly_the_steps_and_stop_when_all_failed():
    """``sim.population_chunks``: chunks of the asked length and a shorter last one, records in
    step order along axis 1, only the kept fields, and no chunk after every member failed."""
    from types import SimpleNamespace

    calls = []

    def run(n, state, cstate, fail_at=None):
        start = cstate
        calls.append(n)
        steps = np.arange(start, start + n)
        recs = {"step": np.tile(steps, (2, 1)), "other": np.zeros((2, n))}
        failed = fail_at is not None and start + n >= fail_at
        fail = np.full(2, 1 if failed else sim.OK)
        return SimpleNamespace(fail=fail), start + n, recs

    state0 = SimpleNamespace(fail=np.zeros(2, int))
    recs, state, cstate = sim.population_chunks(run, state0, 0, 10, 4, keep=("step",))
    assert calls == [4, 4, 2] and cstate == 10 and set(recs) == {"step"}
    np.testing.assert_array_equal(recs["step"], np.tile(np.arange(10), (2, 1)))
    calls.clear()
    recs, _, cstate = sim.population_chunks(
        lambda n, s, c: run(n, s, c, fail_at=6), state0, 0, 10, 4
    )
    assert calls == [4, 4] and cstate == 8 and recs["step"].shape == (2, 8)
    assert set(recs) == {"step", "other"}
