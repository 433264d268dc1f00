"""Shared builders for the unsteady-aero tests: single strips, time series, one jitted rollout."""

from __future__ import annotations

import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics.aero import unsteady

H = 1.0 / 540.0  # s: the vehicle's physics step (1 step per degree at 1.5 Hz)
U = 10.0  # m/s
C = 0.236  # m: the vehicle's mean chord


def f32(x):
    return jnp.asarray(x, jnp.float32)


def strip(v_motion, v_air=None, chord=C, width=1.0, pitch=0.0, n_time=None):
    """One strip along y (width m), chord along x pitched nose-up by ``pitch`` rad; velocities
    (..., 3) the same at the control point and mid-chord; with ``n_time`` a leading time axis."""
    v_motion = np.asarray(v_motion, float)
    v_air = np.zeros_like(v_motion) if v_air is None else np.asarray(v_air, float)
    lead = v_motion.shape[:-1]
    cd = np.array([math.cos(pitch), 0.0, math.sin(pitch)])
    nn = np.array([-math.sin(pitch), 0.0, math.cos(pitch)])

    def rep(x):
        return np.broadcast_to(x, (*lead, 1, *np.shape(x)))

    return unsteady.StripGeom(
        a=f32(rep(np.array([0.0, -width / 2, 0.0]))), b=f32(rep(np.array([0.0, width / 2, 0.0]))),
        chord_dir=f32(rep(cd)), normal=f32(rep(nn)), chord=f32(rep(chord)),
        v_motion_cp=f32(v_motion[..., None, :]), v_air_cp=f32(v_air[..., None, :]),
        v_motion_mid=f32(v_motion[..., None, :]), v_air_mid=f32(v_air[..., None, :]),
    )  # fmt: skip


@functools.partial(jax.jit, static_argnums=0)
def rollout(config, geom0, geoms):
    """Outputs of strip_forces over the time series ``geoms`` from the developed state of geom0."""

    def step(state, g):
        out, state = unsteady.strip_forces(config, g, state, H)
        return state, out

    return jax.lax.scan(step, unsteady.initial(config, geom0), geoms)[1]


def harmonic(x, omega, n):
    """Complex amplitude of x (T,) at omega over its last n samples (whole periods)."""
    t = np.arange(len(x))[-n:] * H
    return 2.0 * np.mean(np.asarray(x, np.float64)[-n:] * np.exp(-1j * omega * t))
