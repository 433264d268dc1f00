"""The "unsteady" aerodynamics (``aero.unsteady`` + ``aero.vehicle``, JAX float32 on MJX) against
its independent NumPy float64 reference on C MuJoCo (``aero.unsteady_numpy``): on random flapping
states, and by replaying recorded flights (still air, and a headwind with an updraft and
turbulence) step by step from the record alone, the model's state chain included.

The vehicle flies near the world origin here (a 0.5 m perch): the JAX lattice evaluates its
vortices in world coordinates, and in float32 the induced velocity at each strip's quarter chord,
which lies on its own bound vortex, picks up rounding of order Gamma ulp(|x|) / (2 pi r_c^2).
Measured against the reference: 3e-5 of the largest force at 10 m from the origin, 1e-3 at
100 m, 4e-3 at 500 m, 1e-2 at 2 km (``test_jax_forces_do_not_depend_on_where_the_vehicle_is``,
expected to fail until the lattice works in coordinates relative to the vehicle). In float64
(``jax_enable_x64``) the JAX model equals the reference to 1e-7 of the largest strip force.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.physics import airfield, model, sim, wind
from mjx_bird.physics.aero import unsteady_numpy as ref
from mjx_bird.physics.aero import vehicle
from mjx_bird.physics.morphology import seagull_vehicle

#: Float32 (JAX) against float64 (NumPy) on random flapping states at the origin: the largest
#: difference of a wrench component, relative to the state's largest force component (torques:
#: to it times ``ARM``). Measured (6 states): forces 3.5e-6, torques 4.9e-7.
XFRC_RTOL = 1e-4
#: The replayed records: every step's recomputed xfrc against the record's, relative to the
#: record's largest force (torques: times ``ARM``). Measured: still air 7.0e-6 / 6.0e-7, headwind
#: with updraft and turbulence 2.2e-6 / 4.0e-7.
REPLAY_RTOL = 1e-4
#: The state: each column's largest difference, relative to that column's largest |value| (in the
#: record, or over the random states). Measured: random states 8.9e-6, still air 8.3e-6, moving
#: air 3.7e-6.
STATE_RTOL = 1e-4
#: Steps of the recorded flights: 0.2 s at the default 1/540 s step.
N_STEPS = 108
#: m: the torques' errors are measured against the largest force times this arm (the semispan is
#: 1.1 m; a force applied ARM x rtol off its point shows as a torque error of rtol).
ARM = 1.0
#: m: the perch, low so the flights stay within a metre of the origin (see the module doc).
PERCH = 0.5


@pytest.fixture(scope="module")
def compiled():
    morph = dataclasses.replace(seagull_vehicle(), perch_height=PERCH)
    return model.build(morph, model.Physics(aero="unsteady"))


@pytest.fixture(scope="module")
def guidance(compiled):
    """The cosine guidance holding the perch height, its state and the wingbeat frequency."""
    bird = compiled.bird
    gains = G.GuidanceGains()
    reference = G.hold_reference(bird.morph.perch_height, 0.0)
    ctrl, freq = G.frequency_controller(
        bird, G.controller(reference, gains, "range", None), gains, None
    )
    return ctrl, G.init_controller(None, 1.0), freq


@pytest.fixture(scope="module")
def still_rollout(compiled, guidance):
    """The jitted still-air rollout of N_STEPS (compiled once; the random states reuse it: a
    record's first step is the aerodynamics of the state it starts from)."""
    bird = compiled.bird
    ctrl, cstate, _ = guidance
    fn = jax.jit(lambda s, c: sim.rollout(bird, s, ctrl, c, N_STEPS)[2])
    return lambda state: jax.tree.map(np.asarray, fn(state, cstate))


def _f32(x):
    return np.asarray(x, np.float32).astype(np.float64)


def _flapping_state(compiled, rng, origin=(0.0, 0.0, 0.0)):
    """A random flapping state at ``origin``: the cosine generator's pose at a random wingbeat
    angle and amplitudes (asymmetric wings, tail spread), its rates with noise, a random attitude
    and a 6-12 m/s flight velocity, and a random model state about that flow.

    Returns (qpos, qvel, aero_state), float32 values in float64 arrays."""
    mj, bird = compiled.mj, compiled.bird
    theta = rng.uniform(0.0, 2.0 * math.pi)
    params = CosineParams.make(rng.uniform(0.3, 0.9), rng.uniform(0.3, 0.9), rng.uniform(0.0, 0.8))
    q, dq = (np.asarray(x, float) for x in cosine_targets(bird, jnp.asarray(theta), params))
    qpos = mj.qpos0.copy()
    qpos[:3] = origin
    quat = np.zeros(4)
    mujoco.mju_euler2Quat(quat, rng.normal(0.0, [0.15, 0.15, 0.5]), "xyz")
    qpos[3:7] = quat
    qpos[list(bird.qpos_adr)] = q
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, quat)
    qvel = np.zeros(mj.nv)
    qvel[:3] = R.reshape(3, 3) @ [
        rng.uniform(6.0, 12.0),
        rng.normal(0.0, 0.5),
        rng.normal(0.0, 1.0),
    ]
    qvel[3:6] = rng.normal(0.0, 0.5, 3)
    qvel[list(bird.dof_adr)] = dq + rng.normal(0.0, 0.5, 15)
    qpos, qvel = _f32(qpos), _f32(qvel)
    # The model's state: about the quasi-steady values of this flow (the reference's from a zero
    # state), lags displaced, a normal acceleration, a partly separated flow.
    d = _data(mj, qpos, qvel)
    qs = ref.aero(mj, d, bird.morph, np.zeros((18, 9)), bird.dt)["state"]
    n = len(qs)
    gm, ga, vn = qs[:, 4], qs[:, 5], qs[:, 6]
    st = np.stack(
        [
            gm * rng.uniform(0.7, 1.3, n),
            gm * rng.uniform(0.7, 1.3, n),
            ga + rng.normal(0.0, 0.05, n),
            ga + rng.normal(0.0, 0.05, n),
            gm * rng.uniform(0.9, 1.1, n),
            ga + rng.normal(0.0, 0.05, n),
            vn + rng.normal(0.0, 0.2, n),
            rng.normal(0.0, 30.0, n),
            rng.uniform(0.3, 1.0, n),
        ],
        axis=1,
    )
    return qpos, qvel, _f32(st)


def _data(mj, qpos, qvel):
    d = mujoco.MjData(mj)
    d.qpos[:], d.qvel[:] = qpos, qvel
    mujoco.mj_forward(mj, d)
    return d


def _jax_first_step(compiled, guidance, still_rollout, qpos, qvel, st):
    """The JAX model's xfrc (nbody, 6) and new state (N, 9) at (qpos, qvel, st)."""
    state = sim.init(compiled.bird, qpos, qvel, frequency=guidance[2], aero_state=st)
    rec = still_rollout(state)
    np.testing.assert_array_equal(rec["aero_state"][0], st.astype(np.float32))
    return rec["xfrc_applied"][0].astype(float), rec["aero_state"][1].astype(float)


def _rel_err(x, y):
    """Largest |x - y| of the force and of the torque columns, relative to y's largest force
    (the torques' to it times ``ARM``)."""
    e = np.abs(x - y)
    f = np.abs(y[..., :3]).max()
    return e[..., :3].max() / f, e[..., 3:].max() / (f * ARM)


def test_random_flapping_states_match_the_numpy_reference(compiled, guidance, still_rollout):
    mj, bird = compiled.mj, compiled.bird
    rng = np.random.default_rng(7)
    worst = np.zeros(3)
    new_n, new_j = [], []
    for _ in range(6):
        qpos, qvel, st = _flapping_state(compiled, rng)
        x_j, s_j = _jax_first_step(compiled, guidance, still_rollout, qpos, qvel, st)
        out = ref.aero(mj, _data(mj, qpos, qvel), bird.morph, st, bird.dt, bird.physics.air_density)
        x_n = out["xfrc"]
        # A real flow: forces of the order of the weight, every term at work.
        assert np.abs(x_n[:, :3]).max() > 1.0
        for part in ("circulatory", "separated", "added_mass", "profile"):
            assert np.abs(out[part]).max() > 1e-3, part
        assert out["f"].min() < 0.9
        worst[:2] = np.maximum(worst[:2], _rel_err(x_j, x_n))
        new_n.append(out["state"])
        new_j.append(s_j)
    new_n, new_j = np.array(new_n), np.array(new_j)
    scale = np.maximum(np.abs(new_n).max(axis=(0, 1)), 1e-9)
    rel = np.abs(new_j - new_n).max(axis=(0, 1)) / scale
    worst[2] = rel.max()
    print(f"random states: xfrc force {worst[0]:.1e}, torque {worst[1]:.1e}, state {worst[2]:.1e}")
    assert worst[0] < XFRC_RTOL and worst[1] < XFRC_RTOL, worst
    assert rel.max() < STATE_RTOL, dict(zip(ref.COLUMNS, rel))


def test_numpy_reference_is_invariant_under_translation(compiled):
    """Float64: the reference's forces and torques about the mass centres do not depend on where
    the vehicle is (500 m out, 10 m up), nor on the heading, with the wind turned alike."""
    mj, bird = compiled.mj, compiled.bird
    rng = np.random.default_rng(3)
    qpos, qvel, st = _flapping_state(compiled, rng)
    w = np.array([1.0, -2.0, 0.5])
    x0 = ref.aero(mj, _data(mj, qpos, qvel), bird.morph, st, bird.dt, wind=w)["xfrc"]
    far = qpos.copy()
    far[:3] += (500.0, 0.0, 10.0)
    x1 = ref.aero(mj, _data(mj, far, qvel), bird.morph, st, bird.dt, wind=w)["xfrc"]
    np.testing.assert_allclose(x1, x0, rtol=0, atol=1e-9 * np.abs(x0).max())
    # Turned by 90 deg about z: the vehicle, its velocity and the wind.
    rz = np.zeros(4)
    mujoco.mju_axisAngle2Quat(rz, [0.0, 0.0, 1.0], math.pi / 2)
    R = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    turned, tv = qpos.copy(), qvel.copy()
    turned[:3] = R @ qpos[:3]
    mujoco.mju_mulQuat(turned[3:7], rz, qpos[3:7])
    tv[:3] = R @ qvel[:3]
    x2 = ref.aero(mj, _data(mj, turned, tv), bird.morph, st, bird.dt, wind=R @ w)["xfrc"]
    np.testing.assert_allclose(x2[:, :3], x0[:, :3] @ R.T, atol=1e-9 * np.abs(x0).max())
    np.testing.assert_allclose(x2[:, 3:], x0[:, 3:] @ R.T, atol=1e-9 * np.abs(x0).max())


def test_jax_forces_do_not_depend_on_where_the_vehicle_is(compiled, guidance, still_rollout):
    """Flapping states at the origin and 500 m out, 10 m up: in float32 the wrenches should agree
    to about ulp(500 m) / span = 3e-5 of them (the reference's agree to 1e-9); the lattice is
    solved about the strips' centre (in world coordinates the error was 4e-3)."""
    rng = np.random.default_rng(7)
    worst = np.zeros(2)
    for _ in range(4):
        qpos, qvel, st = _flapping_state(compiled, rng)
        x0, _ = _jax_first_step(compiled, guidance, still_rollout, qpos, qvel, st)
        far = qpos.copy()
        far[:3] += (500.0, 0.0, 10.0)
        x1, _ = _jax_first_step(compiled, guidance, still_rollout, far, qvel, st)
        worst = np.maximum(worst, _rel_err(x1, x0))
    assert worst.max() < 5e-4, worst


# ---------------------------------------------------------------------------------------------
# Recorded flights
# ---------------------------------------------------------------------------------------------


def _gusty_air():
    """A 4 m/s headwind, a 1 - cosine updraft (3 m/s over 2 m) and light turbulence."""
    return (
        wind.AirSpec(
            steady=(-4.0, 0.0, 0.0),
            gusts=(wind.GustSpec(3.0, 2.0, (0.0, 0.3, 1.0), start_time=0.0),),
            turbulence=wind.TurbulenceSpec("light", seed=2),
        )
        .validate()
        .air()
    )


@pytest.fixture(scope="module")
def perch_state(compiled, guidance):
    """At rest on the perch with ``sim.init``'s default model state (the fully developed flow of
    no motion, ``vehicle.initial_state``), here jitted: eagerly it costs more than a compile."""
    bird = compiled.bird
    state = sim.init(bird, frequency=guidance[2], aero_state=np.zeros((18, 9), np.float32))
    fn = jax.jit(lambda d: vehicle.pack(vehicle.initial_state(bird, sim.kinematics(bird, d))))
    return sim.init(bird, frequency=guidance[2], aero_state=np.asarray(fn(state.data)))


@pytest.fixture(scope="module")
def still_record(still_rollout, perch_state):
    """0.2 s of the cosine guidance from the perch in still air."""
    return still_rollout(perch_state)


@pytest.fixture(scope="module")
def gusty_record(compiled, guidance, perch_state):
    """The same in a 4 m/s headwind with a 3 m/s updraft gust and light turbulence."""
    bird = compiled.bird
    ctrl, cstate, _ = guidance
    air = _gusty_air()
    fn = jax.jit(lambda s, c, a: sim.rollout(bird, s, ctrl, c, N_STEPS, air=a)[2])
    return jax.tree.map(np.asarray, fn(perch_state, cstate, air)), air


def _replay(compiled, rec):
    mj, bird = compiled.mj, compiled.bird
    x, info = ref.replay_forces(mj, bird.morph, rec, bird.dt, bird.physics.air_density)
    x_rec = rec["xfrc_applied"].astype(float)
    return x, x_rec, info


def _check_replay(x, x_rec, info, what):
    # Per step, relative to the record's largest force (torque): the flights start at rest.
    ef, et = _rel_err(x, x_rec)
    rel = info["state_rel"]
    print(f"{what}: xfrc force {ef:.1e}, torque {et:.1e}, state {rel.max():.1e}")
    assert ef < REPLAY_RTOL and et < REPLAY_RTOL, (ef, et)
    assert rel.max() < STATE_RTOL, dict(zip(ref.COLUMNS, rel))


def test_still_air_record_replays(compiled, still_record):
    rec = still_record
    assert "air_velocity" not in rec and rec["aero_state"].shape == (N_STEPS, 18, 9)
    x, x_rec, info = _replay(compiled, rec)
    # Not a trivial record: the vehicle falls and flaps, the lattice carries circulation.
    assert np.abs(x_rec[..., :3]).max() > 0.2 and np.abs(rec["aero_state"][..., 4]).max() > 0.1
    _check_replay(x, x_rec, info, "still air")


def test_gusty_air_record_replays(compiled, gusty_record):
    mj, bird = compiled.mj, compiled.bird
    rec, air = gusty_record
    assert rec["air_velocity"].shape == (N_STEPS, 19, 3)
    x, x_rec, info = _replay(compiled, rec)
    _check_replay(x, x_rec, info, "gusty air")
    assert np.abs(rec["aero_state"][..., 5]).max() > 0.1  # the air part's circulation
    # The air was sampled at the reference's strip quarter-chord points and the trunk's mass
    # centre; it varies across the vehicle; and it matters: the still-air replay is far off.
    for k in (0, N_STEPS // 2, N_STEPS - 1):
        d = _data(mj, rec["qpos"][k], rec["qvel"][k])
        g = ref.strips(mj, d, bird.morph)
        pts = np.concatenate([g["q"], d.xipos[g["trunk"]][None]])
        field = np.asarray(airfield.velocity(air, jnp.asarray(rec["time"][k]), jnp.asarray(pts)))
        np.testing.assert_allclose(rec["air_velocity"][k], field, atol=1e-4)
    spread = rec["air_velocity"].max(axis=1) - rec["air_velocity"].min(axis=1)
    assert spread.max() > 0.01
    still = {k: v for k, v in rec.items() if k != "air_velocity"}
    x_still, _ = ref.replay_forces(
        mj, bird.morph, still, bird.dt, bird.physics.air_density, state_rtol=None
    )
    assert np.abs(x_still - x_rec)[..., :3].max() > 100 * REPLAY_RTOL * np.abs(x_rec[..., :3]).max()
