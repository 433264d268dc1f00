"""Gaits of the cosine generator: the continuous gait is the generator of Eqs. (2)-(5) bit for
bit, the vortex-ring gait lies inside the joint limits and flexes the wing in the up-stroke only,
and the switch from one gait to the other is continuous in q_d and takes one wingbeat."""

from __future__ import annotations

import math
from types import SimpleNamespace

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine import gaits
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.physics.constants import JOINT_NAMES

#: Wingbeat angles of one wingbeat at the default physics (one step per degree).
THETA = np.radians(np.arange(360.0)).astype(np.float32)
DELTAS = ([0.3894, 0.3894, 0.0], [0.15, 0.2, 0.1], [0.8, 0.7, 0.5], [1.0, 1.0, 1.0])


def _delta_eff(g, d):
    """Delta of each joint after the gait's saturation: min(Delta_sym / delta_sat, 1) below 1,
    Delta_sym the wings' mean (the tail's own Delta for the tail)."""
    d = np.asarray(d)
    group = np.r_[[0] * 6, [1] * 6, [2] * 3]
    sym = np.where(group == 2, d[2], 0.5 * (d[0] + d[1]))
    sat = np.asarray(g.delta_sat)
    return np.where(sat < 1.0, np.minimum(sym / sat, 1.0), d[group])


def _offset():
    # The guidance's offsets in cruise (sweep, twist, tail bend, spread) and a roll command.
    off = np.zeros(15, np.float32)
    off[[1, 7]] = 0.05
    off[2], off[8] = 0.03, -0.02
    off[12], off[14] = -0.1, 0.2698
    return jnp.asarray(off)


@pytest.mark.parametrize("delta", DELTAS)
def test_continuous_gait_is_the_generator_bit_for_bit(bird, delta):
    g = gaits.continuous(bird)
    d = jnp.asarray(delta, jnp.float32)
    for th in THETA[::7]:
        q0, r0 = cosine_targets(bird, jnp.float32(th), CosineParams(d, _offset()))
        q1, r1 = gaits.gait_targets(bird, jnp.float32(th), g, d, _offset())
        np.testing.assert_array_equal(np.asarray(q1), np.asarray(q0))
        np.testing.assert_array_equal(np.asarray(r1), np.asarray(r0))


def test_vortex_ring_gait_inside_the_joint_limits(bird):
    g = gaits.vortex_ring(bird)
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    for u in (np.asarray(g.u_max), np.asarray(g.u_min)):
        assert np.all(u >= lo - 1e-7) and np.all(u <= hi + 1e-7)
    # Without offsets the unclamped wave stays inside the limits for every Delta in [0, 1].
    assert np.all(np.asarray(g.delta_sat) > 0)
    for delta in np.linspace(0.0, 1.0, 6):
        q, _ = gaits.wave(jnp.asarray(THETA)[:, None], g, jnp.full(3, delta, jnp.float32))
        assert np.all(np.asarray(q) >= lo - 1e-6) and np.all(np.asarray(q) <= hi + 1e-6)


def test_vortex_ring_gait_flexes_in_the_up_stroke_only(bird):
    # Theta = 0: mid-down-stroke, 180 deg: mid-up-stroke. Elbow and wrist extended (0) in the
    # down-stroke, folded by u_min min(Delta / delta_sat, 1) in the up-stroke; Eq. (4) folds
    # them equally in both. With the yaw loop's asymmetry (Delta 0.15 / 0.25) both wings fold
    # alike, by the wings' mean Delta.
    d = jnp.asarray([0.15, 0.25, 0.0], jnp.float32)
    for name, gait in (("vortex_ring", gaits.vortex_ring(bird)), ("continuous", None)):
        gait = gait or gaits.continuous(bird)
        q_down, _ = gaits.wave(jnp.float32(0.0), gait, d)
        q_up, _ = gaits.wave(jnp.float32(math.pi), gait, d)
        for j in (JOINT_NAMES.index("r_elbow_bend"), JOINT_NAMES.index("r_wrist_bend")):
            if name == "vortex_ring":
                assert float(q_down[j]) == pytest.approx(0.0, abs=1e-7)
                fold = float(gait.u_min[j]) * _delta_eff(gait, d)[j]
                assert float(q_up[j]) == pytest.approx(fold, rel=1e-6)
                assert float(q_up[j]) > math.radians(6.0)
                assert float(q_up[j + 6]) == float(q_up[j])
            else:
                assert float(q_up[j]) == pytest.approx(float(q_down[j]), abs=1e-6)


def _switch_sequence(bird, delta=(0.35, 0.45, 0.1)):
    """q_d over three wingbeats: continuous, the blend, vortex ring (one step per degree)."""
    ga, gb = gaits.continuous(bird), gaits.vortex_ring(bird)
    d, off = jnp.asarray(delta, jnp.float32), _offset()
    th = jnp.asarray(THETA)
    qs, rs = [], []
    for w0, w1 in ((0.0, 0.0), (0.0, 1.0), (1.0, 1.0)):
        q, r = gaits.blended_targets(
            bird, th[:, None], ga, gb, jnp.float32(w0), jnp.float32(w1), d, off
        )
        qs.append(np.asarray(q))
        rs.append(np.asarray(r))
    return ga, gb, d, off, np.concatenate(qs), np.concatenate(rs)


def test_gait_switch_is_continuous_and_takes_one_wingbeat(bird):
    ga, gb, d, off, q, _ = _switch_sequence(bird)
    n = len(THETA)
    th = jnp.asarray(THETA)[:, None]
    qa = np.asarray(gaits.gait_targets(bird, th, ga, d, off)[0])
    qb = np.asarray(gaits.gait_targets(bird, th, gb, d, off)[0])
    np.testing.assert_array_equal(q[:n], qa)  # before: the continuous gait exactly
    np.testing.assert_array_equal(q[2 * n :], qb)  # after: the vortex-ring gait exactly
    # Hand bound of one step's change, h = 1 deg of Theta: |dq/dTheta| <= amp / 2 of either gait
    # (Eqs. 4-5 and their rates) plus |q_b - q_a| max |dw/dTheta| = |q_b - q_a| / 4.
    h = math.radians(1.0)
    amp = np.maximum(
        np.abs(np.asarray(ga.u_max - ga.u_min) * _delta_eff(ga, d)),
        np.abs(np.asarray(gb.u_max - gb.u_min) * _delta_eff(gb, d)),
    )
    bound = h * (amp / 2 + np.abs(qb - qa).max(0) / 4) + 1e-6
    jump = np.abs(np.diff(q, axis=0)).max(0)
    assert np.all(jump <= bound), (jump - bound).max()
    # A switch without the blend would jump by |q_b - q_a| at the boundary: far above the bound.
    assert np.abs(qb[0] - qa[-1]).max() > 5 * bound.max()


def test_blended_rate_is_the_derivative_of_q(bird):
    # The rate handed to the servos is dq_d/dt, dw/dt (q_b - q_a) included: central differences
    # of q_d over the blending wingbeat agree with it to O(h^2) (h = 1 deg of Theta): measured
    # within 4e-4 rad/s of rates up to 6 rad/s; leaving dw/dt out errs by up to 1.9 rad/s.
    _, _, _, _, q, r = _switch_sequence(bird)
    n = len(THETA)
    omega = 2 * math.pi * bird.physics.flap_frequency_hz
    dt = math.radians(1.0) / omega
    fd = (q[n + 2 : 2 * n] - q[n : 2 * n - 2]) / (2 * dt)
    mid = r[n + 1 : 2 * n - 1]
    assert np.abs(fd - mid).max() < 5e-3, np.abs(fd - mid).max()


def test_gait_choice_has_hysteresis_and_changes_at_wingbeat_boundaries():
    sw = SimpleNamespace(v_on=5.5, v_off=5.8)
    g = G.init_gait(0.0)

    def step(g, v_ref, new_beat):
        theta, prev = (0.01, 6.27) if new_beat else (1.0, 0.99)
        s, gs = SimpleNamespace(theta=jnp.float32(theta)), SimpleNamespace(theta_prev=prev)
        g = G.gait_update(s, gs, g, jnp.float32(v_ref), sw)
        return g, (float(g.w0), float(g.w1))

    g, w = step(g, 5.0, False)
    assert w == (0.0, 0.0)  # within a wingbeat: held
    g, w = step(g, 5.0, True)
    assert w == (0.0, 1.0)  # at the boundary: the blend to the slow gait starts
    g, w = step(g, 5.7, True)
    assert w == (1.0, 1.0)  # between v_on and v_off: stays slow
    g, w = step(g, 5.9, True)
    assert w == (1.0, 0.0)  # above v_off: back to cruise
    g, w = step(g, 5.7, True)
    assert w == (0.0, 0.0)  # between v_on and v_off: stays in cruise


def test_slowdown_reference_ramps_the_speed_reference():
    # v0 until t0, linear to v1 over ramp_s, then v1: hand values at 5 times.
    ref_fn = G.slowdown_reference(10.0, t0=30.0, ramp_s=10.0, v0=5.9, v1=4.3)
    for t, v in ((0.0, 5.9), (30.0, 5.9), (32.5, 5.5), (35.0, 5.1), (40.0, 4.3), (55.0, 4.3)):
        state = SimpleNamespace(data=SimpleNamespace(time=jnp.float32(t)))
        ref, _ = ref_fn(None, state, None)
        assert float(ref.v) == pytest.approx(v, abs=1e-5)
        assert float(ref.z) == 10.0
