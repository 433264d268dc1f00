"""Horseshoe lattice: the pure-JAX solve against LAPACK and at batch 1000, the regularised
Biot-Savart, its semi-infinite legs and the whole influence against the float64 reference, and
Prandtl's elliptic wing."""

import math
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics.aero import lattice, planform, unsteady, unsteady_numpy


def _vehicle_aic(n_sub=4, dihedral=0.3):
    a, b, c = planform.vehicle_strips(n_sub)
    # Bend the wings up (a flapping pose) so the AIC is not that of a flat wing.
    for p in (a, b):
        p[:, 2] = np.abs(p[:, 1]) * math.sin(dihedral)
    g = planform.flat_geom(a, b, c, math.radians(4.0))
    span, width, q, cp, _ = unsteady._frame(g)
    infl = lattice.influence(
        cp, g.a, g.b, unsteady.trail_direction(g), lattice.core_radius(g.a, g.b, g.chord)
    )  # fmt: skip
    return np.asarray(lattice.aic(infl, g.normal))


def test_solve_matches_lapack():
    A = _vehicle_aic()
    B = np.random.default_rng(0).normal(size=(A.shape[0], 2)).astype(np.float32)
    x = np.asarray(jax.jit(lattice.solve)(jnp.asarray(A), jnp.asarray(B)))
    ref = np.linalg.solve(A.astype(np.float64), B.astype(np.float64))
    # float32: relative error ~ cond(A) eps = 30 x 6e-8; 1e-5 leaves a margin of 5.
    assert np.abs(x - ref).max() / np.abs(ref).max() < 1e-5


def test_regularised_solve_matches_float64_damped_least_squares():
    A = _vehicle_aic(n_sub=2)  # the vehicle's 18 strips
    B = np.random.default_rng(2).normal(size=(A.shape[0], 2)).astype(np.float32)
    lam = 0.1
    x = np.asarray(jax.jit(lattice.solve_regularised, static_argnums=2)(A, B, lam))
    A64 = A.astype(np.float64)
    ref = np.linalg.solve(A64.T @ A64 + lam**2 * np.eye(A.shape[0]), A64.T @ B)
    # float32 normal equations: relative error ~ cond(A)^2 eps = 900 x 6e-8.
    assert np.abs(x - ref).max() / np.abs(ref).max() < 2e-4


def test_influence_wash_is_the_influences_normal_wash_and_components():
    a, b, c = planform.vehicle_strips(2)
    for p in (a, b):
        p[:, 2] = np.abs(p[:, 1]) * 0.3
    g = planform.flat_geom(a, b, c, math.radians(4.0))
    _, _, q, cp, _ = unsteady._frame(g)
    gamma = jnp.asarray(np.linspace(0.2, 1.0, g.chord.shape[0]), jnp.float32)

    @jax.jit
    def both(g, cp, q, gamma):
        t, core = unsteady.trail_direction(g), lattice.core_radius(g.a, g.b, g.chord)
        w = lattice.influence_wash(jnp.concatenate([cp, q]), g.a, g.b, t, core, g.normal)
        wn = lattice.aic(lattice.influence(cp, g.a, g.b, t, core), g.normal)
        return w, wn, lattice.influence(q, g.a, g.b, t, core), unsteady.induced(w[1:], gamma)

    w, wn, wq, v = jax.tree.map(np.asarray, both(g, cp, q, gamma))  # wq (P, N, 3)
    scale = np.abs(wq).max()
    np.testing.assert_allclose(w[0].T, wn, rtol=0, atol=1e-6 * scale)
    for k in range(3):
        np.testing.assert_allclose(w[1 + k].T, wq[:, :, k], rtol=0, atol=1e-6 * scale)
    # The induced velocity of a circulation is the influence's sum over the strips.
    ref = np.einsum("pnk,n->pk", wq, np.asarray(gamma))
    np.testing.assert_allclose(v, ref, rtol=0, atol=1e-5 * scale)


def test_solve_batched_1000_in_a_subprocess():
    code = textwrap.dedent("""
        import jax, jax.numpy as jnp, numpy as np
        from mjx_bird.physics.aero import lattice
        A = np.load("A.npy"); n = A.shape[0]
        rng = np.random.default_rng(1)
        As = jnp.asarray(A[None] * (1 + 0.01 * rng.normal(size=(1000, n, n))), jnp.float32)
        Bs = jnp.asarray(rng.normal(size=(1000, n)), jnp.float32)
        x = jax.jit(jax.vmap(lattice.solve))(As, Bs).block_until_ready()
        ref = np.linalg.solve(np.asarray(As, np.float64), np.asarray(Bs, np.float64)[..., None])[..., 0]
        print(float(np.abs(np.asarray(x) - ref).max() / np.abs(ref).max()))
    """)
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        np.save(os.path.join(d, "A.npy"), _vehicle_aic(n_sub=2))
        env = {**os.environ, "PYTHONPATH": os.getcwd(), "JAX_PLATFORMS": "cpu"}
        r = subprocess.run(
            [sys.executable, "-c", code],
            cwd=d,
            env=env,
            capture_output=True,
            text=True,
            timeout=120,
        )
    assert r.returncode == 0, r.stderr[-2000:]
    assert float(r.stdout.strip().splitlines()[-1]) < 1e-4


def test_segment_velocity_regular_on_and_off_the_line():
    a, b = jnp.array([0.0, 0.0, 0.0]), jnp.array([1000.0, 0.0, 0.0])
    # Off the line, a long segment is an infinite line: 1/(2 pi h) at h = 0.1 m (core 1e-4 m).
    v = lattice.segment_velocity(jnp.array([500.0, 0.1, 0.0]), a, b, jnp.float32(1e-4))
    np.testing.assert_allclose(float(v[2]), 1 / (2 * math.pi * 0.1), rtol=1e-4)

    def speed(p):
        return jnp.sum(
            lattice.segment_velocity(p, jnp.array([0.0, 0, 0]), jnp.array([1.0, 0, 0]), 1e-3) ** 2
        )

    for p in (
        [0.5, 0.0, 0.0],
        [2.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
    ):  # on, extension, ends
        val, grad = jax.value_and_grad(speed)(jnp.array(p))
        assert np.isfinite(float(val)) and np.all(np.isfinite(np.asarray(grad))), p


def test_semi_infinite_leg_is_the_long_segments_limit():
    # A semi-infinite line along +x seen from abreast of its start at +y: half an infinite
    # line's 1/(2 pi h), along +z (right-hand rule).
    n, t, core = np.zeros(3), np.array([1.0, 0.0, 0.0]), 1e-4
    xyz = lattice._xyz
    p = jnp.asarray([[0.0, 0.1, 0.0], [0.3, -0.2, 0.1], [-0.5, 0.05, 0.3], [2.0, 0.0, 0.4]])

    def leg(n):
        r = lattice._rel(xyz(p), xyz(jnp.asarray(n)[None]))
        v = lattice._leg(r, lattice._inv_norm(r), xyz(jnp.asarray(t)), jnp.asarray([core]))
        return np.stack([x[0] for x in v], -1)

    v = leg(n)
    np.testing.assert_allclose(v[0], [0.0, 0.0, 1 / (4 * math.pi * 0.1)], rtol=1e-5, atol=1e-7)
    # Elsewhere: the segment law with its far end 10 km downstream.
    far = lattice.segment_velocity(
        p.astype(jnp.float32), jnp.asarray(n), jnp.asarray(1e4 * t), jnp.float32(core)
    )
    np.testing.assert_allclose(v, np.asarray(far), rtol=2e-4, atol=1e-6)


def test_influence_matches_the_float64_segment_law():
    # The vehicle's strips in a flapping pose, its control and quarter-chord points: the JAX
    # lattice (float32) against the NumPy reference's horseshoes (float64), every coefficient.
    # The quarter-chord points are the bound vortices' midpoints in both (a point on its own
    # vortex line, where the core's field turns by 1 / (2 pi r_c^2) per metre off it: a point
    # rounded off the line in float32 and read in float64 would move it by 1e-5).
    a, b, c = planform.vehicle_strips(2)
    for p in (a, b):
        p[:, 2] = np.abs(p[:, 1]) * math.sin(0.3)
    g = planform.flat_geom(a, b, c, math.radians(4.0))
    span, width, q, cp, _ = unsteady._frame(g)
    t = unsteady.trail_direction(g)
    w = np.asarray(
        lattice.influence(
            jnp.concatenate([cp, q]), g.a, g.b, t, lattice.core_radius(g.a, g.b, g.chord)
        )
    )
    a64, b64 = np.asarray(g.a, np.float64), np.asarray(g.b, np.float64)
    pts = np.concatenate([np.asarray(cp, np.float64), 0.5 * (a64 + b64)])
    ref = unsteady_numpy.horseshoes(
        pts, a64, b64, np.asarray(t, np.float64), np.asarray(g.chord, np.float64)
    )
    assert float(np.max(np.abs(w - ref))) < 1e-6 * float(np.max(np.abs(ref)))


def test_prandtl_elliptic_wing():
    # Near-field Kutta-Joukowski converges as e = 1 + 1.26 / n (1.031 at n = 40, 1.015 at 80).
    ar, n, span = 8.0, 64, 1.0
    y = -span / 2 * np.cos(np.linspace(0, np.pi, n + 1))  # cosine spacing
    ym = 0.5 * (y[1:] + y[:-1])
    chord = 4 * span / (math.pi * ar) * np.sqrt(1 - (2 * ym / span) ** 2)
    zero = np.zeros(n)
    a, b = np.stack([zero, y[:-1], zero], 1), np.stack([zero, y[1:], zero], 1)
    fig = planform.planform_figures(a, b, chord, alpha=math.radians(4.0))
    assert abs(fig["e"] - 1.0) < 0.03
    ar_strips = fig["AR"]
    assert abs(fig["lift_slope"] / (2 * math.pi * ar_strips / (ar_strips + 2)) - 1) < 0.05


def test_wake_cone_leaves_the_stream_of_flight_and_bounds_a_sideslip(monkeypatch):
    back = jnp.asarray([-1.0, 0.0, 0.0])
    # Inside the cone (5 deg of incidence, 20 deg of sideslip): unchanged.
    for t in ([-math.cos(0.087), 0.0, math.sin(0.087)], [-math.cos(0.35), math.sin(0.35), 0.0]):
        t = jnp.asarray(t)
        assert float(jnp.max(jnp.abs(unsteady.wake_cone(t, back) - t))) < 1e-5
    # Along the span: leaned back to the cone's 45 deg edge.
    side = np.asarray(unsteady.wake_cone(jnp.asarray([0.0, 1.0, 0.0]), back))
    np.testing.assert_allclose(side, [-math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=1e-3)
    # A flat wing meeting its own stream ahead whose flight path (the lattice's wake) turns
    # from ahead to along the span, as a spinning vehicle's does: the induced velocity at its
    # quarter-chord points stays of the order of the straight flight's; without the cone the
    # legs run along the bound vortices and it grows without bound (82 m/s at 89 deg).
    a, b, c = planform.vehicle_strips(2)
    cfg = unsteady.Config(
        circulation_lag=False, added_mass=False, separation=False, profile_drag=False
    )

    def induced_max(beta, tan_max=None):
        g = planform.flat_geom(a, b, c, math.radians(8.0), speed=6.0)
        g = g.replace(stream=jnp.asarray([-6.0 * math.cos(beta), 6.0 * math.sin(beta), 0.0]))
        if tan_max is not None:
            monkeypatch.setattr(unsteady, "WAKE_CONE_TAN", tan_max)
        qs = unsteady.quasi_steady_circulation(cfg, g)
        gamma = qs["gamma_motion"] + qs["gamma_air"]
        return float(jnp.max(jnp.linalg.norm(unsteady.induced(qs["w_q"], gamma), axis=-1)))

    ahead = induced_max(0.0)
    for deg in (60.0, 80.0, 89.0, 90.0):
        assert induced_max(math.radians(deg)) < 5.0 * ahead, deg
    assert induced_max(math.radians(89.0), tan_max=1e6) > 30.0 * ahead
