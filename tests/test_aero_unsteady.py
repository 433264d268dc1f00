"""The unsteady strip model: added mass by hand and its explicit coupling, mirror symmetry,
Galilean invariance, gradients at zero airspeed and edge-on, body drag."""

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from aero_strips import H, U, f32, rollout, strip

from mjx_bird.physics.aero import planform, unsteady

AM_ONLY = unsteady.Config(
    finite_span=False, circulation_lag=False, separation=False, profile_drag=False
)


def test_added_mass_by_hand():
    acc, n = 3.0, 60  # m/s^2 along +n, still air, from rest
    t = np.arange(n) * H
    v = np.stack([0 * t, 0 * t, -acc * t], axis=1)  # minus the plate's velocity
    out = rollout(AM_ONLY, strip(v[0]), strip(v, width=0.4, chord=0.2))
    expected = 1.225 * math.pi * 0.2**2 / 4 * 0.4 * acc  # rho pi c^2/4 span a, N
    np.testing.assert_allclose(float(out["added_mass"][-1, 0, 2]), -expected, rtol=1e-3)


@functools.partial(jax.jit, static_argnums=0)
def _plate_in_still_air(config, mass, force, n=200):
    """A plate (c 0.2 m, span 0.4 m) of ``mass`` kg pushed along its normal by ``force`` N,
    the added-mass force applied explicitly as the simulation will."""
    g0 = strip(np.zeros(3), width=0.4, chord=0.2)

    def step(carry, _):
        state, u = carry
        vz = jnp.reshape(-u, (1, 1))
        v = jnp.concatenate([jnp.zeros((1, 2)), vz], axis=1)
        g = g0.replace(v_motion_cp=v, v_motion_mid=v)
        out, state = unsteady.strip_forces(config, g, state, H)
        acc = (force + out["added_mass"][0, 2]) / mass
        return (state, u + H * acc), acc

    return jax.lax.scan(step, (unsteady.initial(config, g0), f32(0.0)), None, length=n)[1]


def test_added_mass_explicit_coupling_is_stable():
    m_a = 1.225 * math.pi * 0.2**2 / 4 * 0.4  # 0.0154 kg
    for ratio in (0.77, 3.0):  # the hand (0.02 kg); a light strip
        acc = np.asarray(_plate_in_still_air(AM_ONLY, m_a / ratio, 0.1))
        np.testing.assert_allclose(acc[-1], 0.1 / (m_a / ratio + m_a), rtol=1e-3)
    raw = AM_ONLY.replace(am_tau=0.0)  # no low-pass: diverges at m_a > m
    acc = np.asarray(_plate_in_still_air(raw, m_a / 3.0, 0.1))
    assert not np.isfinite(acc[-1]) or abs(acc[-1]) > 1e3


def _vehicle(n_sub=2, seed=0):
    a, b, c = planform.vehicle_strips(n_sub)
    n = len(c)
    rng = np.random.default_rng(seed)
    y = 0.5 * (a[:, 1] + b[:, 1])
    # Asymmetric flapping pose: per strip z offsets and velocities (left and right differ).
    for p in (a, b):
        p[:, 2] = 0.3 * np.abs(p[:, 1]) * (1 + 0.3 * np.sign(p[:, 1]))
    vm = np.tile([-U, 0.0, 0.5], (n, 1)) + rng.normal(scale=0.5, size=(n, 3))
    va = rng.normal(scale=0.3, size=(n, 3))
    span = b - a
    nrm = np.cross([1.0, 0, 0], span / np.linalg.norm(span, axis=1, keepdims=True))
    g = unsteady.StripGeom(
        a=f32(a), b=f32(b), chord_dir=f32(np.tile([1.0, 0, 0], (n, 1))), normal=f32(nrm),
        chord=f32(c), v_motion_cp=f32(vm), v_air_cp=f32(va), v_motion_mid=f32(vm + 0.1),
        v_air_mid=f32(va),
    )  # fmt: skip
    return g, y


def _mirror(g):
    M = np.array([1.0, -1.0, 1.0], np.float32)
    rev = lambda x: jnp.asarray(np.asarray(x)[::-1])  # noqa: E731
    return unsteady.StripGeom(
        a=rev(g.b) * M, b=rev(g.a) * M, chord_dir=rev(g.chord_dir) * M, normal=rev(g.normal) * M,
        chord=rev(g.chord), v_motion_cp=rev(g.v_motion_cp) * M, v_air_cp=rev(g.v_air_cp) * M,
        v_motion_mid=rev(g.v_motion_mid) * M, v_air_mid=rev(g.v_air_mid) * M,
    )  # fmt: skip


_FULL = unsteady.Config()
_step = jax.jit(unsteady.strip_forces, static_argnums=(0, 3))
_initial = jax.jit(unsteady.initial, static_argnums=0)


def test_mirror_geometry_gives_mirror_forces():
    g, _ = _vehicle()
    g0, _ = _vehicle(seed=1)
    out, _ = _step(_FULL, g, _initial(_FULL, g0), H)
    gm = _mirror(g)
    outm, _ = _step(_FULL, gm, _initial(_FULL, _mirror(g0)), H)
    M = np.array([1.0, -1.0, 1.0])
    scale = np.abs(np.asarray(out["force"])).max()
    np.testing.assert_allclose(np.asarray(outm["force"])[::-1] * M, out["force"], atol=1e-4 * scale)
    np.testing.assert_allclose(
        np.asarray(outm["moment"])[::-1] * -M, out["moment"], atol=1e-4 * scale
    )


def test_galilean_motion_or_wind():
    n = 1500
    v = np.array([-U * math.cos(0.1), 0.0, U * math.sin(0.1)])
    still = strip(np.zeros(3))
    moving = rollout(_FULL, still, strip(np.tile(v, (n, 1))))["force"][-1, 0]
    windy = rollout(_FULL, still, strip(np.zeros((n, 3)), v_air=np.tile(v, (n, 1))))["force"][-1, 0]
    np.testing.assert_allclose(np.asarray(windy), np.asarray(moving), rtol=1e-4, atol=1e-5)


@pytest.mark.slow  # a reverse-mode compile of the strip model (~27 s): full suite only
def test_gradients_finite_at_rest_edge_on_and_normal():
    g, _ = _vehicle()
    st = _initial(_FULL, g)

    def loss(g):
        out, new = unsteady.strip_forces(_FULL, g, st, H)
        return jnp.sum(out["force"] ** 2) + jnp.sum(out["moment"]) + jnp.sum(new.f)

    grad = jax.jit(jax.grad(loss))
    n = g.chord.shape[0]
    zero = jnp.zeros((n, 3))
    span_dir = jnp.tile(jnp.array([0.0, 3.0, 0.0]), (n, 1))
    normal_flow = 3.0 * g.normal
    cases = {
        "rest": dict(v_motion_cp=zero, v_motion_mid=zero, v_air_cp=zero, v_air_mid=zero),
        "edge-on": dict(v_motion_cp=span_dir, v_motion_mid=span_dir, v_air_cp=zero, v_air_mid=zero),
        "normal": dict(
            v_motion_cp=normal_flow, v_motion_mid=normal_flow, v_air_cp=zero, v_air_mid=zero
        ),
    }
    for name, kw in cases.items():
        d = grad(g.replace(**kw))
        for leaf in jax.tree.leaves(d):
            assert np.all(np.isfinite(np.asarray(leaf))), name


def test_parasite_drag():
    area = unsteady.frontal_area((0.22, 0.065, 0.06))
    np.testing.assert_allclose(area, 0.012252, rtol=1e-4)
    f = unsteady.parasite_drag(jnp.array([-10.0, 0.0, 0.0]), area)
    np.testing.assert_allclose(float(f[0]), -0.5 * 1.225 * 0.1 * area * 100, rtol=1e-5)
    g = jax.grad(lambda v: unsteady.parasite_drag(v, area)[0])(jnp.zeros(3))
    assert np.all(np.isfinite(np.asarray(g)))
