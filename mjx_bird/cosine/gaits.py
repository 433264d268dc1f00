"""Gaits of the cosine generator and the blend from one to another over one wingbeat.

A gait is one parameter set of Eqs. (2)-(5): for every joint its bounds at Delta = 1 (u_up =
u_max Delta, u_down = u_min Delta, Eqs. 2-3) and which wave it follows (Eq. 4 or Eq. 5). Both
bounds lie inside the joint limits, which contain 0, so u_up and u_down do too for Delta in [0, 1].

- ``continuous``: the continuous-vortex gait of cruise, the generator of ``generator.py`` exactly
  (bounds = the joint limits, shapes = ``constants.JOINT_SHAPE``).
- ``vortex_ring``: the slow-flight gait of birds: a lifting down-stroke with the wing extended and
  an up-stroke with the wing flexed (elbow and wrist folded, the hand swept back), which in birds
  carries little load. (Here it does not unload the up-stroke, whose share of the wings'
  vertical force stays ~40 % in either gait: the quasi-steady surfaces keep their area when
  folded; the continuous gait with the vortex-ring gait's gains flies as slowly, within
  0.02 m/s, and searched alike the continuous gait flies level slower, 4.95 against 5.11 m/s:
  docs/results/envelope/README.md.) Elbow and
  wrist follow Eq. (5) in this gait, so that they are extended at mid-down-stroke (Theta = 0) and
  folded at mid-up-stroke (Theta = 180 deg); with Eq. (4) they fold as much in the down-stroke as
  in the up-stroke (folded at the top, Theta = 270 deg, extended at the bottom). Stroke, sweep,
  twists and tail as in the continuous gait.

``blend_weight``: the weight w of the second gait within one wingbeat, a cosine ramp
w = w0 + (w1 - w0)(1 - cos(Theta / 2)) / 2 from the wingbeat boundary (Theta = 0) to the next
(Theta = 2 pi), so q_d = (1 - w) q_a + w q_b is continuous and the switch takes one wingbeat.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine.generator import JOINT_GROUP, feathered
from mjx_bird.physics import pytree
from mjx_bird.physics.constants import JOINT_NAMES, JOINT_SHAPE

GAITS = ("continuous", "vortex_ring")
DEG = math.pi / 180.0


@pytree.dataclass
class Gait:
    """Bounds of Eqs. (2)-(3) at Delta = 1 and wave of each of the 15 joints.

    u_max, u_min: (15,) rad, inside [q_min, q_max] (u_up = u_max Delta, u_down = u_min Delta;
    u_max < u_min is allowed: it reverses the wave); sin: (15,) 1.0 for Eq. (4), 0.0 for Eq. (5);
    delta_sat: (15,) the Delta at which a joint reaches its bounds (Delta is replaced by
    min(Delta_sym / delta_sat, 1), Delta_sym the two wings' mean: a joint that follows the
    stroke's presence, not its size); 1.0 leaves Eqs. (2)-(3) as printed.
    """

    u_max: jax.Array
    u_min: jax.Array
    sin: jax.Array
    delta_sat: jax.Array


def continuous(bird) -> Gait:
    """The continuous-vortex gait: the joint limits and the shapes of ``constants.JOINT_SHAPE``."""
    is_sin = np.array([s == "sin" for s in JOINT_SHAPE], np.float32)
    ones = jnp.ones(len(JOINT_SHAPE), jnp.float32)
    return Gait(jnp.asarray(bird.q_max), jnp.asarray(bird.q_min), jnp.asarray(is_sin), ones)


#: The vortex-ring gait, per wing joint (degrees at Delta = 1; the left wing mirrors the right;
#: tail as in the continuous gait): (u_max, u_min, wave, delta_sat). Set by a batched search of
#: level flights (docs/results/envelope/README.md, "Vortex-ring gait").
VORTEX_RING_WING = {
    "arm_dihedral": (90.0, -90.0, "sin", 1.0),  # the stroke itself
    "arm_sweep": (25.0, -15.0, "cos", 1.0),  # forward in the down-stroke, back in the up-stroke
    # Pronated in the down-stroke, supinated in the up-stroke, as in the continuous gait: the
    # up-stroke's wind from above lowers the angle of attack (less pronation in the down-stroke
    # stalled the hand and lost the vehicle at the lower floor of Delta)
    "arm_twist": (20.0, -30.0, "cos", 1.0),
    # Elbow and wrist extended at mid-down-stroke, folded at mid-up-stroke (the hand swept back),
    # fully from Delta = 0.3 on: at the Delta of slow flight (~0.1) Eqs. (2)-(3) as printed would
    # fold the wrist by ~5 deg only (0.1 folded too early and lost the vehicle).
    "elbow_bend": (0.0, 10.0, "cos", 0.3),
    "forearm_twist": (15.0, -15.0, "cos", 1.0),
    "wrist_bend": (0.0, 55.0, "cos", 0.3),
}


#: Speed reference (m/s) of the vortex-ring gait's level flight, and the guidance gains it flies
#: with where they differ from cruise (``GuidanceGains``): pitch trim 2.5 deg nose-up (rad), the
#: floor of Delta lowered to 0.05 (at 0.15 the stroke alone drives the vehicle above 7 m/s) and
#: half the heading gain (at the cruise gain a lateral oscillation of ~6 s grew until the
#: vehicle was lost after 20-35 s at 5.7-6.2 m/s: the turn rate per bank rises as 1 / V).
VORTEX_RING_V_REF = 4.25
VORTEX_RING_GAINS = {"theta_trim": math.radians(2.5), "delta_min": 0.05, "k_psi": 0.25}
#: The guidance changes to the vortex-ring gait when v_ref falls below SWITCH_V_ON and back when it
#: rises above SWITCH_V_OFF (m/s): below the default cruise reference (5.915 m/s), so the default
#: guidance stays in the continuous gait.
SWITCH_V_ON = 5.5
SWITCH_V_OFF = 5.8


def vortex_ring(bird, wing: dict | None = None) -> Gait:
    """The vortex-ring gait (``VORTEX_RING_WING``, or ``wing`` with the same keys) on ``bird``,
    its bounds clipped to the bird's joint limits (a preset with a shorter wrist fold folds less)."""
    wing = VORTEX_RING_WING if wing is None else wing
    base = continuous(bird)
    fields = (base.u_max, base.u_min, base.sin, base.delta_sat)
    u_max, u_min, sin, sat = (np.array(a, np.float32) for a in fields)
    for k, j in enumerate(JOINT_NAMES[:12]):
        hi, lo, shape, d_sat = wing[j[2:]]
        u_max[k], u_min[k], sin[k], sat[k] = hi * DEG, lo * DEG, float(shape == "sin"), d_sat
    qlo, qhi = np.asarray(bird.q_min, np.float32), np.asarray(bird.q_max, np.float32)
    u_max, u_min = np.clip(u_max, qlo, qhi), np.clip(u_min, qlo, qhi)
    return Gait(*(jnp.asarray(a) for a in (u_max, u_min, sin, sat)))


def gait(bird, name: str) -> Gait:
    """The gait called ``name`` (one of ``GAITS``)."""
    if name not in GAITS:
        raise ValueError(f"gait must be one of {GAITS}, got {name!r}")
    return continuous(bird) if name == "continuous" else vortex_ring(bird)


def wave(theta: jax.Array, g: Gait, delta: jax.Array, offset=None, twist_gain=1.0):
    """Eqs. (2)-(5) of gait ``g`` with Delta (3,) [right, left, tail]: unclamped q (15,) rad and
    dq/dTheta (15,) rad/rad (the guidance's offsets added; the twists' stroke scaled by
    ``twist_gain``, ``generator.feathered``)."""
    group = jnp.asarray(JOINT_GROUP)
    dj = delta[group]
    # A saturating joint takes the two wings' mean Delta: the yaw loop's Delta asymmetry then
    # changes the stroke only, not the fold (amplified by 1 / delta_sat, it upset the yaw loop).
    d_sym = jnp.where(group == 2, delta[2], 0.5 * (delta[0] + delta[1]))
    dj = jnp.where(g.delta_sat < 1.0, jnp.minimum(d_sym / g.delta_sat, 1.0), dj)
    u_up, u_down = feathered(g.u_max * dj, g.u_min * dj, twist_gain)
    amp = u_up - u_down
    s, c = jnp.sin(theta), jnp.cos(theta)
    q4, dq4 = amp * (1.0 - s) / 2.0 + u_down, -amp * c / 2.0
    q5, dq5 = amp * (1.0 + c) / 2.0 + u_down, -amp * s / 2.0
    is_sin = g.sin > 0.5
    q, dq = jnp.where(is_sin, q4, q5), jnp.where(is_sin, dq4, dq5)
    if offset is not None:
        q = q + offset
    return q, dq


def gait_targets(bird, theta, g: Gait, delta, offset=None, twist_gain=1.0):
    """q_d (15,) rad and its rate (rad/s) of one gait, clamped to the joint limits (zero rate
    where the clamp acts), as ``generator.cosine_targets`` (with ``eq5="range"``)."""
    q, dq = wave(theta, g, delta, offset, twist_gain)
    qc = jnp.clip(q, bird.q_min, bird.q_max)
    omega = 2.0 * math.pi * bird.physics.flap_frequency_hz
    return qc, jnp.where(qc == q, dq * omega, 0.0)


def blend_weight(theta: jax.Array, w0: jax.Array, w1: jax.Array):
    """Weight of the second gait within a wingbeat, from w0 at Theta = 0 to w1 at Theta = 2 pi
    (cosine ramp), and dw/dTheta (1/rad)."""
    w = w0 + (w1 - w0) * (1.0 - jnp.cos(0.5 * theta)) / 2.0
    return w, (w1 - w0) * jnp.sin(0.5 * theta) / 4.0


def blended_targets(bird, theta, ga: Gait, gb: Gait, w0, w1, delta, offset=None, twist_gain=1.0):
    """q_d and its rate blended from gait ``ga`` to ``gb``: (1 - w) q_a + w q_b with w of
    ``blend_weight``; the rate includes dw/dt (q_b - q_a). At w0 = w1 = 0 it is ``ga``'s exactly."""
    qa, ra = gait_targets(bird, theta, ga, delta, offset, twist_gain)
    qb, rb = gait_targets(bird, theta, gb, delta, offset, twist_gain)
    w, dw = blend_weight(theta, w0, w1)
    omega = 2.0 * math.pi * bird.physics.flap_frequency_hz
    q = jnp.where(w == 0.0, qa, jnp.where(w == 1.0, qb, (1.0 - w) * qa + w * qb))
    rate = (1.0 - w) * ra + w * rb + dw * omega * (qb - qa)
    rate = jnp.where(w == 0.0, ra, jnp.where(w == 1.0, rb, rate))
    return q, rate
