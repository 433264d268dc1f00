"""Quasi-steady blade-element aerodynamics on the 9 surfaces, Eqs. (6)-(12). Pure JAX.

Each surface is a box site ``aero_<surface>`` of the model: its centre is where the force acts, its
z axis the (dorsal) surface normal n, its planform 4 sx sy the area S (the tail's S comes from
Eqs. 11-12). The force on surface i, with v the air velocity relative to the surface point:

- Eq. (6)  drag direction  d = v / |v|
- Eq. (7)  lift direction  l = (d x n) x d / |d x n|  (= the part of n normal to d)
- alpha = asin(d . n): positive when the wind meets the surface from the side opposite its normal
  (a surface with n up, pitched nose-up in a head wind, has alpha > 0 and lift along +l).
- Eq. (8)  F_L = 1/2 c_l(alpha) rho S |v|^2 l,  Eq. (9)  F_D = 1/2 c_d(alpha) rho S |v|^2 d
- Eq. (10) F_aero = sum_i F_L^i + F_D^i, applied as a wrench on each site's body.

v = w - u, with u the velocity of the surface centre and w the air velocity there: ``Physics.wind``
plus, when an ``airfield.Air`` is given, its steady wind, gusts and turbulence at the step's time and
that point (``airfield.velocity``). With no ``Air`` the wind term is skipped at trace time.

The products are rearranged so no division by |v| or |d x n| appears unguarded: the function and
its gradient are finite at |v| = 0 and at v parallel to n (tests/test_aero.py).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics.airfield import velocity as air_velocity
from mjx_bird.physics.constants import NSURFACE, TAIL_SURFACE

# Fig. 7 control points, (alpha [deg], coefficient). The printed "x_4 = (-90, 0.5)" duplicates
# x_0's abscissa; read as (+90, 0.5), the only reading that gives a function of alpha.
LIFT_POINTS = ((-90.0, -0.5), (-10.0, -1.26), (-5.0, 0.0), (15.0, 1.8), (90.0, 0.5))
DRAG_POINTS = ((-90.0, 2.0), (0.0, 0.02), (90.0, 2.0))

_EPS_V = 1e-3  # m/s: speed below which the force fades to zero smoothly
_EPS_PERP = 1e-6  # m/s: guard of the in-plane speed at v parallel to n


def _edge_slope(h0, h1, m0, m1):
    # One-sided three-point end slope, limited to keep shape (Fritsch & Butland 1984).
    d = ((2 * h0 + h1) * m0 - h0 * m1) / (h0 + h1)
    if np.sign(d) != np.sign(m0):
        return 0.0
    if np.sign(m0) != np.sign(m1) and abs(d) > abs(3 * m0):
        return 3 * m0
    return d


def pchip_slopes(points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node abscissae, values and shape-preserving slopes (Fritsch-Carlson, weighted harmonic)."""
    x = np.array([p[0] for p in points], float)
    y = np.array([p[1] for p in points], float)
    h = np.diff(x)
    m = np.diff(y) / h
    dk = np.zeros_like(y)
    for k in range(1, len(x) - 1):
        if m[k - 1] * m[k] <= 0:
            dk[k] = 0.0  # local extremum or flat: zero slope keeps the curve inside the data range
        else:
            w1, w2 = 2 * h[k] + h[k - 1], h[k] + 2 * h[k - 1]
            dk[k] = (w1 + w2) / (w1 / m[k - 1] + w2 / m[k])
    dk[0] = _edge_slope(h[0], h[1], m[0], m[1])
    dk[-1] = _edge_slope(h[-1], h[-2], m[-1], m[-2])
    return x, y, dk


def _hermite(points):
    x, y, dk = pchip_slopes(points)
    xn, yn, dn = (np.asarray(a, np.float32) for a in (x, y, dk))  # no JAX array at import

    def f(t: jax.Array) -> jax.Array:
        xj, yj, dj = jnp.asarray(xn), jnp.asarray(yn), jnp.asarray(dn)
        t = jnp.clip(t, xj[0], xj[-1])
        k = jnp.clip(jnp.searchsorted(xj, t, side="right", method="compare_all") - 1, 0, len(x) - 2)
        h = xj[k + 1] - xj[k]
        s = (t - xj[k]) / h
        h00 = (1 + 2 * s) * (1 - s) ** 2
        h10 = s * (1 - s) ** 2
        h01 = s * s * (3 - 2 * s)
        h11 = s * s * (s - 1)
        return h00 * yj[k] + h10 * h * dj[k] + h01 * yj[k + 1] + h11 * h * dj[k + 1]

    return f


_cl_deg = _hermite(LIFT_POINTS)
_cd_deg = _hermite(DRAG_POINTS)


def lift_coefficient(alpha: jax.Array) -> jax.Array:
    """c_l(alpha), alpha in rad: PCHIP through the Fig. 7 lift points."""
    return _cl_deg(jnp.degrees(alpha))


def drag_coefficient(alpha: jax.Array) -> jax.Array:
    """c_d(alpha), alpha in rad: PCHIP through the Fig. 7 drag points."""
    return _cd_deg(jnp.degrees(alpha))


def tail_area(q_spread: jax.Array, tail_length: float, u_bar_14: float, gain: float = 1.78):
    """Tail area S_t, Eqs. (11)-(12), m^2.

    Eq. (11) "S_t = Pi^2 phi / 360" is read as a circular sector of radius R = tail length and
    opening phi in degrees: S_t = pi R^2 phi / 360. Eq. (12) as printed, phi = 1.78 max(q13, q14) +
    u_bar_14, would let tail bend and twist open the fan and leave the spread joint without effect;
    we read its variable as the spread angle q15: phi = 1.78 q15 + u_bar_14 (degrees), so the fan
    is u_bar_14 = 30 deg wide when closed and opens to 101 deg at q15 = 40 deg.
    """
    phi_deg = gain * jnp.degrees(q_spread) + math.degrees(u_bar_14)
    phi_deg = jnp.clip(phi_deg, 0.0, 360.0)
    return math.pi * tail_length**2 * phi_deg / 360.0


def _safe_norm(x: jax.Array, eps: float, axis=-1) -> jax.Array:
    return jnp.sqrt(jnp.sum(x * x, axis=axis) + eps * eps)


def surface_forces(v_rel: jax.Array, normal: jax.Array, area: jax.Array, rho: float):
    """Eqs. (6)-(9) on a stack of surfaces.

    Args:
      v_rel: (..., 3) air velocity relative to the surface point, m/s (world frame).
      normal: (..., 3) unit surface normal n.
      area: (...,) planform area S, m^2.
      rho: air density, kg/m^3.
    Returns:
      lift (..., 3) N, drag (..., 3) N, alpha (...,) rad.
    """
    speed = _safe_norm(v_rel, _EPS_V)  # |v|
    vn = jnp.sum(v_rel * normal, axis=-1)  # v . n = |v| sin(alpha)
    v_perp = v_rel - vn[..., None] * normal
    vp = _safe_norm(v_perp, _EPS_PERP)  # |v| cos(alpha)
    alpha = jnp.arctan2(vn, vp)  # = asin(d . n), well-conditioned near +/-90 deg
    cl = lift_coefficient(alpha)
    cd = drag_coefficient(alpha)
    q = 0.5 * rho * area  # N s^2/m^2
    # l = (n - d (d.n)) / |n - d (d.n)| = (|v|^2 n - (v.n) v) / (|v|^2 cos a), |v| cos a = vp.
    # Written with v_perp (|v|^2 n - (v.n) v = |v_perp|^2 n - (v.n) v_perp) so that nothing
    # cancels when v is nearly parallel to n (float32 residue would otherwise be amplified).
    lift_dir_scaled = vp[..., None] ** 2 * normal - vn[..., None] * v_perp  # |v|^2 cos(a) l
    lift = (q * cl * speed / vp)[..., None] * lift_dir_scaled
    drag = (q * cd * speed)[..., None] * v_rel  # 1/2 rho S c_d |v|^2 d
    return lift, drag, alpha


def surface_state(bird, d):
    """Position, normal and velocity of the 9 aero sites (world frame) from MJX kinematics.

    Needs ``site_xpos, site_xmat, cvel, subtree_com`` of the current state (fwd_position and
    com_vel). cvel is the spatial velocity [ang; lin] about the root's subtree centre of mass.
    """
    sid = jnp.asarray(bird.site_id)
    body = jnp.asarray(bird.site_body)
    pos = d.site_xpos[sid]
    normal = d.site_xmat[sid][:, :, 2]
    cvel = d.cvel[body]
    com = d.subtree_com[bird.trunk_id]
    vel = cvel[:, 3:] + jnp.cross(cvel[:, :3], pos - com)
    return pos, normal, vel


def surface_areas(bird, qpos: jax.Array) -> jax.Array:
    """Areas of the 9 surfaces: site planforms for the wings, Eqs. (11)-(12) for the tail."""
    m = bird.morph
    q15 = qpos[bird.qpos_adr[-1]]
    st = tail_area(q15, m.tail_length, m.tail_limits[1][1], m.tail_phi_gain)
    # in the areas' own dtype: a float64 tail area (an x64 caller) is rounded as the scatter
    # would round it anyway (JAX warns of the implicit cast, and will refuse it)
    return bird.site_area.at[TAIL_SURFACE].set(st.astype(bird.site_area.dtype))


def aero(bird, d, wind: jax.Array | None = None, air=None):
    """Aerodynamic forces of the current state.

    ``wind``: air velocity (3,) or per surface (9, 3), m/s (default ``Physics.wind``); ``air``: a
    ``airfield.Air`` whose velocity at the state's time and each surface centre is added to it (None:
    skipped, nothing is evaluated).

    Returns a dict with ``xfrc`` (nbody, 6): the wrench [force; torque about the body's centre of
    mass] for ``Data.xfrc_applied``; and per surface ``lift``, ``drag`` (9, 3) N, ``alpha`` (9,)
    rad, ``pos`` (9, 3) m; with ``air``, also ``air_velocity`` (9, 3) m/s, the wind each surface
    met.
    """
    if wind is None:
        wind = jnp.asarray(bird.physics.wind, jnp.float32)
    pos, normal, vel = surface_state(bird, d)
    if air is not None:
        wind = wind + air_velocity(air, d.time, pos).astype(pos.dtype)
    area = surface_areas(bird, d.qpos)
    lift, drag, alpha = surface_forces(wind - vel, normal, area, bird.physics.air_density)
    force = lift + drag
    body = jnp.asarray(bird.site_body)
    torque = jnp.cross(pos - d.xipos[body], force)
    wrench = jnp.concatenate([force, torque], axis=-1)
    xfrc = jax.ops.segment_sum(wrench, body, num_segments=bird.nbody)
    assert lift.shape[0] == NSURFACE
    out = {"xfrc": xfrc, "lift": lift, "drag": drag, "alpha": alpha, "pos": pos}
    if air is not None:
        out["air_velocity"] = wind
    return out
