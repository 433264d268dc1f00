"""Eqs. (2)-(5) of the cosine wingbeat generator, checked by hand at Theta = 0, 90, 180, 270 deg."""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine.generator import (
    TWIST_JOINTS,
    CosineParams,
    amplitudes,
    cosine_targets,
    feathered,
    joint_targets,
    wave,
)

# float32 sin/cos of a float32 angle: ~1e-7 relative; angles here are O(1) rad.
ATOL = 1e-6

# Paper Sec. 2.2: Eq. (4) for joints 1, 4, 6 (and the mirrored 7, 10, 12), Eq. (5) for 2, 3, 5
# (8, 9, 11); 0-based indices. The tail's shapes are the package's choice (see constants.py).
EQ4 = [0, 3, 5, 6, 9, 11]
EQ5 = [1, 2, 4, 7, 8, 10]

# Arbitrary wingbeat parameters (rad) with u_up > u_down, different for every joint.
U_UP = np.linspace(0.2, 1.0, 15)
U_DOWN = -np.linspace(0.5, 0.1, 15)
MID = (U_UP + U_DOWN) / 2


def _wave(theta_deg, eq5):
    q, dq = wave(jnp.float32(math.radians(theta_deg)), jnp.asarray(U_UP), jnp.asarray(U_DOWN), eq5)
    return np.asarray(q, float), np.asarray(dq, float)


# Hand values: Eq. (4) q = (up - down)(1 - sin T)/2 + down; Eq. (5) printed q = (up - down) cos T
# + down; Eq. (5) range variant q = (up - down)(1 + cos T)/2 + down.
EQ4_HAND = {0: MID, 90: U_DOWN, 180: MID, 270: U_UP}
EQ5_PRINTED_HAND = {0: U_UP, 90: U_DOWN, 180: 2 * U_DOWN - U_UP, 270: U_DOWN}
EQ5_RANGE_HAND = {0: U_UP, 90: MID, 180: U_DOWN, 270: MID}
# dq/dTheta: Eq. (4) -(up - down) cos T / 2; printed Eq. (5) -(up - down) sin T;
# range variant -(up - down) sin T / 2.
AMP = U_UP - U_DOWN
EQ4_SLOPE = {0: -AMP / 2, 90: 0 * AMP, 180: AMP / 2, 270: 0 * AMP}
EQ5_PRINTED_SLOPE = {0: 0 * AMP, 90: -AMP, 180: 0 * AMP, 270: AMP}
EQ5_RANGE_SLOPE = {0: 0 * AMP, 90: -AMP / 2, 180: 0 * AMP, 270: AMP / 2}


@pytest.mark.parametrize("theta", [0, 90, 180, 270])
@pytest.mark.parametrize("eq5", ["range", "printed"])
def test_wave_by_hand(theta, eq5):
    q, dq = _wave(theta, eq5)
    np.testing.assert_allclose(q[EQ4], EQ4_HAND[theta][EQ4], atol=ATOL)
    np.testing.assert_allclose(dq[EQ4], EQ4_SLOPE[theta][EQ4], atol=ATOL)
    hand = EQ5_PRINTED_HAND if eq5 == "printed" else EQ5_RANGE_HAND
    slope = EQ5_PRINTED_SLOPE if eq5 == "printed" else EQ5_RANGE_SLOPE
    np.testing.assert_allclose(q[EQ5], hand[theta][EQ5], atol=ATOL)
    np.testing.assert_allclose(dq[EQ5], slope[theta][EQ5], atol=ATOL)


@pytest.mark.parametrize("eq5", ["range", "printed"])
def test_wave_slope_is_the_theta_derivative(eq5):
    eps = 1e-3
    for theta in np.linspace(0.1, 6.2, 7):
        qp, _ = wave(jnp.float32(theta + eps), U_UP, U_DOWN, eq5)
        qm, _ = wave(jnp.float32(theta - eps), U_UP, U_DOWN, eq5)
        _, dq = wave(jnp.float32(theta), U_UP, U_DOWN, eq5)
        # float32 central difference: rounding 1e-7 / 1e-3 plus eps^2 truncation.
        np.testing.assert_allclose((qp - qm) / (2 * eps), dq, atol=2e-4)


def test_down_stroke_then_up_stroke_of_the_dihedral():
    """Theta 0 -> 90 deg lowers the wing to u_down, 90 -> 270 raises it to u_up (Sec. 2)."""
    th = np.radians(np.arange(0, 361, 5))
    q1 = np.array([float(wave(jnp.float32(t), U_UP, U_DOWN)[0][0]) for t in th])
    assert np.argmin(q1) == list(np.arange(0, 361, 5)).index(90)
    assert np.argmax(q1) == list(np.arange(0, 361, 5)).index(270)
    assert q1.min() == pytest.approx(U_DOWN[0], abs=ATOL)
    assert q1.max() == pytest.approx(U_UP[0], abs=ATOL)


def test_unknown_eq5_variant_is_refused():
    with pytest.raises(ValueError, match="eq5"):
        wave(0.0, U_UP, U_DOWN, "cosine")


def test_amplitudes_eqs_2_3(bird):
    """Eq. (2) u_up = u_max Delta, Eq. (3) u_down = u_min Delta, Delta per (right, left, tail)."""
    delta = jnp.asarray([0.5, 0.25, 0.75], jnp.float32)
    u_up, u_down = amplitudes(bird, delta)
    scale = np.array([0.5] * 6 + [0.25] * 6 + [0.75] * 3)
    np.testing.assert_allclose(u_up, np.asarray(bird.q_max) * scale, rtol=1e-6)
    np.testing.assert_allclose(u_down, np.asarray(bird.q_min) * scale, rtol=1e-6)


def test_cosine_targets_dihedral_by_hand(bird, helpers):
    """Joint 1 (+/-90 deg dihedral), Delta = 0.5: 0 at Theta 0, -45 deg at 90, +45 deg at 270."""
    params = CosineParams.make(0.5)
    w = helpers.omega(bird)
    lo, hi = float(bird.q_min[0]), float(bird.q_max[0])
    for theta, want, rate in (
        (0, 0.25 * (hi + lo), -0.25 * (hi - lo) * w),
        (90, 0.5 * lo, 0.0),
        (180, 0.25 * (hi + lo), 0.25 * (hi - lo) * w),
        (270, 0.5 * hi, 0.0),
    ):
        q, r = cosine_targets(bird, jnp.float32(math.radians(theta)), params)
        assert float(q[0]) == pytest.approx(want, abs=ATOL)
        assert float(q[6]) == pytest.approx(want, abs=ATOL)  # the left wing mirrors the right
        assert float(r[0]) == pytest.approx(rate, abs=1e-5)
    assert math.degrees(0.5 * hi) == pytest.approx(45.0, abs=1e-4)


def test_printed_eq5_is_clamped_to_joint_limits(bird):
    """At Theta = 180 deg the printed Eq. (5) asks for 2 u_down - u_up: clamped to u_min, rate 0."""
    lo, hi = np.asarray(bird.q_min, float), np.asarray(bird.q_max, float)
    theta = jnp.float32(math.pi)
    q, rate = joint_targets(bird, theta, bird.q_max, bird.q_min, eq5="printed")
    q, rate = np.asarray(q, float), np.asarray(rate, float)
    raw = 2 * lo - hi
    clamped = [i for i in EQ5 if raw[i] < lo[i]]
    assert clamped == EQ5  # every Eq. (5) joint has u_up > u_down here, so all overshoot
    np.testing.assert_allclose(q[EQ5], lo[EQ5], atol=ATOL)
    np.testing.assert_array_equal(rate[EQ5], 0.0)
    # Eq. (4) joints sit at mid-stroke, inside the limits, and keep their rate.
    np.testing.assert_allclose(q[EQ4], (lo[EQ4] + hi[EQ4]) / 2, atol=ATOL)
    assert np.all(np.abs(rate[EQ4]) > 0)
    # The range variant at Theta = 180 deg reaches u_down exactly without clamping.
    q2, _ = joint_targets(bird, theta, bird.q_max, bird.q_min, eq5="range")
    np.testing.assert_allclose(np.asarray(q2)[EQ5], lo[EQ5], atol=ATOL)


def test_targets_never_leave_the_joint_limits(bird):
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    off = jnp.asarray(np.linspace(-2.0, 2.0, 15), jnp.float32)  # large guidance offsets
    for eq5 in ("range", "printed"):
        for theta in np.linspace(0, 2 * math.pi, 25):
            q, _ = cosine_targets(bird, jnp.float32(theta), CosineParams.make(1.0, offset=off), eq5)
            q = np.asarray(q)
            assert np.all(q >= lo) and np.all(q <= hi)


def test_offsets_add_before_the_clamp(bird):
    off = np.zeros(15)
    off[1] = 0.05  # arm sweep
    q0, _ = cosine_targets(bird, jnp.float32(0.3), CosineParams.make(0.3))
    q1, _ = cosine_targets(bird, jnp.float32(0.3), CosineParams.make(0.3, offset=off))
    np.testing.assert_allclose(np.asarray(q1) - np.asarray(q0), off, atol=ATOL)


def test_twist_gain_scales_the_twists_stroke_about_its_middle_by_hand():
    up, down = jnp.asarray(U_UP, jnp.float32), jnp.asarray(U_DOWN, jnp.float32)
    fu, fd = (np.asarray(x, float) for x in feathered(up, down, jnp.float32(2.5)))
    tw = list(TWIST_JOINTS)
    other = [j for j in range(15) if j not in tw]
    np.testing.assert_allclose(fu[tw] - fd[tw], 2.5 * AMP[tw], rtol=1e-6)
    np.testing.assert_allclose((fu[tw] + fd[tw]) / 2, MID[tw], atol=ATOL)
    np.testing.assert_array_equal(fu[other], np.asarray(up)[other])
    np.testing.assert_array_equal(fd[other], np.asarray(down)[other])
    # 1 is the paper's generator, bit for bit, given as a Python number or traced
    for one in (1.0, jnp.float32(1.0)):
        a, b = feathered(up, down, one)
        np.testing.assert_array_equal(np.asarray(a), np.asarray(up))
        np.testing.assert_array_equal(np.asarray(b), np.asarray(down))


def test_twist_gain_targets_stay_within_the_joint_limits_and_the_rate_is_the_slope(bird):
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    p = CosineParams.make(0.4)
    omega = 2 * math.pi * bird.physics.flap_frequency_hz
    for theta in np.linspace(0, 2 * math.pi, 13):
        q1, r1 = (np.asarray(x) for x in cosine_targets(bird, jnp.float32(theta), p))
        q2, r2 = (np.asarray(x) for x in cosine_targets(bird, jnp.float32(theta), p, "range", 1.5))
        assert np.all(q2 >= lo - 1e-7) and np.all(q2 <= hi + 1e-7)
        tw = list(TWIST_JOINTS)
        free = [j for j in tw if lo[j] < q2[j] < hi[j]]
        # where the clamp is not active, the twist swings 1.5 times as far from its middle at
        # 1.5 times the rate; the other joints are untouched
        u_up, u_down = (np.asarray(x) for x in amplitudes(bird, p.delta))
        mid = (u_up + u_down) / 2
        np.testing.assert_allclose(q2[free] - mid[free], 1.5 * (q1[free] - mid[free]), atol=ATOL)
        np.testing.assert_allclose(r2[free], 1.5 * r1[free], rtol=1e-5, atol=ATOL * omega)
        others = [j for j in range(15) if j not in tw]
        np.testing.assert_array_equal(q2[others], q1[others])


def test_a_batch_of_gains_holds_one_twist_gain():
    """``twist_gain`` is a setting of the program: a batch takes its one value, not a member axis,
    and a batch whose rows differ in it is refused in one line."""
    from mjx_bird.cosine.gains import GuidanceGains, batched_gains, traced_fields

    assert "twist_gain" not in traced_fields(GuidanceGains) and "k_p" in traced_fields(
        GuidanceGains
    )
    g = batched_gains(GuidanceGains, [{"k_p": 0.1, "twist_gain": 0.75}, {"twist_gain": 0.75}])
    assert g.twist_gain == 0.75 and isinstance(g.twist_gain, float)
    np.testing.assert_array_equal(g.k_p, np.asarray([0.1, GuidanceGains().k_p], np.float32))
    assert batched_gains(GuidanceGains, [{}, {}]).twist_gain == 1.0
    with pytest.raises(ValueError, match="twist_gain must be the same for every member"):
        batched_gains(GuidanceGains, [{"twist_gain": 0.75}, {}])
