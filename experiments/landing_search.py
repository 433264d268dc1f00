"""Batched random search of the landing plan (``cosine.landing.LandingPlan``) over several start
cases at once: every candidate plan is flown on every case as one member of one vmapped MJX
flight with contact (``landing.fly_landings``), scored on the landing figures of
``landing.landing_metrics``, and the next round samples around the best so far with a smaller
spread.

python experiments/landing_search.py --out runs/landing_search --rounds 8 --candidates 16

Writes ``rounds.json`` (every candidate's plan fields, per-case figures and cost) and prints the
best plan. The cost of a case is the largest of its figures over the goal's bounds (touchdown
error / 2 m, horizontal speed / 3 m/s, vertical speed / 1 m/s, roll at contact / 20 deg, final
roll / 20 deg), plus 1 if a wing touched; a case that never touched down or went below the ground
costs 10. A candidate's cost is its worst case plus the mean of its cases.
"""

import argparse
import dataclasses
import json
import os
import time

import numpy as np

from mjx_bird.cosine import landing as L
from mjx_bird.io import writers
from mjx_bird.physics import mjcf, model, wind
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.runs import landing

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


def case_cost(m: dict, failed: bool, bounds: str = "goal") -> float:
    if failed or not m.get("touched_down"):
        return 10.0
    if bounds == "exact":  # every term of landing_metrics' resolve over its own bound: < 1 iff met
        r = landing.RESOLVE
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
            m["touchdown_error_m"] / landing.RESOLVE["error_m"],
            m["speed_m_s"] / landing.RESOLVE["speed_m_s"],
            abs(m["roll_deg"]) / landing.GOAL["roll_deg"],
        ]
        if bounds in ("upright", "rule"):  # and still upright at the end (landing.RESOLVE)
            terms += [
                abs(m["final_roll_deg"]) / landing.RESOLVE["roll_deg"],
                abs(m["final_pitch_deg"]) / landing.RESOLVE["pitch_deg"],
            ]
        if bounds == "rule":  # and in the 2 s before the contact (the resolve's whole rule)
            terms.append(m["max_roll_before_deg"] / landing.RESOLVE["roll_deg"])
        return float(max(terms))
    c = max(
        m["touchdown_error_m"] / landing.GOAL["error_m"],
        m["v_horizontal_m_s"] / landing.GOAL["v_horizontal_m_s"],
        abs(m["v_vertical_m_s"]) / landing.GOAL["v_vertical_m_s"],
        abs(m["roll_deg"]) / landing.GOAL["roll_deg"],
        abs(m["final_roll_deg"]) / landing.GOAL["roll_deg"],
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
        m = {} if failed else landing.landing_metrics(mj, record(j), target, bird.dt, weight)
        m = {k: v for k, v in m.items() if not isinstance(v, list)}
        m["failed"] = failed
        m["cost"] = case_cost(m, failed, bounds)
        out[i]["cases"][name] = m
    for o in out:
        costs = [c["cost"] for c in o["cases"].values()]
        o["cost"] = float(max(costs) + np.mean(costs))
    return out


def add_setting_options(ap) -> None:
    """The rough-air setting's options (``--rough``, ``--rough-orbit``) and the turbulence's
    onset (``--onset``), shared with ``landing.py``."""
    ap.add_argument(
        "--rough",
        action="store_true",
        help="cruise and orbit at the vehicle's rough-air setting (presets.rough_air: 2 Hz "
        "and its gains), the straight approach on at the calm-air one (default: all calm)",
    )
    ap.add_argument(
        "--rough-orbit",
        action="store_true",
        help="the orbit alone at the rough-air setting: the cruise, and the straight approach "
        "on, at the calm-air one",
    )
    ap.add_argument(
        "--onset",
        choices=("release", "start"),
        default="release",
        help="when the turbulence begins: 6 s after the release, as the robustness report's "
        "(release); or where the landing starts, 100 m before the target, at the time the "
        "still-air flight gets there (start: the start is the still-air level cruise); "
        "ramped in over 4 s",
    )


def setting(args):
    """(cruise, orbit_in_cruise, in_cruise) of ``landing.fly_landing`` from those options."""
    if args.rough and args.rough_orbit:
        raise SystemExit("--rough and --rough-orbit: give one")
    rough = args.rough or args.rough_orbit
    return (landing.rough_cruise() if rough else None), rough, not args.rough_orbit


def turbulence_cases(bird, seeds, at_start: bool, plan_overrides: dict | None = None):
    """The ground case in light Dryden turbulence at each seed: (cases, airs), name -> (target,
    cruise altitude) and name -> ``wind.AirSpec``; the turbulence begins 6 s after the release,
    or with ``at_start`` where the still-air flight under ``landing.PLAN`` with
    ``plan_overrides`` reaches the landing's start (``landing.start_time``)."""
    target, cruise_z = CASES["ground"]
    onset = None
    if seeds and at_start:
        onset = landing.start_time(bird, target, cruise_z, plan_overrides)
        print(f"turbulence from t = {onset:.3f} s, the still-air start", flush=True)
    names = [f"ground_light_s{seed}" for seed in seeds]
    cases = {name: (target, cruise_z) for name in names}
    airs = {n: landing.turbulence("light", s, cruise_z, onset) for n, s in zip(names, seeds)}
    return cases, airs


def sample(rng, best: dict, spread: float, space: dict) -> dict:
    p = {}
    for k, (lo, hi) in space.items():
        p[k] = float(np.clip(best[k] + spread * (hi - lo) * rng.normal(), lo, hi))
    return p


def search(evaluate, best: dict, space: dict, args, write) -> dict:
    """The rounds of the search: each flies the best plan so far and ``args.candidates`` - 1
    samples around it (``evaluate(plans) -> rows``, each row a plan, its cases' figures and its
    cost), with a spread ``args.spread`` x 0.7 per round; after each round prints the best and
    calls ``write(history, best_row)``. Returns the best plan's fields."""
    rng = np.random.default_rng(args.seed)
    history, best_row = [], None
    t0 = time.time()
    for r in range(args.rounds):
        spread = args.spread * 0.7**r
        plans = [best] + [sample(rng, best, spread, space) for _ in range(args.candidates - 1)]
        rows = evaluate(plans)
        for row in rows:
            row["round"] = r
        history += rows
        top = min(rows, key=lambda row: row["cost"])
        if best_row is None or top["cost"] < best_row["cost"]:
            best_row, best = top, top["plan"]
        summary = {
            n: f"{m.get('touchdown_error_m', float('nan')):.2f} m, "
            f"{m.get('speed_m_s', float('nan')):.2f} m/s, roll {m.get('roll_deg', float('nan')):.1f}"
            f"{' R' if m.get('resolve') else ''}"
            for n, m in best_row["cases"].items()
        }
        n_res = sum(all(m.get("resolve") for m in row["cases"].values()) for row in rows)
        print(
            f"round {r}: best cost {best_row['cost']:.3f}, {n_res} of {len(rows)} resolve on "
            f"every case ({time.time() - t0:.0f} s) {summary}",
            flush=True,
        )
        write(history, best_row)
    return best


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/landing_search")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--candidates", type=int, default=16)
    ap.add_argument("--spread", type=float, default=0.15, help="first round's spread (of range)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--start",
        default="{}",
        help="JSON of plan fields to start from instead of the defaults, e.g. "
        "'{\"delta_min_approach\": 0.15}' (the wings keep flapping, and the yaw loop its "
        "authority, on the glide slope)",
    )
    ap.add_argument(
        "--fix",
        default="{}",
        help="JSON of plan fields held at these values and not searched, e.g. "
        "'{\"floor_height\": 0.0}'",
    )
    ap.add_argument(
        "--bounds",
        default="{}",
        help="JSON of plan fields and their (low, high) search bounds, replacing or adding to "
        "the built-in ones, e.g. '{\"theta_approach\": [0.0, 0.6]}'",
    )
    ap.add_argument(
        "--cost",
        choices=("goal", "resolve", "upright", "rule", "exact"),
        default="goal",
        help="bounds the figures are scored against: the goal's, the resolve's (5 m, "
        "4.5 m/s total, roll 20 deg), or the resolve's with the final attitude upright "
        "(|roll| < 45 deg, |pitch| < 60 deg at the end), or that and |roll| < 45 deg over the "
        "2 s before the contact (the resolve's whole rule, landing.landing_metrics); exact: "
        "that rule with every figure over its own resolve bound (roll at contact 45 deg: a "
        "case costs under 1 exactly where it meets the resolve)",
    )
    add_setting_options(ap)
    ap.add_argument(
        "--turbulence-seeds",
        type=int,
        nargs="*",
        default=[],
        help="add the ground case in light Dryden turbulence at these seeds (as "
        "experiments/landing.py --turbulence light flies it)",
    )
    ap.add_argument(
        "--cases",
        nargs="*",
        default=list(CASES),
        choices=list(CASES),
        help="the still-air start cases flown (none: only the turbulence ones)",
    )
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    cruise, _, in_cruise = setting(args)
    c = model.build(seagull_vehicle(), mjcf.Physics(contact=True, dynamics="mjx"))
    cases = {k: CASES[k] for k in args.cases}
    turb_cases, airs = turbulence_cases(
        c.bird, args.turbulence_seeds, args.onset == "start", json.loads(args.fix)
    )
    cases.update(turb_cases)
    defaults = L.LandingPlan(target=np.zeros(3, np.float32))
    fixed = json.loads(args.fix)
    bounds = {k: tuple(v) for k, v in json.loads(args.bounds).items()}
    unknown = sorted(set(bounds) - {f.name for f in dataclasses.fields(L.LandingPlan)})
    if unknown:
        raise SystemExit(f"--bounds: not plan fields: {', '.join(unknown)}")
    space = {k: v for k, v in {**SPACE, **bounds}.items() if k not in fixed}
    best = {k: float(getattr(defaults, k)) for k in space}
    best.update({k: v for k, v in json.loads(args.start).items() if k in space})

    def write(history, best_row):
        writers.write_json(
            os.path.join(args.out, "rounds.json"),
            {
                "cases": cases,
                "turbulence_seeds": args.turbulence_seeds,
                "rough": args.rough,
                "rough_orbit": args.rough_orbit,
                "onset": args.onset,
                "space": space,
                "fixed": fixed,
                "cost": args.cost,
                "rounds": history,
                "best": best_row,
            },
        )

    best = search(
        lambda plans: evaluate(
            c.bird, c.mj, plans, fixed, args.cost, cases, airs, cruise, in_cruise
        ),
        best,
        space,
        args,
        write,
    )
    print(json.dumps({**fixed, **best}, indent=1))
