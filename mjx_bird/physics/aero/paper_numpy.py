"""Independent NumPy (float64) reference of the aerodynamics, Eqs. (6)-(12), on C MuJoCo data:
the tests check ``aero.py`` against it, and ``bench_peers`` times C MuJoCo stepping with it.

Written from the paper, not from ``mjx_bird/physics/aero/paper.py``: the directions are the literal Eqs. (6)-(7)
with ``np.cross``, the coefficient curves are SciPy's PCHIP through the Fig. 7 points, and the site
velocities come from C MuJoCo (``mj_objectVelocity``), not from MJX's ``cvel``.
"""

from __future__ import annotations

import mujoco
import numpy as np
from scipy.interpolate import PchipInterpolator

from mjx_bird.physics.constants import SITE_NAMES, TAIL_SURFACE

# Fig. 7 control points (alpha in deg, coefficient). The printed x_4 = (-90, 0.5) repeats x_0's
# abscissa; (+90, 0.5) is the only reading that makes c_l a function of alpha.
LIFT_POINTS = ((-90.0, -0.5), (-10.0, -1.26), (-5.0, 0.0), (15.0, 1.8), (90.0, 0.5))
DRAG_POINTS = ((-90.0, 2.0), (0.0, 0.02), (90.0, 2.0))

_cl = PchipInterpolator(*np.array(LIFT_POINTS).T)
_cd = PchipInterpolator(*np.array(DRAG_POINTS).T)


def lift_coefficient(alpha):
    """c_l(alpha), alpha in rad."""
    return _cl(np.degrees(alpha))


def drag_coefficient(alpha):
    """c_d(alpha), alpha in rad."""
    return _cd(np.degrees(alpha))


def surface_force(v, n, area, rho):
    """Eqs. (6)-(9) for one surface, or for many along leading axes: (lift (..., 3), drag
    (..., 3), alpha (...)) in N, N, rad.

    v: air velocity relative to the surface (m/s), n: unit normal, area: m^2, rho: kg/m^3.
    """
    v = np.asarray(v, float)
    n = np.asarray(n, float)
    speed = np.linalg.norm(v, axis=-1)
    d = v / speed[..., None]  # Eq. (6)
    dxn = np.cross(d, n)
    l = np.cross(dxn, d) / np.linalg.norm(dxn, axis=-1)[..., None]  # Eq. (7)
    alpha = np.arcsin(np.clip(np.sum(d * n, axis=-1), -1.0, 1.0))
    q = 0.5 * rho * np.asarray(area, float) * speed**2
    lift = (q * lift_coefficient(alpha))[..., None] * l  # Eq. (8)
    drag = (q * drag_coefficient(alpha))[..., None] * d  # Eq. (9)
    return lift, drag, alpha


def tail_area(q_spread, tail_length, u_bar_14, gain=1.78):
    """Eq. (11) read as a sector of radius R: S_t = pi R^2 phi / 360, phi in deg; Eq. (12) with
    the spread angle q15 (the package's documented reading): phi = gain q15 + u_bar_14 (deg)."""
    phi = np.clip(gain * np.degrees(q_spread) + np.degrees(u_bar_14), 0.0, 360.0)
    return np.pi * tail_length**2 * phi / 360.0


def site_ids(mj):
    return [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, n) for n in SITE_NAMES]


def aero(mj, d, morph, rho, wind=(0.0, 0.0, 0.0)):
    """Forces of the 9 surfaces on C MuJoCo data (after ``mj_forward``), float64.

    ``wind``: the air velocity (3,), or per surface (9, 3) as a record's ``air_velocity`` holds it.
    Returns lift, drag (9, 3) N, alpha (9,) rad, and xfrc (nbody, 6): per body the summed force and
    the torque about the body's mass centre ``xipos`` (the point ``xfrc_applied`` acts at).
    """
    wind = np.broadcast_to(np.asarray(wind, float), (len(SITE_NAMES), 3))
    sids = site_ids(mj)
    jid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, "tail_spread")
    q15 = d.qpos[mj.jnt_qposadr[jid]]
    v_rel = np.empty((len(sids), 3))
    res = np.zeros(6)
    for k, i in enumerate(sids):
        mujoco.mj_objectVelocity(mj, d, mujoco.mjtObj.mjOBJ_SITE, i, res, 0)  # [ang; lin], world
        v_rel[k] = wind[k] - res[3:]
    normal = d.site_xmat[sids].reshape(-1, 3, 3)[:, :, 2]
    area = 4.0 * mj.site_size[sids, 0] * mj.site_size[sids, 1]
    area[TAIL_SURFACE] = tail_area(
        q15, morph.tail_length, morph.tail_limits[1][1], morph.tail_phi_gain
    )
    lift, drag, alpha = surface_force(v_rel, normal, area, rho)
    f = lift + drag  # Eq. (10), per surface
    bodies = mj.site_bodyid[sids]
    xfrc = np.zeros((mj.nbody, 6))
    np.add.at(xfrc[:, :3], bodies, f)
    np.add.at(xfrc[:, 3:], bodies, np.cross(d.site_xpos[sids] - d.xipos[bodies], f))
    return lift, drag, alpha, xfrc
