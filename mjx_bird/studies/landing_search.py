"""Batched random search of the landing plan (``cosine.landing.LandingPlan``) over several start
cases at once: every candidate plan is flown on every case as one member of one vmapped MJX
flight with contact (``runs.landing.fly_landings``), scored on the landing figures of
``runs.touchdown.landing_metrics``, and the next round samples around the best so far with a
smaller spread (``search``; ``experiments/landing_search.py`` runs it).

The cost of a case (``case_cost``) is the largest of its figures over the chosen bounds (the
goal's: touchdown error / 2 m, horizontal speed / 3 m/s, vertical speed / 1 m/s, roll at contact
/ 20 deg, final roll / 20 deg, plus 1 if a wing touched); a case that never touched down or went
below the ground costs 10. A candidate's cost is its worst case plus the mean of its cases
(``score``). The flare's own search from branch states reuses ``score`` and ``search``
(``studies.flare_search``).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np

from mjx_bird.cosine import landing as L
from mjx_bird.physics import wind
from mjx_bird.runs import landing
from mjx_bird.runs.touchdown import GOAL, RESOLVE, landing_metrics

#: name -> (target (x, y, z) m, cruise altitude m): the ground-target start cases
CASES = landing.START_CASES
#: Searched plan fields: (low, high) bounds; the spread of a round is a fraction of the range.
SPACE = {
    "lead": (0.0, 15.0),
    "flare_height": (1.0, 5.0),
    "ground_height": (0.05, 0.6),
    "v_approach": (5.0, 7.5),
    "theta_approach": (-0.15, 0.15),
    "k_zt_approach": (0.0, 0.2),
    "k_z_approach": (0.0, 0.15),
    "k_v_approach": (0.0, 0.4),
    "delta_min_approach": (0.0, 0.4),
    "delta_flare": (0.0, 0.3),
    "theta_flare": (0.1, 0.9),
    "tau_flare": (0.05, 1.0),
    "hold_height": (0.1, 1.5),
    "k_zt_flare": (0.0, 3.0),
    "dihedral_ground": (0.0, 0.8),
    "roll_flare": (-1.0, 1.0),
    "climb_rate": (0.2, 1.5),
    "climb_after": (2.0, 10.0),
    "level_run": (0.0, 60.0),
    "heading_approach": (0.2, 1.5),
    "k_vt_approach": (0.0, 0.4),
    "floor_height": (0.0, 3.0),
    "flare_to_go": (0.0, 25.0),
}
#: The bounds a case's figures are scored against (``case_cost``).
COSTS = ("goal", "resolve", "upright", "rule", "exact")

#: The rough-air setting's options and the turbulence's onset, as (flag, ``add_argument``
#: keywords): shared by the landing experiments (``cruise_setting`` reads them).
SETTING_OPTIONS = (
    (
        "--rough",
        dict(
            action="store_true",
            help="cruise and orbit at the vehicle's rough-air setting (presets.rough_air: 2 Hz "
            "and its gains), the straight approach on at the calm-air one (default: all calm)",
        ),
    ),
    (
        "--rough-orbit",
        dict(
            action="store_true",
            help="the orbit alone at the rough-air setting: the cruise, and the straight "
            "approach on, at the calm-air one",
        ),
    ),
    (
        "--onset",
        dict(
            choices=("release", "start"),
            default="release",
            help="when the turbulence begins: 6 s after the release, as the robustness report's "
            "(release); or where the landing starts, 100 m before the target, at the time the "
            "still-air flight gets there (start: the start is the still-air level cruise); "
            "ramped in over 4 s",
        ),
    ),
)


def cruise_setting(rough: bool, rough_orbit: bool):
    """(cruise, orbit_in_cruise, in_cruise) of ``landing.fly_landing`` for the rough-air options
    (``SETTING_OPTIONS``); ValueError if both are given."""
    if rough and rough_orbit:
        raise ValueError("--rough and --rough-orbit: give one")
    either = rough or rough_orbit
    return (landing.rough_cruise() if either else None), either, not rough_orbit


def case_cost(m: dict, failed: bool, bounds: str = "goal") -> float:
    """The cost of one case's figures ``m`` (``landing_metrics``') against ``bounds`` (``COSTS``):
    under 1 where every figure is within its bound; 10 if the case failed or never touched."""
    if failed or not m.get("touched_down"):
        return 10.0
    if bounds == "exact":  # every term of landing_metrics' resolve over its own bound: < 1 iff met
        r = RESOLVE
        return float(
            max(
                m["touchdown_error_m"] / r["error_m"],
                m["speed_m_s"] / r["speed_m_s"],
                abs(m["roll_deg"]) / r["roll_deg"],
                m["max_roll_before_deg"] / r["roll_deg"],
                abs(m["final_roll_deg"]) / r["roll_deg"],
                abs(m["final_pitch_deg"]) / r["pitch_deg"],
            )
        )
    if bounds in ("resolve", "upright", "rule"):  # within 5 m, at most 4.5 m/s, |roll| < 20 deg
        terms = [
            m["touchdown_error_m"] / RESOLVE["error_m"],
            m["speed_m_s"] / RESOLVE["speed_m_s"],
            abs(m["roll_deg"]) / GOAL["roll_deg"],
        ]
        if bounds in ("upright", "rule"):  # and still upright at the end (RESOLVE)
            terms += [
                abs(m["final_roll_deg"]) / RESOLVE["roll_deg"],
                abs(m["final_pitch_deg"]) / RESOLVE["pitch_deg"],
            ]
        if bounds == "rule":  # and in the 2 s before the contact (the resolve's whole rule)
            terms.append(m["max_roll_before_deg"] / RESOLVE["roll_deg"])
        return float(max(terms))
    c = max(
        m["touchdown_error_m"] / GOAL["error_m"],
        m["v_horizontal_m_s"] / GOAL["v_horizontal_m_s"],
        abs(m["v_vertical_m_s"]) / GOAL["v_vertical_m_s"],
        abs(m["roll_deg"]) / GOAL["roll_deg"],
        abs(m["final_roll_deg"]) / GOAL["roll_deg"],
    )
    return float(c + (1.0 if m["wing_contact"] else 0.0))


def evaluate(
    bird,
    mj,
    plans: list[dict],
    fixed: dict,
    bounds: str = "goal",
    cases=None,
    airs=None,
    cruise=None,
    in_cruise: bool = True,
) -> list[dict]:
    """Fly every plan on every case (one batched flight); per plan its cases' figures and cost.
    ``cases`` (default ``CASES``): name -> (target, cruise altitude); ``airs``: name ->
    ``wind.AirSpec`` of the cases flown in moving air (the others in still air); ``cruise``:
    ``landing.fly_landing``'s (the orbit at that setting, and with ``in_cruise`` the cruise)."""
    cases = CASES if cases is None else cases
    members, keys = [], []
    for i, p in enumerate(plans):
        for name, (target, cruise_z) in cases.items():
            members.append(
                L.LandingPlan(
                    target=np.asarray(target, np.float32),
                    cruise_z=cruise_z,
                    release_z=bird.morph.perch_height,
                    **{**fixed, **p},
                )
            )
            keys.append((i, name))
    air_list = None
    if airs:
        still = wind.AirSpec()
        air_list = [airs.get(name, still) for _, name in keys]
    rec, fail, _ = landing.fly_landings(
        bird,
        landing.stack_plans(members),
        airs=air_list,
        cruise=cruise,
        orbit_in_cruise=cruise is not None,
        in_cruise=in_cruise,
    )
    record = lambda j: {k: v[j] for k, v in rec.items()}  # noqa: E731
    return score(bird, mj, plans, keys, record, fail, bounds, cases)


def score(bird, mj, plans, keys, record, fail, bounds: str, cases=None) -> list[dict]:
    """Per plan its cases' figures and costs and its cost (the worst case's plus the mean):
    member j of the flight is case ``keys[j]`` = (plan index, case name) of ``cases`` (default
    ``CASES``), ``record(j)`` its records and ``fail[j]`` its failure code."""
    cases = CASES if cases is None else cases
    weight = float(np.sum(mj.body_mass)) * bird.physics.gravity
    out = [{"plan": p, "cases": {}} for p in plans]
    for j, (i, name) in enumerate(keys):
        failed = int(fail[j]) != 0
        target = cases[name][0]
        m = {} if failed else landing_metrics(mj, record(j), target, bird.dt, weight)
        m = {k: v for k, v in m.items() if not isinstance(v, list)}
        m["failed"] = failed
        m["cost"] = case_cost(m, failed, bounds)
        out[i]["cases"][name] = m
    for o in out:
        costs = [c["cost"] for c in o["cases"].values()]
        o["cost"] = float(max(costs) + np.mean(costs))
    return out


def turbulence_cases(bird, seeds, at_start: bool, plan_overrides: dict | None = None, log=None):
    """The ground case in light Dryden turbulence at each seed: (cases, airs), name -> (target,
    cruise altitude) and name -> ``wind.AirSpec``; the turbulence begins 6 s after the release,
    or with ``at_start`` where the still-air flight under ``landing.PLAN`` with
    ``plan_overrides`` reaches the landing's start (``landing.start_time``; told to ``log``)."""
    target, cruise_z = CASES["ground"]
    onset = None
    if seeds and at_start:
        onset = landing.start_time(bird, target, cruise_z, plan_overrides)
        if log:
            log(f"turbulence from t = {onset:.3f} s, the still-air start")
    names = [f"ground_light_s{seed}" for seed in seeds]
    cases = {name: (target, cruise_z) for name in names}
    airs = {n: landing.turbulence("light", s, cruise_z, onset) for n, s in zip(names, seeds)}
    return cases, airs


def search_space(fixed: dict, bounds: dict, space: dict | None = None) -> dict:
    """``space`` (default ``SPACE``) with ``bounds`` (field -> (low, high)) over it, less the
    ``fixed`` fields; ValueError naming any bound that is not a plan field."""
    bounds = {k: tuple(v) for k, v in bounds.items()}
    unknown = sorted(set(bounds) - {f.name for f in dataclasses.fields(L.LandingPlan)})
    if unknown:
        raise ValueError(f"--bounds: not plan fields: {', '.join(unknown)}")
    return {
        k: v for k, v in {**(SPACE if space is None else space), **bounds}.items() if k not in fixed
    }


def sample(rng, best: dict, spread: float, space: dict) -> dict:
    """A candidate about ``best``: each field moved by ``spread`` x its range x a normal draw,
    clipped to its bounds."""
    p = {}
    for k, (lo, hi) in space.items():
        p[k] = float(np.clip(best[k] + spread * (hi - lo) * rng.normal(), lo, hi))
    return p


def _round_line(r: int, rows: list[dict], best_row: dict, seconds: float) -> str:
    """The line a round prints: the best cost, how many candidates resolve on every case, and
    the best row's figures per case."""
    summary = {
        n: f"{m.get('touchdown_error_m', float('nan')):.2f} m, "
        f"{m.get('speed_m_s', float('nan')):.2f} m/s, roll {m.get('roll_deg', float('nan')):.1f}"
        f"{' R' if m.get('resolve') else ''}"
        for n, m in best_row["cases"].items()
    }
    n_res = sum(all(m.get("resolve") for m in row["cases"].values()) for row in rows)
    return (
        f"round {r}: best cost {best_row['cost']:.3f}, {n_res} of {len(rows)} resolve on "
        f"every case ({seconds:.0f} s) {summary}"
    )


def search(
    evaluate: Callable[[list[dict]], list[dict]],
    best: dict,
    space: dict,
    write: Callable[[list, dict], None],
    *,
    rounds: int,
    candidates: int,
    spread: float,
    seed: int,
    log: Callable[[str], None] | None = None,
) -> dict:
    """The rounds of the search: each flies the best plan so far and ``candidates`` - 1 samples
    around it (``evaluate(plans) -> rows``, each row a plan, its cases' figures and its cost),
    with a spread ``spread`` x 0.7 per round; after each round tells ``log`` the best and calls
    ``write(history, best_row)``. Returns the best plan's fields."""
    rng = np.random.default_rng(seed)
    history, best_row = [], None
    t0 = time.time()
    for r in range(rounds):
        sd = spread * 0.7**r
        plans = [best] + [sample(rng, best, sd, space) for _ in range(candidates - 1)]
        rows = evaluate(plans)
        for row in rows:
            row["round"] = r
        history += rows
        top = min(rows, key=lambda row: row["cost"])
        if best_row is None or top["cost"] < best_row["cost"]:
            best_row, best = top, top["plan"]
        if log:
            log(_round_line(r, rows, best_row, time.time() - t0))
        write(history, best_row)
    return best
