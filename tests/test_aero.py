"""Aerodynamics, Eqs. (6)-(12): JAX (float32) against the NumPy float64 reference, hand cases,
shape of the Fig. 7 curves, and the degenerate incidences |v| = 0 and v parallel to n."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjx_bird.physics.aero import paper as aero
from mjx_bird.physics.aero import (
    paper_numpy as ref,  #: JAX vs NumPy force tolerance: rtol 1e-5 per component plus an atol of 1e-5 x the largest
)

#: surface force of the state. The JAX side runs the kinematic chain (10 bodies deep) and
#: |v|^2 in float32 (eps 6e-8); measured worst component error is ~2e-6 of the largest force.
FORCE_RTOL = 1e-5
FORCE_ATOL_REL = 1e-5
#: Torques about xipos are lever arm x force; the lever arm is a difference of two float32
#: positions ~10 m from the origin, each quantised to ~1e-6 m, so allow |F|max x 1e-5 m.
LEVER_ATOL_M = 1e-5
#: float32 rounding of a coefficient of O(1).
COEF_ATOL = 1e-5

N_RANDOM_STATES = 12

# Jitted once per shape: eager op-by-op dispatch of these small functions costs seconds per test.
surface_forces = jax.jit(aero.surface_forces)
lift_coefficient = jax.jit(aero.lift_coefficient)
drag_coefficient = jax.jit(aero.drag_coefficient)
tail_area = jax.jit(aero.tail_area, static_argnums=(1, 2))


def _ref_force_and_xfrc(mj, bird, qpos, qvel, wind):
    d = mujoco.MjData(mj)
    d.qpos[:] = qpos
    d.qvel[:] = qvel
    mujoco.mj_forward(mj, d)
    return ref.aero(mj, d, bird.morph, bird.physics.air_density, wind)


@pytest.mark.parametrize("with_wind", [False, True])
def test_jax_aero_matches_numpy_reference(mj, bird, forward_aero, helpers, with_wind):
    """Eqs. (6)-(10) and the xfrc wrench on random states, JAX vs float64 NumPy + C MuJoCo."""
    rng = np.random.default_rng(11 if with_wind else 7)
    for _ in range(N_RANDOM_STATES):
        qpos, qvel = helpers.random_state(bird, mj, rng)
        wind = (rng.normal(size=3) * 3).astype(np.float32) if with_wind else np.zeros(3, np.float32)
        lift, drag, alpha, xfrc = _ref_force_and_xfrc(mj, bird, qpos, qvel, wind.astype(float))
        out = forward_aero(jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32), wind)
        f_ref = lift + drag
        f_max = np.abs(f_ref).max()
        atol = FORCE_ATOL_REL * f_max
        np.testing.assert_allclose(out["lift"], lift, rtol=FORCE_RTOL, atol=atol)
        np.testing.assert_allclose(out["drag"], drag, rtol=FORCE_RTOL, atol=atol)
        np.testing.assert_allclose(out["alpha"], alpha, atol=1e-5)  # rad
        x = np.asarray(out["xfrc"], float)
        np.testing.assert_allclose(x[:, :3], xfrc[:, :3], rtol=FORCE_RTOL, atol=atol)
        np.testing.assert_allclose(
            x[:, 3:], xfrc[:, 3:], rtol=FORCE_RTOL, atol=atol + LEVER_ATOL_M * f_max
        )
        # Eq. (10): the wrench carries the whole aerodynamic force, nothing on the world body.
        np.testing.assert_allclose(x[:, :3].sum(0), f_ref.sum(0), rtol=FORCE_RTOL, atol=2 * atol)
        assert np.all(x[0] == 0)


def test_random_states_cover_both_signs_of_alpha(mj, bird, helpers):
    """Guard for the comparison above: the states must exercise stall, negative and positive
    lift, not one branch of the curves."""
    rng = np.random.default_rng(7)
    alphas = []
    for _ in range(N_RANDOM_STATES):
        qpos, qvel = helpers.random_state(bird, mj, rng)
        alphas.append(_ref_force_and_xfrc(mj, bird, qpos, qvel, np.zeros(3))[2])
    a = np.degrees(np.concatenate(alphas))
    assert a.min() < -30 and a.max() > 30
    assert np.any((a > -10) & (a < -5)) and np.any((a > 0) & (a < 15))


# ---------------------------------------------------------------------------------------------
# Fig. 7 curves
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "fn, points",
    [(lift_coefficient, ref.LIFT_POINTS), (drag_coefficient, ref.DRAG_POINTS)],
    ids=["lift", "drag"],
)
def test_coefficients_hit_control_points_and_stay_in_range(fn, points):
    x, y = np.array(points).T
    got = np.asarray(fn(jnp.asarray(np.radians(x), jnp.float32)))
    np.testing.assert_allclose(got, y, atol=COEF_ATOL)
    grid = np.linspace(-90.0, 90.0, 3601)
    dense = np.asarray(fn(jnp.asarray(np.radians(grid), jnp.float32)), float)
    assert dense.min() >= y.min() - COEF_ATOL and dense.max() <= y.max() + COEF_ATOL
    # The same PCHIP as SciPy's (Fritsch-Carlson with the three-point end slopes).
    want = (
        ref.lift_coefficient(np.radians(grid))
        if points is ref.LIFT_POINTS
        else (ref.drag_coefficient(np.radians(grid)))
    )
    np.testing.assert_allclose(dense, want, atol=COEF_ATOL)


def test_package_uses_the_fig7_points():
    assert aero.LIFT_POINTS == ref.LIFT_POINTS
    assert aero.DRAG_POINTS == ref.DRAG_POINTS


def test_lift_curve_shape():
    """Fig. 7: zero lift at -5 deg, maximum 1.8 at 15 deg (stall beyond), minimum at -10 deg."""
    grid = np.linspace(-90.0, 90.0, 1801)
    cl = np.asarray(lift_coefficient(jnp.asarray(np.radians(grid), jnp.float32)))
    # The extrema are flat (zero slope at the node), so float32 noise moves argmax a little.
    assert grid[np.argmax(cl)] == pytest.approx(15.0, abs=0.5)
    assert grid[np.argmin(cl)] == pytest.approx(-10.0, abs=0.5)
    assert np.all(cl[(grid > -5) & (grid < 90)] > 0)
    assert np.all(cl[(grid > -90) & (grid < -5)] < 0)
    cd = np.asarray(drag_coefficient(jnp.asarray(np.radians(grid), jnp.float32)))
    assert grid[np.argmin(cd)] == pytest.approx(0.0, abs=0.5) and np.all(cd > 0)


# ---------------------------------------------------------------------------------------------
# Eqs. (6)-(9) on single surfaces
# ---------------------------------------------------------------------------------------------


def _random_v_n(rng, n):
    v = rng.normal(size=(n, 3)) * 8.0
    nrm = rng.normal(size=(n, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    return v.astype(np.float32), nrm.astype(np.float32)


def test_surface_forces_match_reference_and_lift_is_perpendicular_to_drag():
    rng = np.random.default_rng(5)
    v, n = _random_v_n(rng, 200)
    area, rho = 0.07, 1.225
    lift, drag, alpha = (np.asarray(a, float) for a in surface_forces(v, n, area, rho))
    for k in range(len(v)):
        rl, rd, ra = ref.surface_force(v[k].astype(float), n[k].astype(float), area, rho)
        scale = 0.5 * rho * area * np.sum(v[k].astype(float) ** 2)  # dynamic pressure x S
        np.testing.assert_allclose(lift[k], rl, rtol=FORCE_RTOL, atol=1e-6 * scale)
        np.testing.assert_allclose(drag[k], rd, rtol=FORCE_RTOL, atol=1e-6 * scale)
        assert alpha[k] == pytest.approx(ra, abs=1e-5)
    cos = np.sum(lift * drag, 1) / (np.linalg.norm(lift, axis=1) * np.linalg.norm(drag, axis=1))
    assert np.abs(cos).max() < 1e-5
    # Drag along the relative air velocity (Eq. 6), never against it.
    assert np.all(np.sum(drag * v, 1) > 0)
    # Lift lies in the plane of v and n (Eq. 7): perpendicular to v x n.
    vxn = np.cross(v, n)
    sin = np.sum(lift * vxn, 1) / (np.linalg.norm(lift, axis=1) * np.linalg.norm(vxn, axis=1))
    assert np.abs(sin).max() < 1e-5


def test_lift_magnitude_is_eq8():
    """|F_L| = 1/2 |c_l(alpha)| rho S |v|^2 (|l| = 1) at generic incidences."""
    rng = np.random.default_rng(6)
    v, n = _random_v_n(rng, 200)
    lift, _, alpha = surface_forces(v, n, 0.05, 1.225)
    q = 0.5 * 1.225 * 0.05 * np.sum(v.astype(float) ** 2, 1)
    want = q * np.abs(ref.lift_coefficient(np.asarray(alpha, float)))
    np.testing.assert_allclose(
        np.linalg.norm(np.asarray(lift, float), axis=1), want, rtol=1e-5, atol=1e-6 * q.max()
    )


@pytest.mark.parametrize("pitch_deg", [2.0, 5.0, 12.0])
def test_hand_case_nose_up_plate_in_head_wind(pitch_deg):
    """Normal up, pitched nose-up by theta, flying forward at U: alpha = theta, lift up, drag back.

    Body x forward: nose-up pitch tilts n = (-sin th, 0, cos th); the air comes at v = (-U, 0, 0).
    """
    th, U, S, rho = math.radians(pitch_deg), 7.0, 0.08, 1.225
    n = jnp.asarray([-math.sin(th), 0.0, math.cos(th)], jnp.float32)
    v = jnp.asarray([-U, 0.0, 0.0], jnp.float32)
    lift, drag, alpha = surface_forces(v, n, S, rho)
    assert float(alpha) == pytest.approx(th, abs=1e-6)
    q = 0.5 * rho * S * U * U
    cl, cd = ref.lift_coefficient(th), ref.drag_coefficient(th)
    assert cl > 0
    np.testing.assert_allclose(lift, [0.0, 0.0, q * cl], atol=1e-5 * q)
    np.testing.assert_allclose(drag, [-q * cd, 0.0, 0.0], atol=1e-5 * q)
    # The same plate pitched nose-down by the same angle: alpha = -theta, lift of c_l(-theta).
    n_down = jnp.asarray([math.sin(th), 0.0, math.cos(th)], jnp.float32)
    lift_d, _, alpha_d = surface_forces(v, n_down, S, rho)
    assert float(alpha_d) == pytest.approx(-th, abs=1e-6)
    np.testing.assert_allclose(lift_d, [0.0, 0.0, q * ref.lift_coefficient(-th)], atol=1e-5 * q)


def test_forces_scale_with_speed_squared():
    rng = np.random.default_rng(8)
    v, n = _random_v_n(rng, 20)
    l1, d1, _ = surface_forces(v, n, 0.05, 1.225)
    l2, d2, _ = surface_forces(3.0 * v, n, 0.05, 1.225)
    np.testing.assert_allclose(l2, 9.0 * np.asarray(l1), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(d2, 9.0 * np.asarray(d1), rtol=1e-5, atol=1e-5)


def test_tail_area_eqs_11_12_by_hand():
    """Eq. (11) as a sector pi R^2 phi / 360; Eq. (12) phi = 1.78 q15 + u_bar_14 (deg)."""
    R, ubar14 = 0.3, math.radians(30.0)
    assert float(tail_area(0.0, R, ubar14)) == pytest.approx(math.pi * 0.09 * 30 / 360, 1e-6)
    q15 = math.radians(40.0)
    phi = 1.78 * 40.0 + 30.0
    assert float(tail_area(q15, R, ubar14)) == pytest.approx(math.pi * 0.09 * phi / 360, 1e-6)
    np.testing.assert_allclose(
        float(tail_area(q15, R, ubar14)), ref.tail_area(q15, R, ubar14), rtol=1e-6
    )


def test_tail_area_follows_the_spread_joint(bird):
    qpos = np.zeros(bird.mx.nq, np.float32)
    areas = []
    for spread in (0.0, 0.3, 0.6):
        qpos[bird.qpos_adr[14]] = spread
        areas.append(float(aero.surface_areas(bird, jnp.asarray(qpos))[-1]))
    assert areas[0] < areas[1] < areas[2]
    # The wing areas are the site planforms whatever the tail does.
    np.testing.assert_allclose(aero.surface_areas(bird, jnp.asarray(qpos))[:8], bird.site_area[:8])


# ---------------------------------------------------------------------------------------------
# Degenerate incidences: |v| = 0 and v parallel to n
# ---------------------------------------------------------------------------------------------

NORMALS = [
    np.array([0.0, 0.0, 1.0]),
    np.array([0.3, -0.4, 0.866]),
    np.array([-0.577, 0.577, 0.577]),
    np.array([0.267, 0.535, 0.802]),
]


def _total_force(v, n):
    lift, drag, _ = aero.surface_forces(v, n, 0.06, 1.225)
    return jnp.sum(lift + drag)


def _force(v, n):
    lift, drag, _ = aero.surface_forces(v, n, 0.06, 1.225)
    return lift + drag


grad_total_force = jax.jit(jax.grad(_total_force))
jacobian_force = jax.jit(jax.jacobian(_force))


def _unit(n):
    return jnp.asarray(n / np.linalg.norm(n), jnp.float32)


@pytest.mark.parametrize("k", range(len(NORMALS)))
def test_zero_speed_is_finite_with_finite_gradient(k):
    n = _unit(NORMALS[k])
    v = jnp.zeros(3, jnp.float32)
    lift, drag, alpha = surface_forces(v, n, 0.06, 1.225)
    for a in (lift, drag, alpha):
        assert np.all(np.isfinite(np.asarray(a)))
    # The force fades to zero with the speed (Eqs. 8-9 go as |v|^2; the guard leaves < 1 mN).
    assert float(jnp.linalg.norm(lift + drag)) < 1e-3
    g = grad_total_force(v, n)
    assert np.all(np.isfinite(np.asarray(g)))
    jac = jacobian_force(v, n)
    assert np.all(np.isfinite(np.asarray(jac)))


@pytest.mark.parametrize("speed", [1.0, 10.0, -10.0, 30.0])
@pytest.mark.parametrize("k", range(len(NORMALS)))
def test_v_parallel_to_normal_is_finite_with_finite_gradient(k, speed):
    n = _unit(NORMALS[k])
    v = speed * n
    lift, drag, alpha = surface_forces(v, n, 0.06, 1.225)
    for a in (lift, drag, alpha):
        assert np.all(np.isfinite(np.asarray(a)))
    assert abs(float(alpha)) == pytest.approx(math.pi / 2, abs=1e-3)
    # Full-plate drag: c_d(+/-90 deg) = 2 along v.
    q = 0.5 * 1.225 * 0.06 * speed**2
    np.testing.assert_allclose(drag, 2.0 * q * np.asarray(n) * np.sign(speed), rtol=1e-4)
    g = grad_total_force(v, n)
    assert np.all(np.isfinite(np.asarray(g)))
    jac = jacobian_force(v, n)
    assert np.all(np.isfinite(np.asarray(jac)))


def test_lift_bounded_by_eq8_when_v_parallel_to_normal():
    """|F_L| <= 1/2 |c_l| rho S |v|^2 must hold at every incidence, including alpha = 90 deg."""
    rng = np.random.default_rng(0)
    normals = NORMALS + list(rng.normal(size=(12, 3)))
    worst = 0.0
    for n0 in normals:
        n = _unit(n0)
        for speed in (1.0, 10.0, 30.0):
            lift, _, alpha = surface_forces(speed * n, n, 0.06, 1.225)
            q = 0.5 * 1.225 * 0.06 * speed**2
            bound = q * abs(float(ref.lift_coefficient(float(alpha))))
            worst = max(worst, float(jnp.linalg.norm(lift)) / bound)
    assert worst <= 1.0 + 1e-3
