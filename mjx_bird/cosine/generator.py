"""Cosine-wave wingbeat generator, Eqs. (2)-(5).

The wingbeat angle Theta advances at the flapping frequency (2 pi f rad/s). For joint i with
up-stroke and down-stroke parameters u_up, u_down (Eqs. 2-3: u_up = u_max Delta,
u_down = u_min Delta):

- Eq. (4), joints 1, 4, 6 (7, 10, 12) and tail spread:  q_d = (u_up - u_down)(1 - sin Theta)/2 + u_down
  (Theta = 0 mid-stroke, 90 deg bottom of the down-stroke, 270 deg top of the up-stroke);
- Eq. (5), joints 2, 3, 5 (8, 9, 11), tail bend and twist: as printed
  q_d = (u_up - u_down) cos Theta + u_down, which swings from u_up to 2 u_down - u_up, beyond
  [u_down, u_up] (clamped to the joint limits); or the range-preserving variant
  q_d = (u_up - u_down)(1 + cos Theta)/2 + u_down (``eq5="range"``, the default, see README).

Offsets (rad) from a guidance law are added before the clamp to the joint limits: the generator
never asks for an angle outside [u_min, u_max].
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics import pytree
from mjx_bird.physics.constants import JOINT_SHAPE, NJOINT

EQ5_VARIANTS = ("range", "printed")
_IS_SIN = np.array([s == "sin" for s in JOINT_SHAPE])


def wave(theta: jax.Array, u_up: jax.Array, u_down: jax.Array, eq5: str = "range"):
    """Eqs. (4)-(5) for the 15 joints: q (15,) rad and dq/dTheta (15,) rad/rad."""
    if eq5 not in EQ5_VARIANTS:
        raise ValueError(f"eq5 must be one of {EQ5_VARIANTS}, got {eq5!r}")
    amp = u_up - u_down
    s, c = jnp.sin(theta), jnp.cos(theta)
    q4 = amp * (1.0 - s) / 2.0 + u_down
    dq4 = -amp * c / 2.0
    if eq5 == "printed":
        q5, dq5 = amp * c + u_down, -amp * s
    else:
        q5, dq5 = amp * (1.0 + c) / 2.0 + u_down, -amp * s / 2.0
    is_sin = jnp.asarray(_IS_SIN)
    return jnp.where(is_sin, q4, q5), jnp.where(is_sin, dq4, dq5)


def joint_targets(bird, theta, u_up, u_down, offset=None, eq5: str = "range"):
    """Desired joint angles q_d (15,) rad and rates (15,) rad/s at wingbeat angle theta (rad).

    Clamped to [u_min, u_max]; the rate is zero where the clamp is active.
    """
    q, dq = wave(theta, u_up, u_down, eq5)
    if offset is not None:
        q = q + offset
    qc = jnp.clip(q, bird.q_min, bird.q_max)
    omega = 2.0 * math.pi * bird.physics.flap_frequency_hz
    rate = jnp.where(qc == q, dq * omega, 0.0)
    return qc, rate


@pytree.dataclass
class CosineParams:
    """Amplitude scale Delta of Eqs. (2)-(3) per group and additive joint offsets.

    delta: (3,) [right wing, left wing, tail]; offset: (15,) rad.
    """

    delta: jax.Array
    offset: jax.Array

    @staticmethod
    def make(delta_right=0.5, delta_left=None, delta_tail=0.0, offset=None) -> "CosineParams":
        dl = delta_right if delta_left is None else delta_left
        off = jnp.zeros(NJOINT) if offset is None else jnp.asarray(offset, jnp.float32)
        return CosineParams(jnp.asarray([delta_right, dl, delta_tail], jnp.float32), off)


#: Each joint's amplitude group: 0 the right wing's six joints, 1 the left wing's six, 2 the tail's three.
JOINT_GROUP = np.array([0] * 6 + [1] * 6 + [2] * 3)


def amplitudes(bird, delta: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Eqs. (2)-(3): u_up = u_max Delta, u_down = u_min Delta, Delta per group (right, left, tail)."""
    dj = delta[jnp.asarray(JOINT_GROUP)]
    return bird.q_max * dj, bird.q_min * dj


#: The arm and forearm twists of both wings (0-based): the joints ``twist_gain`` scales.
TWIST_JOINTS = (2, 4, 8, 10)


def feathered(u_up: jax.Array, u_down: jax.Array, twist_gain=1.0) -> tuple[jax.Array, jax.Array]:
    """Eqs. (2)-(3)'s bounds with the arm and forearm twists' stroke (``TWIST_JOINTS``) scaled
    by ``twist_gain`` about its middle, the other joints' kept: the wing's feathering split from
    its flapping amplitude. 1 (the paper's generator) returns the bounds unchanged, exactly (a
    Python 1.0 adds nothing to the program; a traced 1.0 adds exact zeros)."""
    if isinstance(twist_gain, (int, float)) and float(twist_gain) == 1.0:
        return u_up, u_down
    mask = np.zeros(NJOINT, np.float32)
    mask[list(TWIST_JOINTS)] = 1.0
    half = 0.5 * (jnp.asarray(mask) * (twist_gain - 1.0)) * (u_up - u_down)
    return u_up + half, u_down - half


def cosine_targets(bird, theta, params: CosineParams, eq5: str = "range", twist_gain=1.0):
    """q_d and its rate from Eqs. (2)-(5) with the params' Delta and offsets, the twists'
    stroke scaled by ``twist_gain`` (``feathered``; 1: the paper's)."""
    u_up, u_down = feathered(*amplitudes(bird, params.delta), twist_gain)
    return joint_targets(bird, theta, u_up, u_down, params.offset, eq5)


def cosine_controller(bird, state, params: CosineParams):
    """``sim.rollout`` controller of the open-loop cosine generator: Eqs. (2)-(5) at the state's
    wingbeat angle; the parameters are the controller state."""
    return cosine_targets(bird, state.theta, params), params
