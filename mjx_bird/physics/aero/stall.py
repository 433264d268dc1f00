"""Dynamic stall: Oye's one-state model of the Kirchhoff separation point, and the flat-plate
normal force of the separated flow. Angles in rad.

The strip's force is a blend, with the separation function f in [0, 1] (1: attached),

    F = f F_attached + (1 - f) F_separated,

F_attached the lattice's (lagged) Kutta-Joukowski force, F_separated a flat plate's normal force
c_n = ``cn_max`` sin(alpha) along the surface normal (Hoerner, Fluid-Dynamic Drag, 1965: c_n ~ 2
for a 2D plate normal to the stream; DeLaurier 1993's post-stall normal force has this form).
This is the form OpenFAST's unsteady aerodynamics uses for Oye's model (docs/source/user/aerodyn/
theory_ua.rst: c_l = f c_l,inv + (1 - f) c_l,fs).

Static separation: f_st(alpha) = sigma((D - a_e)/w) sigma((D + a_e)/w), a_e = alpha - alpha_0,
D = alpha_stall - alpha_0, sigma the logistic function: f_st = 1/2 at alpha = alpha_stall (and at
the mirror angle 2 alpha_0 - alpha_stall on the negative side), smooth, 1 near alpha_0 and 0 far
past stall.

Dynamics (Oye 1991; Hansen, Gaunaa & Madsen, Risoe-R-1354, 2004):
df/ds = (f_st(alpha_eff) - f) / T_f, s = 2 U t / c, discretised exactly over a step (unconditionally
stable, frozen at U = 0). At alpha-dot = 0 the state settles to f_st, so the force returns to the
static polar. T_f = 4 semi-chord times, i.e. tau = 4 c / (2 U) s (Hansen et al.'s 4 for the
separation lag of thin sections; OpenFAST's Oye default T_f0 = 6 is the same class).

Defaults, with sources:

- alpha_0 = -5 deg: zero-lift angle of the cambered section, where the paper's lift table (Fig. 7,
  ``mjx_bird.physics.aero.paper.LIFT_POINTS``) has zero lift.
- alpha_stall = 17 deg, width = 1.5 deg: the paper's table saturates at 15 deg (c_l = 1.8); with
  a = 2 pi these give the section's static c_l(15 deg) = 1.81 and c_l,max = 1.86 at 13.8 deg.
- cn_max = 2.0 (Hoerner; above).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from mjx_bird.physics import pytree

DEG = math.pi / 180.0
_EPS_C = 1e-6  # m: chord guard


@pytree.dataclass
class StallParams:
    """Section and dynamic-stall constants (static). Angles in rad."""

    alpha0: float = pytree.field(pytree_node=False, default=-5.0 * DEG)  # zero-lift angle
    alpha_stall: float = pytree.field(pytree_node=False, default=17.0 * DEG)  # f_st = 1/2 here
    width: float = pytree.field(pytree_node=False, default=1.5 * DEG)  # logistic width
    tau_s: float = pytree.field(pytree_node=False, default=4.0)  # T_f in semi-chord times s
    cn_max: float = pytree.field(pytree_node=False, default=2.0)  # flat-plate c_n at 90 deg


def separation_static(p: StallParams, alpha: jax.Array) -> jax.Array:
    """f_st(alpha), the static separation function."""
    ae = alpha - p.alpha0
    span = p.alpha_stall - p.alpha0
    return jax.nn.sigmoid((span - ae) / p.width) * jax.nn.sigmoid((span + ae) / p.width)


def update(p: StallParams, f, f_st, speed, chord, h: float) -> jax.Array:
    """f after one step of h s towards f_st (exact exponential, speed U m/s, chord c m)."""
    ds = 2.0 * speed * h / (chord + _EPS_C)
    return f_st + (f - f_st) * jnp.exp(-ds / p.tau_s)


def normal_coefficient(p: StallParams, alpha: jax.Array) -> jax.Array:
    """c_n of the fully separated flat plate, along the surface normal."""
    return p.cn_max * jnp.sin(alpha)


def attached_lift(p: StallParams, alpha: jax.Array) -> jax.Array:
    """2D attached lift coefficient of the strip model (thin airfoil with camber as a normal wash):
    c_l = 2 pi (sin alpha + cos alpha sin(-alpha_0)), ~ 2 pi (alpha - alpha_0) for small angles."""
    return 2.0 * math.pi * (jnp.sin(alpha) + jnp.cos(alpha) * math.sin(-p.alpha0))


def static_polar(p: StallParams, alpha: jax.Array):
    """Static 2D (c_l, c_d pressure part) of the blend at f = f_st(alpha), no profile drag."""
    f = separation_static(p, alpha)
    cn = normal_coefficient(p, alpha)
    cl = f * attached_lift(p, alpha) + (1.0 - f) * cn * jnp.cos(alpha)
    cd = (1.0 - f) * cn * jnp.sin(alpha)
    return cl, cd
