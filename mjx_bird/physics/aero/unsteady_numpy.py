"""Independent NumPy (float64) reference of the "unsteady" aerodynamic model on the vehicle
(``aero.unsteady`` + ``aero.vehicle``), on C MuJoCo data, so a recorded flight's every-step
``xfrc_applied`` (and the model's state chain) can be recomputed from the record alone.

Written from the model's equations (``unsteady.py``'s module doc), not from its array code:

- the strips are laid out from the C MuJoCo sites and the ``Morphology`` (2 strips per wing
  segment across the site's span, the trunk's carry-through strip between the shoulders at the
  wing incidence, the tail strip of width S_t / R with S_t from ``paper_numpy.tail_area``);
- the tail strip's frame is the tail site's frame turned back about the spread hinge's world axis
  (C MuJoCo's ``xaxis``) by -q15, and its points' velocities lose the hinge's own contribution
  q15_dot xaxis x (p - xanchor) (the hinge's anchor, not the site: the two coincide by
  construction, and this reads them from MuJoCo);
- every point velocity is the rigid transfer of ``mj_objectVelocity`` (the site's, the trunk
  body's), the quarter-chord velocity included (the JAX code extrapolates it along the chord);
- the horseshoe lattice's Biot-Savart sum (Scully core) is written per segment, its trailing
  direction the flight path (the air relative to the trunk's mass centre) or the mean stream
  (``Config.wake``), and solved with ``np.linalg.solve`` (damped least squares with
  ``Config.lattice_damping``);
- the lags (Wagner/Kuessner), Oye's separation, the added-mass derivative and its low-pass use the
  same discretisation as the JAX model (the point is to check the vehicle coupling and the JAX
  array code, not the discretisation), with the constants read from the JAX modules' dataclass
  defaults (``unsteady.Config``, ``stall.StallParams``, ``indicial.WAGNER``/``KUESSNER``) and the
  small guards (``_EPS_V`` ...) copied here. No JAX call at run time.

``aero`` computes one step; ``replay_forces`` recomputes a record's xfrc and checks its
``aero_state`` chain.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from mjx_bird.physics.aero import lattice, unsteady, vehicle
from mjx_bird.physics.aero.strips_numpy import strips

# Constants of the JAX model (plain Python floats of its modules; the rest comes with the
# ``unsteady.Config``: ``stall.StallParams``, ``indicial.WAGNER``/``KUESSNER``, c_d0, k, ...).
EPS_V = 1e-3  # m/s: unsteady._EPS_V
SIGN_WIDTH = 0.05  # unsteady._SIGN_WIDTH
TRAIL_FALLBACK = 1e-2  # m/s: unsteady._TRAIL_FALLBACK
CONE_SMOOTH = 1e-3  # unsteady._CONE_SMOOTH
EPS_C = 1e-6  # m: indicial/stall chord guard
CORE_FRACTION = lattice.CORE_FRACTION
CORE_FLOOR = 1e-6  # m: lattice._CORE_FLOOR
EPS_LEN = 1e-6  # m: lattice._EPS_LEN
BODY_CD = unsteady.BODY_DRAG_COEFFICIENT
#: The JAX model's horseshoes (``unsteady.quasi_steady_circulation``): legs straight from the
#: bound vortex along the trailing direction (False, the only ones ``lattice.influence`` lays),
#: or first along the strip's chord to its trailing edge (True: this reference's own, for
#: comparison). Follow the JAX model if it changes.
CHORD_LEGS = False

#: The record's state columns (``vehicle.STATE_COLUMNS``), written out.
COLUMNS = (
    "wagner_0",
    "wagner_1",
    "kuessner_0",
    "kuessner_1",
    "gamma_motion",
    "gamma_air",
    "vn_mid",
    "dvn_mid",
    "f",
)


def default_config() -> unsteady.Config:
    """The vehicle's settings (``vehicle.config_of``): ``unsteady.Config``'s defaults with the
    vehicle's wake (``vehicle.WAKE``, where defined). Plain dataclass values, no JAX."""
    cfg = unsteady.Config()
    if hasattr(vehicle, "WAKE"):
        cfg = dataclasses.replace(cfg, wake=vehicle.WAKE)
    return cfg


def _dot(x, y):
    return np.sum(x * y, axis=-1)


def _snorm(x, eps=EPS_V):
    return np.sqrt(_dot(x, x) + eps * eps)


def _sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


# ---------------------------------------------------------------------------------------------
# The horseshoe lattice
# ---------------------------------------------------------------------------------------------


def _segment(p, a, b, rc):
    """Biot-Savart, unit circulation on the line a -> b, at points p (P, 3) from segments (N, 3):
    (P, N, 3). Katz & Plotkin's segment law with a Scully core (|r1 x r2|^2 + r_c^2 |r0|^2)."""
    r0 = (b - a)[None]
    r1 = p[:, None] - a[None]
    r2 = p[:, None] - b[None]
    c = np.cross(r1, r2)
    den = _dot(c, c) + rc * rc * _dot(r0, r0)
    e1 = r1 / _snorm(r1, EPS_LEN)[..., None]
    e2 = r2 / _snorm(r2, EPS_LEN)[..., None]
    return (_dot(r0, e1 - e2) / (4.0 * math.pi * den))[..., None] * c


def _semi_infinite(p, n, t, rc):
    """Biot-Savart of the semi-infinite line from the nodes n (N, 3) to infinity along the unit t,
    unit circulation, at points p (P, 3): (P, N, 3). The segment law's limit as its far end goes
    downstream: (t x r) (1 + t . r/|r|) / (4 pi (|t x r|^2 + r_c^2)), r = p - n."""
    r = p[:, None] - n[None]
    c = np.cross(np.broadcast_to(t, r.shape), r)
    den = _dot(c, c) + rc * rc
    cos = _dot(r, t) / _snorm(r, EPS_LEN)
    return ((1.0 + cos) / (4.0 * math.pi * den))[..., None] * c


def horseshoes(p, a, b, trail, chord, c_hat=None):
    """Induced velocity at p (P, 3) of each horseshoe (N) of unit circulation, (P, N, 3).

    The horseshoe of strip j: the bound vortex a -> b; with ``c_hat`` its legs first run back
    along the strip's own chord to the trailing edge (3/4 c behind the quarter chord) and from
    there along ``trail`` to infinity; without, straight along ``trail`` from a and b. One
    Scully core for all: ``CORE_FRACTION`` of the smallest chord or width."""
    width = np.linalg.norm(b - a, axis=-1)
    rc = CORE_FRACTION * np.min(np.minimum(chord, width)) + CORE_FLOOR
    if c_hat is None:
        ta, tb = a, b
        legs = 0.0
    else:
        te = -0.75 * chord[:, None] * c_hat
        ta, tb = a + te, b + te
        legs = _segment(p, ta, a, rc) + _segment(p, b, tb, rc)
    return (
        _semi_infinite(p, tb, trail, rc)
        - _semi_infinite(p, ta, trail, rc)
        + _segment(p, a, b, rc)
        + legs
    )


# ---------------------------------------------------------------------------------------------
# One step
# ---------------------------------------------------------------------------------------------


def _cone(t, back, tan_max=unsteady.WAKE_CONE_TAN):
    """The wake within atan(tan_max) of the body's -x axis ``back``: the along-axis part raised
    to |normal part| / tan_max where it is smaller (a smooth max), then normalised."""
    a = float(np.dot(t, back))
    p = t - a * back
    c = math.sqrt(float(np.dot(p, p)) + 1e-18) / tan_max
    a_max = 0.5 * (a + c + math.sqrt((a - c) ** 2 + CONE_SMOOTH**2))
    t = a_max * back + p
    return t / _snorm(t, 1e-9)


def _circulation(cfg, g, v_cp, vm_cp, w_strip, w_trunk, cp, area, span, width, chord_legs):
    """Step 1 of ``aero``: the quasi-steady circulations (N, 2) of the motion and of the air at
    the 3/4-chord points, the lattice's (or none's) influence at the quarter-chord points
    (N, N, 3) and u_c, the chordwise stream (N,)."""
    a, b, q, c_hat, n, chord = g["a"], g["b"], g["q"], g["c_hat"], g["n"], g["chord"]
    N = len(chord)
    # 1. Quasi-steady circulation at the 3/4-chord points.
    u_c = -_dot(v_cp, c_hat)
    sigma = u_c / np.sqrt(u_c**2 + (SIGN_WIDTH * _snorm(v_cp)) ** 2)
    camber = math.sin(-cfg.stall.alpha0) * np.sqrt(u_c**2 + EPS_V**2)
    wash = np.stack([_dot(vm_cp, n) + camber, _dot(w_strip, n)], axis=1)
    rhs = -sigma[:, None] * wash
    if cfg.finite_span:
        if getattr(cfg, "wake", "flight_path") == "flight_path":
            # The flight path: the air relative to the trunk's mass centre.
            stream = w_trunk - g["u_trunk"]
            back = -np.mean(c_hat, axis=0)
        else:
            # The strips' area-weighted mean relative stream at their control points.
            wgt = area / (np.sum(area) + 1e-12)
            stream = wgt @ v_cp
            back = -(wgt @ c_hat)
        back = back / _snorm(back, 1e-6)
        t = stream + TRAIL_FALLBACK * back
        t = _cone(t / _snorm(t, 1e-9), back)
        legs = CHORD_LEGS if chord_legs is None else chord_legs
        infl = horseshoes(np.concatenate([cp, q]), a, b, t, chord, c_hat if legs else None)
        A = np.einsum("ijk,ik->ij", infl[:N], n)
        lam = getattr(cfg, "lattice_damping", 0.0)
        if lam > 0:  # damped least squares (Tikhonov)
            gam = np.linalg.solve(A.T @ A + lam * lam * np.eye(N), A.T @ rhs)
        else:
            gam = np.linalg.solve(A, rhs)
        w_q = infl[N:]
    else:
        handed = _dot(np.cross(c_hat, span / width[:, None]), n)
        gam = (math.pi * chord * handed)[:, None] * rhs
        w_q = np.zeros((N, N, 3))
    return gam, w_q, u_c


def _lags(cfg, X, gm, ga, ds):
    """Step 2 of ``aero``: the circulation through the Wagner and Kuessner lags (reduced-time
    step ``ds``), with their new states (N, 2) each."""

    def lag(L, Xs, x_prev, x):
        held = 0.5 * (x_prev + x)
        Xn = held[:, None] + (Xs - held[:, None]) * np.exp(
            -np.array([L.b1, L.b2])[None] * ds[:, None]
        )
        return (1.0 - L.A1 - L.A2) * x + L.A1 * Xn[:, 0] + L.A2 * Xn[:, 1], Xn

    if cfg.circulation_lag:
        y_m, wag = lag(cfg.wagner, X[:, 0:2], X[:, 4], gm)
        y_a, kue = lag(cfg.kuessner, X[:, 2:4], X[:, 5], ga)
        gamma = y_m + y_a
    else:
        gamma, wag, kue = gm + ga, np.stack([gm, gm], 1), np.stack([ga, ga], 1)
    return gamma, wag, kue


def _loads(cfg, X, g, gamma, w_q, v_qc, v_cp, v_mid, ds, dt, rho, area, span, width):
    """Steps 3-6 of ``aero``: the strips' circulatory, separated, profile and added-mass forces
    (N, 3), the moment about the quarter-chord point, and the state they leave."""
    c_hat, n, chord = g["c_hat"], g["n"], g["chord"]
    N = len(chord)
    # 3-4. Kutta-Joukowski in the local stream; Oye's separation and the flat plate.
    v_ind = np.einsum("ijk,j->ik", w_q, gamma)
    v_loc = v_qc + v_ind
    v_eff = v_cp + v_ind
    vn_eff = _dot(v_eff, n)
    alpha_eff = np.arctan2(vn_eff, _snorm(v_eff - vn_eff[:, None] * n, 1e-6))
    sp = cfg.stall
    if cfg.separation:
        ae = alpha_eff - sp.alpha0
        D = sp.alpha_stall - sp.alpha0
        f_st = _sigmoid((D - ae) / sp.width) * _sigmoid((D + ae) / sp.width)
        f = f_st + (X[:, 8] - f_st) * np.exp(-ds / sp.tau_s)
        sep = ((1.0 - f) * 0.5 * rho * sp.cn_max * area * _snorm(v_eff) * vn_eff)[:, None] * n
    else:
        f = np.ones(N)
        sep = np.zeros((N, 3))
    circ = (f * rho * gamma)[:, None] * np.cross(v_loc, span)
    # 6. Profile drag with the attached c_l.
    e = span / width[:, None]
    cl = 2.0 * gamma * _snorm(np.cross(v_loc, e)) / (chord * (_dot(v_loc, v_loc) + EPS_V**2))
    if cfg.profile_drag:
        cd = cfg.cd0 + f * cfg.k_cd * cl * cl
        prof = (0.5 * rho * area * cd * _snorm(v_loc))[:, None] * v_loc
    else:
        prof = np.zeros((N, 3))
    # 5. Added mass, low-passed backward difference of the mid-chord normal velocity.
    vn = _dot(v_mid, n)
    if cfg.added_mass:
        m_a = rho * math.pi / 4.0 * chord**2 * width
        raw = (vn - X[:, 6]) / dt
        keep = math.exp(-dt / cfg.am_tau) if cfg.am_tau > 0 else 0.0
        dvn = raw + (X[:, 7] - raw) * keep
        am = (m_a * dvn)[:, None] * n
    else:
        dvn = np.zeros(N)
        am = np.zeros((N, 3))
    force = circ + sep + prof + am
    moment = np.cross(-0.25 * chord[:, None] * c_hat, sep + am)

    return {
        "circulatory": circ,
        "separated": sep,
        "profile": prof,
        "added_mass": am,
        "force": force,
        "moment": moment,
        "alpha_eff": alpha_eff,
        "f": f,
        "cl": cl,
        "vn": vn,
        "dvn": dvn,
    }


def _wrenches(mj, d, morph, cfg, g, w_trunk, force, moment, rho):
    """The trunk's parasite drag (3,) N in the flight path's stream, at its mass centre, and the
    wrenches (nbody, 6) of the strips' forces and moments and of that drag about each body's
    ``xipos``."""
    ax = morph.trunk_semi_axes
    stream = w_trunk - g["u_trunk"]
    drag = 0.5 * rho * BODY_CD * math.pi * ax[1] * ax[2] * _snorm(stream) * stream
    if not cfg.profile_drag:
        drag = np.zeros(3)
    q, body = g["q"], g["body"]
    xfrc = np.zeros((mj.nbody, 6))
    np.add.at(xfrc[:, :3], body, force)
    np.add.at(xfrc[:, 3:], body, np.cross(q - d.xipos[body], force) + moment)
    xfrc[g["trunk"], :3] += drag
    return drag, xfrc


def aero(
    mj, d, morph, state, dt, rho=1.225, wind=(0.0, 0.0, 0.0), n_sub=2, config=None, chord_legs=None
):
    """The unsteady model's forces on C MuJoCo data (after ``mj_forward``, or ``mj_kinematics``
    + ``mj_comPos`` + ``mj_comVel``) and its state one step of ``dt`` s on, float64.

    ``state``: (N, 9) in ``COLUMNS`` order (a record's ``aero_state``); ``wind``: the air's
    velocity (3,) everywhere, or (N + 1, 3) per strip's quarter-chord point and, last, at the
    trunk's mass centre (a record's ``air_velocity``). ``config``: an ``unsteady.Config`` whose
    switches and constants are used (default: every term on); without profile drag the trunk's
    parasite drag is off too (``vehicle.aero``'s inviscid model). ``chord_legs``: the horseshoes'
    legs run along each strip's chord to its trailing edge before turning into the trailing
    direction (``horseshoes``); off, straight along it; default ``CHORD_LEGS``.

    Of ``config`` (default ``default_config()``, the vehicle's) this reads the switches, c_d0,
    k, ``am_tau``, the stall and lag constants, ``wake`` (the lattice's trailing direction:
    "flight_path", the air relative to the trunk's mass centre; "mean_stream", the strips'
    area-weighted mean relative stream at their control points; either with a 1 cm/s weight of
    the mean -c_hat) and ``lattice_damping`` (lambda, 1/m: the circulations solve
    (A^T A + lambda^2 I) Gamma = A^T rhs; 0, A Gamma = rhs); the density is ``rho``.

    Returns a dict: ``force`` (N, 3) N per strip at ``point`` (N, 3) (quarter-chord midpoints),
    ``moment`` (N, 3) N m about it, the parts ``circulatory``, ``separated``, ``added_mass``,
    ``profile`` (N, 3); ``gamma``, ``alpha_eff``, ``f`` (N,); ``trunk_drag`` (3,) N; ``state``
    (N, 9) the new state; ``xfrc`` (nbody, 6) the wrenches about each body's ``xipos``.
    """
    cfg = default_config() if config is None else config
    g = strips(mj, d, morph, n_sub)
    N = len(g["chord"])
    X = np.asarray(state, float).reshape(N, 9)
    wind = np.asarray(wind, float)
    if wind.ndim == 1:
        w_strip = np.broadcast_to(wind, (N, 3))
        w_trunk = wind
    else:
        w_strip, w_trunk = wind[:N], wind[N]
    a, b, q, c_hat, chord = g["a"], g["b"], g["q"], g["c_hat"], g["chord"]
    span = b - a
    width = np.linalg.norm(span, axis=-1)
    area = chord * width
    cp = q - 0.5 * chord[:, None] * c_hat
    # Air relative to the strip: motion part (minus the point's velocity) and air part.
    vm_cp = -g["u_cp"]
    v_cp = vm_cp + w_strip
    v_mid = -g["u_mid"] + w_strip
    v_qc = -g["u_q"] + w_strip

    gam, w_q, u_c = _circulation(
        cfg, g, v_cp, vm_cp, w_strip, w_trunk, cp, area, span, width, chord_legs
    )
    gm, ga = gam[:, 0], gam[:, 1]

    # 2. Wagner (motion) and Kuessner (air) lags, in reduced time at |u_c|.
    speed = np.sqrt(u_c**2 + EPS_V**2)
    ds = 2.0 * speed * dt / (chord + EPS_C)
    gamma, wag, kue = _lags(cfg, X, gm, ga, ds)
    loads = _loads(cfg, X, g, gamma, w_q, v_qc, v_cp, v_mid, ds, dt, rho, area, span, width)
    force, moment, f, vn, dvn = (loads[k] for k in ("force", "moment", "f", "vn", "dvn"))

    drag, xfrc = _wrenches(mj, d, morph, cfg, g, w_trunk, force, moment, rho)
    body = g["body"]
    new = np.concatenate([wag, kue, np.stack([gm, ga, vn, dvn, f], axis=1)], axis=1)
    return {
        "force": force,
        "point": q,
        "moment": moment,
        "circulatory": loads["circulatory"],
        "separated": loads["separated"],
        "added_mass": loads["added_mass"],
        "profile": loads["profile"],
        "gamma": gamma,
        "gamma_qs": gm + ga,
        "alpha_eff": loads["alpha_eff"],
        "f": f,
        "cl": loads["cl"],
        "trunk_drag": drag,
        "state": new,
        "xfrc": xfrc,
        "body": body,
    }


# ---------------------------------------------------------------------------------------------
# Replay of a record
# ---------------------------------------------------------------------------------------------


def replay_forces(
    mj, morph, record, dt, rho=1.225, wind=(0.0, 0.0, 0.0), state_rtol=1e-4, **options
):
    """Recompute a record's xfrc_applied (T, nbody, 6) from its qpos, qvel, aero_state (and
    air_velocity if present, else ``wind``), float64, one ``aero`` per step.

    Also checks the state chain: the new state of step k against the record's aero_state of step
    k + 1. The error of each column is measured relative to that column's largest |value| in the
    record (at least 1e-6 in its units: a column that stays zero, the air part in still air, is
    compared absolutely); an AssertionError is raised when any exceeds ``state_rtol`` (None: no
    check; the float32 model's chain stays within 1e-5). ``options`` go to ``aero``
    (``config``, ``chord_legs``, ``n_sub``).

    Returns (xfrc (T, nbody, 6), info): info holds ``state`` (T, N, 9) the recomputed new states,
    ``state_err`` (T - 1, N, 9) their difference from the record's next state, ``state_scale``
    (9,) the columns' scales and ``state_rel`` (9,) the largest relative error per column.
    """
    qpos = np.asarray(record["qpos"], float)
    qvel = np.asarray(record["qvel"], float)
    S = np.asarray(record["aero_state"], float)
    air = record.get("air_velocity")
    T = len(qpos)
    d = mujoco.MjData(mj)
    xfrc = np.zeros((T, mj.nbody, 6))
    new = np.zeros_like(S)
    for k in range(T):
        d.qpos[:], d.qvel[:] = qpos[k], qvel[k]
        if "time" in record:
            d.time = float(record["time"][k])
        mujoco.mj_kinematics(mj, d)
        mujoco.mj_comPos(mj, d)
        mujoco.mj_comVel(mj, d)
        w = wind if air is None else np.asarray(air[k], float)
        out = aero(mj, d, morph, S[k], dt, rho, w, **options)
        xfrc[k] = out["xfrc"]
        new[k] = out["state"]
    err = new[:-1] - S[1:]
    scale = np.maximum(np.abs(S).max(axis=(0, 1)), 1e-6)
    rel = np.abs(err).max(axis=(0, 1)) / scale if T > 1 else np.zeros(9)
    if state_rtol is not None and np.any(rel > state_rtol):
        worst = {c: float(r) for c, r in zip(COLUMNS, rel)}
        raise AssertionError(f"replay: the state chain departs from the record: {worst}")
    return xfrc, {"state": new, "state_err": err, "state_scale": scale, "state_rel": rel}
