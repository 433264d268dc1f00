"""The unsteady model's strips on C MuJoCo data, float64: the NumPy reference's geometry
(``unsteady_numpy``), written from the model's definition, not from the JAX code
(``aero.vehicle``): 2 strips per wing segment across its site's box, the trunk's carry-through
strip on the shoulder line turned by the wing incidence, the tail strip of width S_t / R with S_t
from ``paper_numpy.tail_area``, its velocity without the spread hinge's own rate.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjx_bird.physics.aero import planform
from mjx_bird.physics.aero.paper_numpy import site_ids, tail_area
from mjx_bird.physics.constants import JOINT_NAMES, NSURFACE, TAIL_SURFACE, TRUNK_BODY

TRUNK_CHORD = planform.TRUNK_CHORD


def _rotation(axis, angle):
    """Rotation matrix about the unit ``axis`` by ``angle`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)


# ---------------------------------------------------------------------------------------------
# The strips on the vehicle
# ---------------------------------------------------------------------------------------------


def _ids(mj):
    trunk = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY)
    spread = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, JOINT_NAMES[-1])
    return trunk, spread


def _velocity(mj, d, objtype, objid):
    """(angular, linear) world-frame velocity of a MuJoCo object's frame, and its origin."""
    res = np.zeros(6)
    mujoco.mj_objectVelocity(mj, d, objtype, objid, res, 0)
    return res[:3], res[3:]


def _wing_strips(mj, d, morph, n_sub):
    """The wing segments' strips: each site's box spans y in [-L/2, L/2], n_sub strips across it.
    Rows of (a, b, c_hat, n, chord, body, frame); frame = (origin, angular, linear velocity,
    hinge to remove or None)."""
    sids = site_ids(mj)
    rows = []
    for k in range(NSURFACE - 1):
        s = sids[k]
        R = d.site_xmat[s].reshape(3, 3)
        o = d.site_xpos[s]
        L, c = morph.seg_length[k % 4], morph.seg_chord[k % 4]
        ang, lin = _velocity(mj, d, mujoco.mjtObj.mjOBJ_SITE, s)
        for j in range(n_sub):
            y0 = -0.5 * L + L * j / n_sub
            y1 = -0.5 * L + L * (j + 1) / n_sub
            rows.append(
                (
                    o + y0 * R[:, 1],
                    o + y1 * R[:, 1],
                    R[:, 0],
                    R[:, 2],
                    c,
                    mj.site_bodyid[s],
                    (o, ang, lin, None),
                )
            )
    return rows


def _trunk_strip(mj, d, morph):
    """The carry-through strip: the trunk's frame turned nose-up by the wing incidence about its
    y axis, on the shoulder line (z = shoulder_z), from -shoulder_y to +shoulder_y."""
    trunk, _ = _ids(mj)
    Rt = d.xmat[trunk].reshape(3, 3)
    inc = morph.wing_incidence
    o = d.xpos[trunk] + morph.shoulder_z * Rt[:, 2]
    ang, lin = _velocity(mj, d, mujoco.mjtObj.mjOBJ_XBODY, trunk)
    return (
        o - morph.shoulder_y * Rt[:, 1],
        o + morph.shoulder_y * Rt[:, 1],
        math.cos(inc) * Rt[:, 0] + math.sin(inc) * Rt[:, 2],
        -math.sin(inc) * Rt[:, 0] + math.cos(inc) * Rt[:, 2],
        TRUNK_CHORD,
        trunk,
        (d.xpos[trunk], ang, lin, None),
    )


def _tail_strip(mj, d, morph):
    """The tail: the site's frame without the spread hinge's turn, width S_t / R, chord R; the
    hinge's own rate is removed from its velocity (not a motion through the air)."""
    _, spread = _ids(mj)
    s = site_ids(mj)[TAIL_SURFACE]
    q15 = d.qpos[mj.jnt_qposadr[spread]]
    w15 = d.qvel[mj.jnt_dofadr[spread]]
    axis = d.xaxis[spread]
    R = _rotation(axis, -q15) @ d.site_xmat[s].reshape(3, 3)
    o = d.site_xpos[s]
    R_t = morph.tail_length
    width = tail_area(q15, R_t, morph.tail_limits[1][1], morph.tail_phi_gain) / R_t
    ang, lin = _velocity(mj, d, mujoco.mjtObj.mjOBJ_SITE, s)
    hinge = (w15 * axis, d.xanchor[spread].copy())
    return (
        o - 0.5 * width * R[:, 1],
        o + 0.5 * width * R[:, 1],
        R[:, 0],
        R[:, 2],
        R_t,
        mj.site_bodyid[s],
        (o, ang, lin, hinge),
    )


def strips(mj, d, morph, n_sub: int = 2):
    """The strips of the current state (after kinematics and velocities), float64.

    Returns a dict: ``a``, ``b`` (N, 3) m the quarter-chord segment's ends; ``q`` their midpoint;
    ``c_hat``, ``n`` (N, 3) chord direction (forward) and dorsal normal; ``chord`` (N,) m;
    ``u_q``, ``u_mid``, ``u_cp`` (N, 3) m/s the velocities of the quarter-chord, mid-chord and
    3/4-chord points; ``body`` (N,) the body of each strip; ``u_trunk`` (3,) the velocity of the
    trunk's mass centre.
    """
    trunk, _ = _ids(mj)
    rows = _wing_strips(mj, d, morph, n_sub) + [
        _trunk_strip(mj, d, morph),
        _tail_strip(mj, d, morph),
    ]
    a, b, c_hat, n, chord, body, frames = (list(x) for x in zip(*rows))

    a, b, c_hat, n = (np.array(x, float) for x in (a, b, c_hat, n))
    chord = np.array(chord, float)
    q = 0.5 * (a + b)
    mid = q - 0.25 * chord[:, None] * c_hat
    cp = q - 0.5 * chord[:, None] * c_hat

    def vel(p):
        out = np.empty_like(p)
        for i, (o, ang, lin, hinge) in enumerate(frames):
            out[i] = lin + np.cross(ang, p[i] - o)
            if hinge is not None:  # the spread hinge's own rate: not a motion through the air
                out[i] -= np.cross(hinge[0], p[i] - hinge[1])
        return out

    ang, lin = _velocity(mj, d, mujoco.mjtObj.mjOBJ_BODY, trunk)  # at xipos
    return {
        "a": a,
        "b": b,
        "q": q,
        "c_hat": c_hat,
        "n": n,
        "chord": chord,
        "u_q": vel(q),
        "u_mid": vel(mid),
        "u_cp": vel(cp),
        "body": np.array(body, int),
        "u_trunk": lin,
        "trunk": trunk,
    }
