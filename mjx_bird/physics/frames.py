"""Attitude and body-frame helpers (pure JAX). Angles in rad.

Body frame: x forward, y left, z up. roll: right wing down positive; pitch: nose up positive;
yaw: counter-clockwise seen from above positive (heading of the body x axis in the world xy plane).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def euler_rpy(quat: jax.Array) -> jax.Array:
    """(roll, pitch, yaw) of a unit quaternion (w, x, y, z), ZYX convention with pitch nose-up."""
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    roll = jnp.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = -jnp.arcsin(jnp.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = jnp.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return jnp.stack([roll, pitch, yaw], axis=-1)


def quat_to_mat(quat: jax.Array) -> jax.Array:
    w, x, y, z = quat[..., 0], quat[..., 1], quat[..., 2], quat[..., 3]
    return jnp.stack(
        [
            jnp.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            jnp.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            jnp.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def wrap_angle(a: jax.Array) -> jax.Array:
    """Wrap to (-pi, pi]."""
    return jnp.arctan2(jnp.sin(a), jnp.cos(a))
