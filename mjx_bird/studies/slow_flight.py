"""The slowest level flight of each gait family, by a batched search over its parameters
(``experiments/slow_flight.py`` runs it).

Every round flies one vmapped population of free flights from the perch (``envelope.
fly_population``, the gait from the release on) and scores each member by the speed it holds
(``score``, ``cost``): a member holds level flight if it flies the whole flight, stays in the perch
band after the settling time, and its last two windows of wingbeats agree (climb rates within
0.05 m/s of each other and of 0, speeds within 3 %). The next round samples around the best
members so far, in the unit box of the family's parameters, with a spread 0.6 times the last
(``search``); ``verify`` flies the best distinct members again, alone and for longer.

Families (all with the same guidance gains searched: v_ref, theta_trim, delta_min, k_psi):

- ``continuous``: the paper's continuous gait (bounds = the joint limits, Eqs. 4-5 as printed);
- ``continuous_twists``: the same with the arm and forearm twists' bounds searched too;
- ``vortex_ring``: the vortex-ring gait (elbow and wrist on Eq. 5, extended in the down-stroke,
  flexed in the up-stroke) with its twists, its fold and the fold's saturation searched.
"""

from __future__ import annotations

import math
import time
from typing import Callable

import jax
import numpy as np

from mjx_bird.cosine import gaits
from mjx_bird.cosine import guidance as G
from mjx_bird.physics import sim
from mjx_bird.studies import envelope

DEG = math.pi / 180.0

#: name -> (low, high) of each searched parameter; gains in SI (rad), gait bounds in degrees.
GAINS = {
    "v_ref": (2.0, 5.0),
    "theta_trim": (-2.0 * DEG, 10.0 * DEG),
    "delta_min": (0.03, 0.35),
    "k_psi": (0.1, 0.5),
}
TWISTS = {
    "arm_twist_hi": (0.0, 20.0),
    "arm_twist_lo": (-30.0, 0.0),
    "forearm_twist_hi": (0.0, 15.0),
    "forearm_twist_lo": (-15.0, 0.0),
}
FOLD = {
    "elbow_fold": (0.0, 10.0),
    "wrist_fold": (0.0, 55.0),
    "fold_sat": (0.1, 1.0),
}
FAMILIES = {
    "continuous": GAINS,
    "continuous_twists": {**GAINS, **TWISTS},
    "vortex_ring": {**GAINS, **TWISTS, **FOLD},
}


def decode(
    family: str,
    u: np.ndarray,
    trim_max_deg: float = 10.0,
    v_ref_max: float | None = None,
    trim_min_deg: float | None = None,
    v_ref_min: float | None = None,
) -> dict:
    """Parameters of a point u of the unit box (the pitch trim from ``trim_min_deg`` to
    ``trim_max_deg``, the speed reference from ``v_ref_min`` to ``v_ref_max`` m/s; a bound not
    given is ``GAINS``')."""
    trim_lo = GAINS["theta_trim"][0] if trim_min_deg is None else trim_min_deg * DEG
    v_lo, v_hi = GAINS["v_ref"]
    box = {**FAMILIES[family], "theta_trim": (trim_lo, trim_max_deg * DEG)}
    box["v_ref"] = (
        v_lo if v_ref_min is None else v_ref_min,
        v_hi if v_ref_max is None else v_ref_max,
    )
    for k, (lo, hi) in box.items():
        if not lo < hi:
            scale, unit = (1.0 / DEG, " deg") if k == "theta_trim" else (1.0, "")
            raise ValueError(
                f"{k}: the lower bound {lo * scale:g}{unit} must be below the upper "
                f"{hi * scale:g}{unit}"
            )
    return {k: float(lo + ui * (hi - lo)) for (k, (lo, hi)), ui in zip(box.items(), u)}


def gait_of(bird, family: str, p: dict) -> gaits.Gait:
    """The gait a member flies."""
    if family == "continuous":
        return gaits.continuous(bird)
    g = gaits.continuous(bird)
    lo, hi = np.array(g.u_min), np.array(g.u_max)
    sin, sat = np.array(g.sin), np.array(g.delta_sat)
    if family == "vortex_ring":
        wing = dict(gaits.VORTEX_RING_WING)
        wing["arm_twist"] = (p["arm_twist_hi"], p["arm_twist_lo"], "cos", 1.0)
        wing["forearm_twist"] = (p["forearm_twist_hi"], p["forearm_twist_lo"], "cos", 1.0)
        wing["elbow_bend"] = (0.0, p["elbow_fold"], "cos", p["fold_sat"])
        wing["wrist_bend"] = (0.0, p["wrist_fold"], "cos", p["fold_sat"])
        return gaits.vortex_ring(bird, wing)
    # continuous_twists: the twists' bounds only (Eq. 5, as the continuous gait's)
    for side in (0, 6):
        hi[side + 2], lo[side + 2] = p["arm_twist_hi"] * DEG, p["arm_twist_lo"] * DEG
        hi[side + 4], lo[side + 4] = p["forearm_twist_hi"] * DEG, p["forearm_twist_lo"] * DEG
    return gaits.Gait(*(np.asarray(a, np.float32) for a in (hi, lo, sin, sat)))


def population(bird, family: str, params: list[dict], base: dict | None = None):
    """Per-member gains and gait switch (the member's gait from the release on). ``base``: the
    gains (name -> value) every member flies under its searched ones (default none: the paper
    model's defaults; a preset's on another model, ``presets.gain_fields``)."""
    rows = [{**(base or {}), **{k: p[k] for k in GAINS}} for p in params]
    gains = G.batched_gains(G.GuidanceGains, rows)
    cruise = gaits.continuous(bird)
    sws = [G.GaitSwitch(cruise, gait_of(bird, family, p), 5.5, 5.8, {}) for p in params]
    sw = jax.tree.map(lambda *x: np.stack([np.asarray(a, np.float32) for a in x]), *sws)
    return gains, sw


def score(bird, flown: dict, cfg: envelope.EnvelopeConfig):
    """Per member: dict of speed over the last window of ``cfg.measure_wingbeats`` wingbeats,
    the two last windows' climb rates and speeds, and whether it holds level flight (in
    ``cfg.band_m`` about the perch after ``cfg.settle_s``, the windows steady)."""
    com, t = flown["com"], flown["time"]
    window, band = cfg.measure_wingbeats, cfg.band_m
    n_w = int(round(window * 360 * bird.physics.steps_per_degree))
    dt = window / bird.physics.flap_frequency_hz
    z0 = bird.morph.perch_height
    out = []
    for i in range(com.shape[0]):
        row = {"fail": int(flown["fail"][i])}
        if row["fail"] != sim.OK:
            row["fail_time_s"] = float(flown["fail_time"][i])
            row["holds"] = False
            out.append(row)
            continue
        c = com[i]
        a, b, e = c[-2 * n_w - 1], c[-n_w - 1], c[-1]
        v1 = float(np.linalg.norm((b - a)[:2]) / dt)
        v2 = float(np.linalg.norm((e - b)[:2]) / dt)
        vz1, vz2 = float((b - a)[2] / dt), float((e - b)[2] / dt)
        z = c[t >= cfg.settle_s, 2]
        band_ok = bool(z0 + band[0] < z.min() and z.max() < z0 + band[1])
        steady = abs(v2 - v1) < 0.03 * v2 and abs(vz1) < 0.05 and abs(vz2) < 0.05
        row.update(
            speed_m_s=v2,
            speed_prev_m_s=v1,
            climb_m_s=vz2,
            climb_prev_m_s=vz1,
            z_min_m=float(z.min()),
            z_max_m=float(z.max()),
            holds=bool(band_ok and steady),
        )
        out.append(row)
    return out


def cost(row: dict) -> float:
    """Speed held (m/s); a member that does not hold level flight scores 100 + how badly."""
    if row["holds"]:
        return row["speed_m_s"]
    if row["fail"] != sim.OK:
        return 200.0 - row["fail_time_s"]
    return 100.0 + abs(row["climb_m_s"]) + abs(row["speed_m_s"] - row["speed_prev_m_s"])


def _round_members(
    rng, history: list, members: int, d: int, elite: int, spread: float, first: bool
):
    """The unit-box points of a round: uniform in the first, else about the ``elite`` best so far
    (those flown again first: the same result)."""
    if first:
        return rng.uniform(size=(members, d))
    done = sorted(history, key=lambda h: h["cost"])[:elite]
    centres = np.array([h["u"] for h in done])
    pick = rng.integers(0, len(centres), size=members)
    u = np.clip(centres[pick] + spread * rng.normal(size=(members, d)), 0.0, 1.0)
    u[: len(centres)] = centres[:members]  # the elite flown again: same result
    return u


def search(
    bird,
    family: str,
    cfg: envelope.EnvelopeConfig,
    *,
    rounds: int,
    seed: int,
    elite: int,
    spread: float,
    trim_max: float,
    on_round: Callable[[list, dict], None] | None = None,
    log: Callable[[str], None] | None = None,
    base: dict | None = None,
    v_ref_max: float | None = None,
    trim_min: float | None = None,
    v_ref_min: float | None = None,
) -> tuple[list, dict]:
    """The rounds of the search, ``len(cfg.speeds)`` members each: returns (history, best), every
    member's row (round, unit-box point, parameters, ``score``'s figures, ``cost``) and the best;
    after each round tells ``log`` and calls ``on_round(history, best)``. ``base``: the gains
    under the searched ones (``population``); ``trim_max``, ``trim_min`` (deg), ``v_ref_min``
    and ``v_ref_max``: the box (``decode``)."""
    members = len(cfg.speeds)
    rng = np.random.default_rng(seed)
    d = len(FAMILIES[family])
    history, best = [], None
    for r in range(rounds):
        t0 = time.time()
        u = _round_members(rng, history, members, d, elite, spread, r == 0)
        if r > 0:
            spread *= 0.6
        params = [decode(family, ui, trim_max, v_ref_max, trim_min, v_ref_min) for ui in u]
        gains, sw = population(bird, family, params, base)
        flown = envelope.fly_population(bird, cfg, gains, sw, gait=1.0, per_member=True)
        rows = score(bird, flown, cfg)
        for ui, pp, row in zip(u, params, rows):
            history.append({"round": r, "u": ui.tolist(), "params": pp, **row, "cost": cost(row)})
        best = min(history, key=lambda h: h["cost"])
        held = sum(row["holds"] for row in rows)
        if log:
            log(
                f"round {r}: {held}/{members} hold level flight; best so far "
                f"{best['cost']:.3f} ({time.time() - t0:.0f} s)"
            )
        if on_round:
            on_round(history, best)
    return history, best


def verify(
    bird, family: str, history: list, n: int, seconds: float, window: int, log=None, base=None
):
    """The ``n`` best distinct members that held, each flown alone (a population of one: another
    program, which rounds differently) for ``seconds``: a member that holds here holds its speed.
    Returns per member its parameters, its search row and its ``score`` alone."""
    one = envelope.EnvelopeConfig(speeds=(0.0,), seconds=seconds, measure_wingbeats=window)
    seen, top = set(), []
    for h in sorted(history, key=lambda h: h["cost"]):
        key = tuple(round(x, 9) for x in h["u"])
        if h["holds"] and key not in seen:
            seen.add(key)
            top.append(h)
        if len(top) == n:
            break
    verified = []
    for h in top:
        gains, sw = population(bird, family, [h["params"]], base)
        flown = envelope.fly_population(bird, one, gains, sw, gait=1.0, per_member=True)
        row = score(bird, flown, one)[0]
        verified.append({"params": h["params"], "search": h, "alone": row})
        if log:
            log(f"alone, {seconds:.0f} s: {h['cost']:.3f} -> {row}")
    return verified
