"""The "unsteady" aerodynamic model on N strips: finite span, circulation lag, added mass,
dynamic stall and profile drag. Pure JAX, float32-clean, jittable, vmappable, differentiable.

One call, ``strip_forces(config, geom, state, h)``, advances the model's state over a step of h
seconds and returns each strip's force (N) at its quarter-chord point, the moment (N m) about that
point, and the parts. The caller (the simulation step) builds ``StripGeom`` from its sites each
step and applies the forces; ``initial(config, geom)`` is the state of a fully developed flow.

Conventions (those of ``mjx_bird.physics.aero.paper``): world frame; n the dorsal unit normal; alpha =
atan2(v.n, |v - (v.n) n|) > 0 when the air v (relative to the strip) moves along +n, i.e. meets
the ventral side; lift (along the part of n normal to the stream) grows with alpha. The chord
direction c_hat points forward (to the leading edge).

Per step, for strip i (width w = |b - a|, area S = c w):

1. Quasi-steady circulation (``quasi_steady_circulation``), from the normal wash at the 3/4-chord
   control point, split by where the velocity comes from: the motion part
   w_m = v_motion . n + sin(-alpha_0) |u_c| (camber carried by the motion part, u_c = -v . c_hat
   the chordwise airspeed) and the air part w_a = v_air . n. With ``finite_span``: the lattice's
   A Gamma = -sigma w (``lattice.py``), its wake along the flight path (``trail_direction``),
   solved with a small Tikhonov damping (``lattice.solve_regularised``, ``lattice_damping``)
   that caps the near-singular modes a flapping vehicle's poses can reach; without: 2D strip
   theory Gamma = -sigma pi c w s
   (s = (c_hat x e) . n, the strip's handedness, e = (b - a)/w). sigma = smooth sign(u_c): in
   reversed flow (air from behind) the Kutta condition sits at the geometric leading edge, which
   fixed control points cannot follow; mirroring the normal wash keeps the 2D plate's lift sign.
2. Circulation lag (``indicial.py``): Wagner on the motion part, Kuessner on the air part, in
   reduced time at the chordwise airspeed |u_c|.
3. Kutta-Joukowski on the bound segment with the local velocity, the geometric one at the quarter
   chord plus the lattice's induced velocity there: F = rho Gamma v_loc x (b - a) (so induced drag
   comes out of the lattice).
4. Separation (``stall.py``): effective angle alpha_eff from the 3/4-chord velocity plus the
   induced velocity at the quarter chord (the lifting-line downwash); Oye's f; the force
   f F_KJ + (1 - f) F_plate, F_plate = 1/2 rho S c_n |v|^2 n at mid-chord.
5. Added mass (``added_mass_force``): m_a d/dt(v_mid . n) n at mid-chord, m_a = rho pi c^2/4 w.
   d/dt is a backward difference over the step, low-passed with time constant ``am_tau`` (see
   ``added_mass_force`` for why).
6. Profile drag (``profile_drag_force``): 1/2 rho S (c_d0 + f k c_l^2) |v_loc| v_loc.

Known limits: one chordwise panel (no chordwise loading detail, pitching moment only from the
mid-chord terms); the wake is a steady horseshoe sheet along one direction, its unsteadiness only
through the 2D indicial functions; the lag and separation use the chordwise airspeed, so a strip
meeting the air edge-on or normal to itself has them frozen.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from mjx_bird.physics import pytree
from mjx_bird.physics.aero import indicial, lattice, stall

_EPS_V = 1e-3  # m/s: speed guard (the forces fade to zero below it)
_SIGN_WIDTH = 0.05  # smooth sign(u_c): u_c / sqrt(u_c^2 + (0.05 |v|)^2), ~3 deg either side of 90
_TRAIL_FALLBACK = 1e-2  # m/s: weight of the body's -x axis in the trailing direction
# The wake's cone: the trailing direction leans at most 45 deg (tan 1) from the body's -x axis,
# the edge reached smoothly over ~1e-3 of a unit vector (``wake_cone``).
WAKE_CONE_TAN = 1.0
_CONE_SMOOTH = 1e-3


@pytree.dataclass
class Config:
    """Switches and constants of the model (static, hashable). SI units."""

    finite_span: bool = pytree.field(pytree_node=False, default=True)  # lattice; off: 2D strips
    circulation_lag: bool = pytree.field(pytree_node=False, default=True)  # Wagner + Kuessner
    added_mass: bool = pytree.field(pytree_node=False, default=True)
    separation: bool = pytree.field(pytree_node=False, default=True)  # Oye + flat plate
    profile_drag: bool = pytree.field(pytree_node=False, default=True)
    rho: float = pytree.field(pytree_node=False, default=1.225)  # kg/m^3, ISA sea level
    # c_d0: the paper's drag table at 0 deg (Fig. 7, 0.02). k: the rise of a thin cambered
    # section's profile drag with lift at Re ~ 1e5 (c_d ~ 0.02 -> 0.04 at c_l = 1.4; an estimate
    # of the class of Pennycuick's (2008) profile-drag coefficient, 0.014-0.02, not a fit).
    cd0: float = pytree.field(pytree_node=False, default=0.02)
    k_cd: float = pytree.field(pytree_node=False, default=0.01)
    # Added-mass derivative low-pass, s: 4 ms, 2.5 % of the 1.5-2 Hz wingbeat's period
    # (~3 deg of phase at 2 Hz), stable with the hand's added-mass ratio (added_mass_force).
    am_tau: float = pytree.field(pytree_node=False, default=4e-3)
    # The lattice's trailing direction (``trail_direction``): "flight_path", the air relative to
    # the vehicle's trunk (``StripGeom.stream``) where given; "mean_stream", the strips'
    # area-weighted mean relative stream, flapping included.
    wake: str = pytree.field(pytree_node=False, default="flight_path")
    # Tikhonov damping of the lattice solve, 1/m (``lattice.solve_regularised``; 0: exact).
    lattice_damping: float = pytree.field(pytree_node=False, default=0.1)
    stall: stall.StallParams = pytree.field(pytree_node=False, default=stall.StallParams())
    wagner: indicial.Lag = pytree.field(pytree_node=False, default=indicial.WAGNER)
    kuessner: indicial.Lag = pytree.field(pytree_node=False, default=indicial.KUESSNER)


@pytree.dataclass
class StripGeom:
    """The strips at one instant, world frame, leading axis N.

    a, b: (N, 3) m, ends of the quarter-chord segment (the vortex line a -> b; either way round).
    chord_dir: (N, 3) unit chord direction, forward (trailing edge -> leading edge).
    normal: (N, 3) unit dorsal normal.
    chord: (N,) m.
    v_motion_cp, v_motion_mid: (N, 3) m/s, minus the velocity of the strip's 3/4-chord point and
      mid-chord point (on the chord through the segment's midpoint).
    v_air_cp, v_air_mid: (N, 3) m/s, the air's own velocity there (steady wind + gusts).
    stream: optional (3,) m/s, the air's velocity relative to the vehicle (at its trunk's mass
      centre): the lattice's trailing direction, the flight path (``trail_direction``).
    """

    a: jax.Array
    b: jax.Array
    chord_dir: jax.Array
    normal: jax.Array
    chord: jax.Array
    v_motion_cp: jax.Array
    v_air_cp: jax.Array
    v_motion_mid: jax.Array
    v_air_mid: jax.Array
    stream: jax.Array | None = None


@pytree.dataclass
class StripState:
    """What the model carries between steps, per strip (N, ...).

    wagner, kuessner: (N, 2) m^2/s, the two lag states of each indicial function.
    gamma_motion, gamma_air: (N,) m^2/s, the previous step's quasi-steady circulations (inputs).
    vn_mid: (N,) m/s, the previous step's mid-chord normal velocity (added mass).
    dvn_mid: (N,) m/s^2, its low-passed time derivative.
    f: (N,) separation function (1 attached, 0 separated).
    """

    wagner: jax.Array
    kuessner: jax.Array
    gamma_motion: jax.Array
    gamma_air: jax.Array
    vn_mid: jax.Array
    dvn_mid: jax.Array
    f: jax.Array


def _dot(x, y):
    """x . y over the last axis (3), by component: an elementwise loop, where a reduction over
    the three would be a library kernel of its own on CPU (docs/results/aero/README.md#cost)."""
    return x[..., 0] * y[..., 0] + x[..., 1] * y[..., 1] + x[..., 2] * y[..., 2]


def _safe_norm(x, eps=_EPS_V):
    return jnp.sqrt(_dot(x, x) + eps * eps)


def trail_direction(geom: StripGeom, wake: str = "flight_path") -> jax.Array:
    """The lattice's trailing direction (3,): the flight path, ``geom.stream`` (the air relative
    to the vehicle's trunk) when given, else the area-weighted mean relative stream at the control
    points; with a 1 cm/s weight of the mean -c_hat (the body's -x axis on a flat wing) so it is
    defined at zero airspeed (1e-3 rad of bias at 10 m/s).

    The flight path, not the strips' own flapping velocities: the wake is shed along it, and
    legs tilted by a down-stroke toward a wing's normal would make the horseshoes degenerate at
    low airspeed (the legs along the normal add no normal wash at the control points).
    """
    back = -jnp.mean(geom.chord_dir, axis=0)
    if geom.stream is not None and wake == "flight_path":
        v = geom.stream
    else:
        area = geom.chord * jnp.sqrt(_dot(geom.b - geom.a, geom.b - geom.a))
        wgt = area / (jnp.sum(area) + 1e-12)
        v = jnp.sum(wgt[:, None] * (geom.v_motion_cp + geom.v_air_cp), axis=0)
        back = -jnp.sum(wgt[:, None] * geom.chord_dir, axis=0)
    back = back / _safe_norm(back, 1e-6)
    t = v + _TRAIL_FALLBACK * back
    return wake_cone(t / _safe_norm(t, 1e-9), back)


def wake_cone(t: jax.Array, back: jax.Array, tan_max: float | None = None) -> jax.Array:
    """The unit direction t (3,) leaned into the cone of half-angle atan(``tan_max``) about the
    unit vector ``back``: t = a back + p (p normal to back) becomes max(a, |p| / tan_max) back
    + p, normalised, with a smooth max; unchanged well inside the cone (the stream of flight
    within 45 deg of the body's axis, below 1e-6 at 5 deg of sideslip or incidence).

    Why: a horseshoe's legs run along t from its bound vortex's ends; in a sideslip or a spin
    the stream can lie along the span, the legs then run along the neighbouring strips' bound
    vortices and their induced velocity there grows without bound (measured: 37 m/s at an
    inner-wing strip's quarter chord, from the carry-through strip's leg, as a spinning
    vehicle's stream turned along +y). The real wake leaves the trailing edge, behind the
    wing, whatever the stream; a lattice with one straight wake cannot follow it there, and
    the cone keeps it behind the wing (reversed flow, a <= 0: along ``back``).
    """
    tan_max = WAKE_CONE_TAN if tan_max is None else tan_max
    a = _dot(t, back)
    p = t - a * back
    c = _safe_norm(p, 1e-9) / tan_max
    a_max = 0.5 * (a + c + jnp.sqrt((a - c) ** 2 + _CONE_SMOOTH**2))
    t = a_max * back + p
    return t / _safe_norm(t, 1e-9)


def _frame(geom: StripGeom):
    span = geom.b - geom.a
    width = jnp.sqrt(_dot(span, span) + 1e-18)
    q = 0.5 * (geom.a + geom.b)
    cp = q - 0.5 * geom.chord[:, None] * geom.chord_dir
    handed = _dot(jnp.cross(geom.chord_dir, span / width[:, None]), geom.normal)
    return span, width, q, cp, handed


def quasi_steady_circulation(config: Config, geom: StripGeom):
    """Quasi-steady circulations of the motion and air parts, and what the rest of the step reuses.

    Returns a dict: ``gamma_motion``, ``gamma_air`` (N,) m^2/s; ``w_q`` the lattice's induced
    velocity at the quarter-chord points per unit circulation, three (N, N) [strip, point], one
    per component (zeros without ``finite_span``; ``induced``); ``u_c`` (N,) chordwise airspeed
    at the control point, m/s.
    """
    p = config.stall
    span, width, q, cp, handed = _frame(geom)
    v_cp = geom.v_motion_cp + geom.v_air_cp
    u_c = -_dot(v_cp, geom.chord_dir)
    sigma = u_c / jnp.sqrt(u_c**2 + (_SIGN_WIDTH * _safe_norm(v_cp)) ** 2)
    camber = math.sin(-p.alpha0) * jnp.sqrt(u_c**2 + _EPS_V**2)
    w = jnp.stack(
        [_dot(geom.v_motion_cp, geom.normal) + camber, _dot(geom.v_air_cp, geom.normal)], axis=-1
    )
    rhs = -sigma[:, None] * w
    n = geom.chord.shape[0]
    if config.finite_span:
        trail = trail_direction(geom, config.wake)
        core = lattice.core_radius(geom.a, geom.b, geom.chord)
        # The normal wash at the control points (the AIC) and the whole induced velocity at the
        # quarter-chord points, a Biot-Savart loop each.
        points = jnp.concatenate([cp, q])
        w = lattice.influence_wash(points, geom.a, geom.b, trail, core, geom.normal)
        A = w[0].T
        w_q = tuple(w[1:])
        gamma = lattice.solve_regularised(A, rhs, config.lattice_damping)
    else:
        gamma = (math.pi * geom.chord * handed)[:, None] * rhs
        w_q = (jnp.zeros((n, n), geom.chord.dtype),) * 3
    return {"gamma_motion": gamma[:, 0], "gamma_air": gamma[:, 1], "w_q": w_q, "u_c": u_c}


def induced(w_q: jax.Array, gamma: jax.Array) -> jax.Array:
    """The lattice's induced velocity (N, 3) m/s at the quarter-chord points: sum_j w_q[c][j, i]
    Gamma_j, from ``quasi_steady_circulation``'s ``w_q`` (three (N, N), or one (3, N, N))."""
    n = gamma.shape[0]  # each component summed over the strips in order
    return jnp.stack([lattice.sum_in_order([w[j] * gamma[j] for j in range(n)]) for w in w_q], -1)


def kutta_joukowski(rho: float, gamma, v_loc, span) -> jax.Array:
    """F = rho Gamma v_loc x (b - a), N: the circulatory force on each bound segment."""
    return rho * gamma[:, None] * jnp.cross(v_loc, span)


def separated_force(p: stall.StallParams, rho: float, area, v, normal) -> jax.Array:
    """Flat-plate normal force of the fully separated flow, 1/2 rho S c_n(alpha) |v|^2 n, N,
    written as 1/2 rho S c_n,max |v| (v . n) n (c_n = c_n,max sin alpha): smooth at |v| = 0."""
    return (0.5 * rho * p.cn_max * area * _safe_norm(v) * _dot(v, normal))[:, None] * normal


def profile_drag_force(config: Config, area, cl, f, v) -> jax.Array:
    """1/2 rho S (c_d0 + f k c_l^2) |v| v, N, along the local stream v (the air relative to the
    strip); the lift-dependent part fades with separation (the plate force carries the drag then)."""
    cd = config.cd0 + f * config.k_cd * cl * cl
    return (0.5 * config.rho * area * cd * _safe_norm(v))[:, None] * v


def added_mass(rho: float, chord, width) -> jax.Array:
    """m_a = rho pi c^2 / 4 w, kg: the 2D flat plate's apparent mass for normal motion (the mass
    of the circumscribed cylinder of air), per strip."""
    return rho * math.pi / 4.0 * chord**2 * width


def added_mass_force(config: Config, m_a, vn, vn_prev, dvn_prev, normal, h: float):
    """Added-mass force m_a d/dt(v_mid . n) n (N) and the new low-passed derivative (m/s^2).

    v_mid . n is the air's normal velocity relative to the plate at mid-chord, so a plate
    accelerating along +n (v . n falling) feels a force along -n: F = -m_a a (the hand check of
    tests/test_aero_unsteady.py). d/dt is the backward difference over the step, low-passed
    exactly with time constant tau = ``am_tau`` (beta = exp(-h / tau)).

    Why the low-pass: the simulation applies this force explicitly, from velocities of past steps,
    to bodies whose own mass m is comparable (hand: m_a = 0.015 kg against m = 0.020 kg). For a
    plate driven by a force F, m a_{n+1} = F - m_a a_n: errors grow by -m_a/m a step, oscillating
    and slowly decaying at 0.75, diverging at m_a > m (a split strip's share, a lighter wing). With
    the low-pass the factor is beta - (1 - beta) m_a/m, within (-1, 1) for any m_a/m when
    beta >= (m_a/m - 1)/(m_a/m + 1); at h = 1.85 ms and tau = 4 ms, beta = 0.63: stable up to
    m_a/m = 4.4, non-oscillating up to 1.7 (measured in the test). The cost is a first-order lag
    of tau on the added mass, 3 deg of phase at 2 Hz.
    """
    raw = (vn - vn_prev) / h
    keep = math.exp(-h / config.am_tau) if config.am_tau > 0 else 0.0
    dvn = raw + (dvn_prev - raw) * keep
    return (m_a * dvn)[:, None] * normal, dvn


def _lift_coefficient(gamma, v_loc, span, width, chord):
    """Attached c_l = 2 Gamma |v x e| / (c |v|^2) (signed by Gamma: only its square is used)."""
    e = span / width[:, None]
    return (
        2.0 * gamma * _safe_norm(jnp.cross(v_loc, e)) / (chord * (_dot(v_loc, v_loc) + _EPS_V**2))
    )


def _effective_alpha(v, normal):
    vn = _dot(v, normal)
    vp = _safe_norm(v - vn[:, None] * normal, 1e-6)
    return jnp.arctan2(vn, vp)


def initial(config: Config, geom: StripGeom) -> StripState:
    """The state of the fully developed (steady) flow about ``geom``: lags at their inputs, no
    normal acceleration, separation at its static value."""
    qs = quasi_steady_circulation(config, geom)
    gm, ga = qs["gamma_motion"], qs["gamma_air"]
    v_cp = geom.v_motion_cp + geom.v_air_cp
    v_ind = induced(qs["w_q"], gm + ga)
    alpha_eff = _effective_alpha(v_cp + v_ind, geom.normal)
    f = stall.separation_static(config.stall, alpha_eff) if config.separation else 1.0
    vn = _dot(geom.v_motion_mid + geom.v_air_mid, geom.normal)
    return StripState(
        wagner=indicial.initial(gm),
        kuessner=indicial.initial(ga),
        gamma_motion=gm,
        gamma_air=ga,
        vn_mid=vn,
        dvn_mid=jnp.zeros_like(vn),
        f=f * jnp.ones_like(vn),
    )


def strip_forces(config: Config, geom: StripGeom, state: StripState, h: float):
    """Forces on the strips now, and the state one step of h s on.

    Returns (out, new_state); out is a dict of per-strip arrays, world frame:
      ``force`` (N, 3) N: the total, applied at ``point`` (N, 3) m, the quarter-chord midpoint;
      ``moment`` (N, 3) N m about ``point`` (the mid-chord terms' arm);
      ``lift``, ``drag`` (N, 3) N: ``force`` normal to and along the geometric stream at ``point``;
      the parts ``circulatory`` (f F_KJ), ``separated``, ``added_mass``, ``profile`` (N, 3) N;
      ``alpha`` (N,) rad geometric at the control point, ``alpha_eff`` (N,) rad with the induced
      velocity; ``gamma`` (N,) m^2/s the lagged circulation, ``gamma_qs`` (N,) the quasi-steady one;
      ``f`` (N,) separation; ``cl`` (N,) attached lift coefficient.
    """
    rho = config.rho
    span, width, q, cp, _ = _frame(geom)
    area = geom.chord * width
    qs = quasi_steady_circulation(config, geom)
    gm, ga = qs["gamma_motion"], qs["gamma_air"]
    if config.circulation_lag:
        speed = jnp.sqrt(qs["u_c"] ** 2 + _EPS_V**2)
        y_m, wag = indicial.advance(
            config.wagner, state.wagner, state.gamma_motion, gm, speed, geom.chord, h
        )
        y_a, kue = indicial.advance(
            config.kuessner, state.kuessner, state.gamma_air, ga, speed, geom.chord, h
        )
        gamma = y_m + y_a
    else:
        gamma, wag, kue = gm + ga, indicial.initial(gm), indicial.initial(ga)
    v_cp = geom.v_motion_cp + geom.v_air_cp
    v_mid = geom.v_motion_mid + geom.v_air_mid
    v_qc = 2.0 * v_mid - v_cp  # rigid motion: velocity linear along the chord
    v_ind = induced(qs["w_q"], gamma)
    v_loc = v_qc + v_ind
    alpha_eff = _effective_alpha(v_cp + v_ind, geom.normal)
    if config.separation:
        f_st = stall.separation_static(config.stall, alpha_eff)
        f = stall.update(
            config.stall, state.f, f_st, jnp.sqrt(qs["u_c"] ** 2 + _EPS_V**2), geom.chord, h
        )
        sep = (1.0 - f)[:, None] * separated_force(
            config.stall, rho, area, v_cp + v_ind, geom.normal
        )
    else:
        f = jnp.ones_like(gamma)
        sep = jnp.zeros_like(v_cp)
    circ = f[:, None] * kutta_joukowski(rho, gamma, v_loc, span)
    cl = _lift_coefficient(gamma, v_loc, span, width, geom.chord)
    prof = (
        profile_drag_force(config, area, cl, f, v_loc)
        if config.profile_drag
        else jnp.zeros_like(v_cp)
    )
    vn = _dot(v_mid, geom.normal)
    if config.added_mass:
        m_a = added_mass(rho, geom.chord, width)
        am, dvn = added_mass_force(config, m_a, vn, state.vn_mid, state.dvn_mid, geom.normal, h)
    else:
        am, dvn = jnp.zeros_like(v_cp), jnp.zeros_like(vn)
    force = circ + sep + prof + am
    arm = -0.25 * geom.chord[:, None] * geom.chord_dir  # quarter chord -> mid-chord
    moment = jnp.cross(arm, sep + am)
    d = v_qc / _safe_norm(v_qc)[:, None]
    drag = _dot(force, d)[:, None] * d
    out = {
        "force": force,
        "point": q,
        "moment": moment,
        "lift": force - drag,
        "drag": drag,
        "circulatory": circ,
        "separated": sep,
        "added_mass": am,
        "profile": prof,
        "alpha": _effective_alpha(v_cp, geom.normal),
        "alpha_eff": alpha_eff,
        "gamma": gamma,
        "gamma_qs": gm + ga,
        "f": f,
        "cl": cl,
    }
    new = StripState(
        wagner=wag, kuessner=kue, gamma_motion=gm, gamma_air=ga, vn_mid=vn, dvn_mid=dvn, f=f
    )
    return out, new


# Trunk parasite drag. Frontal area of the trunk ellipsoid, semi-axes (0.22, 0.065, 0.06) m
# (``Morphology.trunk_semi_axes``): pi b c = 0.01225 m^2. C_D = 0.1 referred to it: Pennycuick's
# body drag coefficient C_Db (Pennycuick, Modelling the Flying Bird, 2008: 0.1 for a
# streamlined bird's body; the anchors' power curve uses it), whose 0.08-0.2 range the wind-tunnel
# bodies span.
BODY_DRAG_COEFFICIENT = 0.1


def frontal_area(semi_axes) -> float:
    """Frontal area of an ellipsoid moving along its first axis, pi b c, m^2."""
    return math.pi * semi_axes[1] * semi_axes[2]


def parasite_drag(v_rel, area, cd: float = BODY_DRAG_COEFFICIENT, rho: float = 1.225):
    """Body drag 1/2 rho C_D A |v| v, N, along the air's velocity v_rel (..., 3) relative to the
    body (= -1/2 rho C_D A |u| u for the body's own velocity u in still air); smooth at v = 0."""
    return (0.5 * rho * cd * area * _safe_norm(v_rel))[..., None] * v_rel
