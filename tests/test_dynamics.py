"""dynamics.py (dense-tree rigid-body terms) against MJX's own functions and C MuJoCo.

Every field the tree implementation writes is compared with the same field from MJX on random
states; the whole step is compared with MJX's pipeline and with C MuJoCo's mj_forward/mj_step
(float64) on the same inputs.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx
from mujoco.mjx._src import support

from mjx_bird.physics import (
    dynamics,
    mjcf,
    model,
    sim,
)

#: Tree vs MJX, float32 on both sides, same formulas, different summation order: fields of
#: magnitude O(1-10) agree to a few float32 ulps (measured <= 2e-6 absolute on qfrc_bias ~ 10).
ATOL = 2e-5
RTOL = 1e-5
#: Tree (float32) vs C MuJoCo (float64) on one state: rounding of the float32 side only.
C_RTOL = 1e-4
N_STATES = 8

_KIN_FIELDS = (
    "qpos",
    "xpos",
    "xquat",
    "xmat",
    "xanchor",
    "xaxis",
    "xipos",
    "ximat",
    "site_xpos",
    "site_xmat",
)


@pytest.fixture(scope="module")
def states(bird, mj, helpers):
    """N_STATES random flight states with random body wrenches, as one batched mjx.Data."""
    rng = np.random.default_rng(7)
    qpos, qvel = zip(*(helpers.random_state(bird, mj, rng) for _ in range(N_STATES)))
    qpos = np.array(qpos)
    qpos[:, 3:7] *= rng.uniform(0.7, 1.3, (N_STATES, 1))  # unnormalised quaternions
    xfrc = rng.normal(size=(N_STATES, mj.nbody, 6))
    xfrc[:, 0] = 0.0  # the world body carries nothing
    d0 = mjx.make_data(bird.mx, impl="jax")
    f32 = lambda a: jnp.asarray(a, jnp.float32)  # noqa: E731
    return jax.vmap(lambda q, v, x: d0.replace(qpos=q, qvel=v, xfrc_applied=x))(
        f32(qpos), f32(qvel), f32(xfrc)
    )


@pytest.fixture(scope="module")
def both(bird, states):
    """(mjx, tree) data after the position and velocity stages, and the generalised xfrc."""
    m = bird.mx

    @jax.jit
    @jax.vmap
    def run(d):
        a = mjx.fwd_velocity(m, mjx.fwd_position(m, d))
        b = dynamics.velocity(m, dynamics.position(m, d))
        return a, b, support.xfrc_accumulate(m, a), dynamics.xfrc_accumulate(m, b)

    return run(states)


def _close(a, b, what):
    np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=RTOL, atol=ATOL, err_msg=what)


def test_kinematics_equals_mjx(both):
    a, b, _, _ = both
    for f in _KIN_FIELDS:
        _close(getattr(a, f), getattr(b, f), f)
    # the unnormalised free-joint quaternions were normalised, as MJX does
    np.testing.assert_allclose(np.linalg.norm(np.asarray(b.qpos)[:, 3:7], axis=1), 1.0, rtol=1e-6)


def test_com_inertia_and_mass_matrix_equal_mjx(both):
    a, b, _, _ = both
    for f in ("subtree_com", "cdof"):
        _close(getattr(a, f), getattr(b, f), f)
    _close(a._impl.cinert, b._impl.cinert, "cinert")
    _close(a._impl.crb, b._impl.crb, "crb")
    _close(a._impl.M, b._impl.M, "M (sparse layout)")


def test_velocity_terms_equal_mjx(both):
    a, b, _, _ = both
    for f in ("cvel", "cdof_dot", "qfrc_bias", "qfrc_passive"):
        _close(getattr(a, f), getattr(b, f), f)
    _close(a._impl.actuator_velocity, b._impl.actuator_velocity, "actuator_velocity")
    assert np.abs(np.asarray(b.qfrc_bias)).max() > 1.0  # gravity and rates act: not trivially 0


def test_xfrc_accumulate_equals_mjx_and_hand_jacobian(bird, mj, states, both):
    _, b, qa, qb = both
    _close(qa, qb, "J^T xfrc")
    # hand check on state 0: qfrc = sum_b J_b(xipos_b)^T f_b + Jr_b^T tau_b, C MuJoCo jacobians
    d = mujoco.MjData(mj)
    d.qpos[:] = np.asarray(b.qpos[0], float)
    mujoco.mj_forward(mj, d)
    x = np.asarray(states.xfrc_applied[0], float)
    want = np.zeros(mj.nv)
    for body in range(1, mj.nbody):
        jp, jr = np.zeros((3, mj.nv)), np.zeros((3, mj.nv))
        mujoco.mj_jac(mj, d, jp, jr, d.xipos[body], body)
        want += jp.T @ x[body, :3] + jr.T @ x[body, 3:]
    np.testing.assert_allclose(np.asarray(qb[0]), want, rtol=C_RTOL, atol=1e-4)


def test_euler_step_equals_mjx_and_c_mujoco(bird, mj, states):
    """One step (ctrl = 0, the random xfrc) by the tree path, by MJX, and by C MuJoCo."""
    m = bird.mx

    @jax.jit
    @jax.vmap
    def run(d):
        a = mjx.fwd_acceleration(
            m, mjx.fwd_actuation(m, mjx.fwd_velocity(m, mjx.fwd_position(m, d)))
        )
        a = mjx.euler(m, a.replace(qacc=a.qacc_smooth))
        b = dynamics.velocity(m, dynamics.position(m, d))
        b = dynamics.euler(m, mjx.fwd_actuation(m, b))
        return a, b

    a, b = run(states)
    _close(a.qvel, b.qvel, "qvel after the step")
    _close(a.qpos, b.qpos, "qpos after the step")
    for k in range(2):
        d = mujoco.MjData(mj)
        d.qpos[:] = np.asarray(states.qpos[k], float)
        d.qvel[:] = np.asarray(states.qvel[k], float)
        d.xfrc_applied[:] = np.asarray(states.xfrc_applied[k], float)
        mujoco.mj_step(mj, d)
        np.testing.assert_allclose(np.asarray(b.qvel[k]), d.qvel, rtol=C_RTOL, atol=1e-4)
        np.testing.assert_allclose(np.asarray(b.qpos[k]), d.qpos, rtol=C_RTOL, atol=1e-5)
        # qacc holds the acceleration integrated: (M + h D)^-1 qfrc_smooth = (qvel' - qvel) / h
        dv = (d.qvel - np.asarray(states.qvel[k], float)) / mj.opt.timestep
        np.testing.assert_allclose(np.asarray(b.qacc[k]), dv, rtol=1e-3, atol=5e-2)


def test_wingbeat_tree_equals_mjx_pipeline(cruise_flight, helpers):
    """A whole flapping wingbeat with aero: sim.step with dynamics 'tree' (the session's
    cruise flight) vs 'mjx' from the same start."""
    from mjx_bird.cosine.generator import CosineParams

    bird_mjx = model.build(physics=dataclasses.replace(mjcf.Physics(), dynamics="mjx")).bird
    n = helpers.n_wingbeat(bird_mjx)
    s_tree, rec_tree = cruise_flight

    @jax.jit
    def run_mjx(s, p):
        s, _, recs = sim.rollout(bird_mjx, s, helpers.cosine_controller, p, n)
        return s, recs

    s_mjx, rec_mjx = run_mjx(
        helpers.forward_velocity_state(bird_mjx), CosineParams.make(helpers.DELTA_CRUISE)
    )
    # float32 rounding grows over 360 coupled steps but stays far below the physics (the
    # wingbeat moves the trunk ~2.5 m and swings the aero force by ~10 N)
    np.testing.assert_allclose(rec_tree["com"], np.asarray(rec_mjx["com"]), atol=1e-4)
    np.testing.assert_allclose(np.asarray(s_tree.data.qvel), np.asarray(s_mjx.data.qvel), atol=2e-3)
    np.testing.assert_allclose(
        rec_tree["xfrc_applied"], np.asarray(rec_mjx["xfrc_applied"]), atol=2e-3, rtol=1e-3
    )
    assert np.ptp(rec_tree["com"][:, 0]) > 1.0  # it flew


def test_unsupported_models_are_refused():
    ball = mujoco.MjModel.from_xml_string(
        "<mujoco><worldbody><body><joint type='ball'/><geom size='0.1'/></body>"
        "</worldbody></mujoco>"
    )
    with pytest.raises(ValueError, match="free and hinge joints only"):
        dynamics.check_model(ball)
    with pytest.raises(ValueError, match="dynamics must be 'tree' or 'mjx'"):
        mjcf.Physics(dynamics="fast").validate()
