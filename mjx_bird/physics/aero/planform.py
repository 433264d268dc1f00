"""Flat planforms as strips (NumPy, built once): the vehicle's wings straight out, and the
lifting-line figures (lift slope, span efficiency) the lattice gives them.

``vehicle_strips(n_sub)``: the trunk's carry-through strip (|y| < shoulder_y, chord
``TRUNK_CHORD``) and each of the 8 wing segments cut into ``n_sub`` equal strips, ordered left
tip -> right tip, quarter-chord line on y (x = z = 0), vortex lines along +y.

Measured by ``planform_figures`` (steady lattice, alpha = 2 deg, no camber; the ``Morphology``
defaults with the trunk strip: b = 2.2 m, S = 0.556 m^2, AR = 8.71), against n_sub = 32
(257 strips: lift slope 4.758 /rad, e = 0.984):

| n_sub | strips | lift slope /rad | e     | slope error | e error |
|-------|--------|-----------------|-------|-------------|---------|
| 1     | 9      | 5.066           | 1.127 | +6.5 %      | +14.5 % |
| 2     | 17     | 4.940           | 1.060 | +3.8 %      | +7.7 %  |
| 3     | 25     | 4.880           | 1.036 | +2.6 %      | +5.3 %  |
| 4     | 33     | 4.850           | 1.025 | +1.9 %      | +4.2 %  |
| 8     | 65     | 4.803           | 1.008 | +0.9 %      | +2.4 %  |
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from mjx_bird.physics.morphology import Morphology

TRUNK_CHORD = 0.30  # m: the carry-through strip's chord (the shoulder's chord)


def vehicle_strips(n_sub: int, morph: Morphology | None = None):
    """(a, b, chord) of the flat vehicle planform: a, b (N, 3) m, chord (N,) m, N = 8 n_sub + 1."""
    m = morph or Morphology()
    edges, chords = [m.shoulder_y], []
    for L, c in zip(m.seg_length, m.seg_chord):
        y0 = edges[-1]
        edges += [y0 + L * (i + 1) / n_sub for i in range(n_sub)]
        chords += [c] * n_sub
    right = np.asarray(edges)
    y = np.concatenate([-right[::-1], right])
    chord = np.asarray(chords[::-1] + [TRUNK_CHORD] + chords, float)
    zeros = np.zeros(len(y) - 1)
    a = np.stack([zeros, y[:-1], zeros], axis=1)
    b = np.stack([zeros, y[1:], zeros], axis=1)
    return a, b, chord


def flat_geom(a, b, chord, alpha: float, speed: float = 10.0):
    """``unsteady.StripGeom`` of a flat planform in a steady stream at incidence alpha (rad):
    the air moves along -x and +z relative to the wing, chord +x, normal +z (float32)."""
    from mjx_bird.physics.aero.unsteady import StripGeom

    n = len(chord)
    v = np.tile(speed * np.array([-math.cos(alpha), 0.0, math.sin(alpha)]), (n, 1))
    zero = np.zeros((n, 3))
    f = lambda x: jnp.asarray(x, jnp.float32)  # noqa: E731
    return StripGeom(
        a=f(a), b=f(b), chord_dir=f(np.tile([1.0, 0.0, 0.0], (n, 1))),
        normal=f(np.tile([0.0, 0.0, 1.0], (n, 1))), chord=f(chord),
        v_motion_cp=f(v), v_air_cp=f(zero), v_motion_mid=f(v), v_air_mid=f(zero),
    )  # fmt: skip


def planform_figures(a, b, chord, alpha: float = math.radians(2.0), speed: float = 10.0):
    """Lift slope (/rad) and span efficiency e of a flat planform from the steady lattice
    (Kutta-Joukowski forces, no camber, lag, stall or profile drag): CL / sin(alpha) and
    CL^2 / (pi AR CDi), AR = b^2 / S."""
    from mjx_bird.physics.aero import stall, unsteady

    cfg = unsteady.Config(
        circulation_lag=False, added_mass=False, separation=False, profile_drag=False,
        stall=stall.StallParams(alpha0=0.0),
    )  # fmt: skip
    geom = flat_geom(a, b, chord, alpha, speed)
    out, _ = unsteady.strip_forces(cfg, geom, unsteady.initial(cfg, geom), 1e-3)
    width = np.linalg.norm(np.asarray(b) - np.asarray(a), axis=1)
    area = float(np.sum(width * np.asarray(chord)))
    span = float(np.max(np.asarray(b)[:, 1]) - np.min(np.asarray(a)[:, 1]))
    q = 0.5 * cfg.rho * speed**2 * area
    stream = np.array([-math.cos(alpha), 0.0, math.sin(alpha)])
    force = np.asarray(out["force"], np.float64).sum(axis=0)
    cl = float(force @ np.array([math.sin(alpha), 0.0, math.cos(alpha)])) / q
    cdi = float(force @ stream) / q
    ar = span**2 / area
    return {"lift_slope": cl / math.sin(alpha), "e": cl**2 / (math.pi * ar * cdi), "AR": ar,
            "CL": cl, "CDi": cdi}  # fmt: skip
