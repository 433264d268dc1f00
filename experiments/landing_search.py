"""Batched random search of the landing plan (``cosine.landing.LandingPlan``) over several start
cases at once (``mjx_bird.studies.landing_search``): every candidate plan is flown on every case
as one member of one vmapped MJX flight with contact, scored on the landing figures, and the next
round samples around the best so far with a smaller spread.

python experiments/landing_search.py --out runs/landing_search --rounds 8 --candidates 16

Writes ``rounds.json`` (every candidate's plan fields, per-case figures and cost) and prints the
best plan. The cost of a case is the largest of its figures over the goal's bounds (touchdown
error / 2 m, horizontal speed / 3 m/s, vertical speed / 1 m/s, roll at contact / 20 deg, final
roll / 20 deg), plus 1 if a wing touched; a case that never touched down or went below the ground
costs 10. A candidate's cost is its worst case plus the mean of its cases.
"""

import argparse
import functools
import json
import os

import numpy as np

from mjx_bird.cosine import landing as L
from mjx_bird.io import writers
from mjx_bird.physics import mjcf, model
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.studies import landing_search as LS

log = functools.partial(print, flush=True)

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
        choices=LS.COSTS,
        default="goal",
        help="bounds the figures are scored against: the goal's, the resolve's (5 m, "
        "4.5 m/s total, roll 20 deg), or the resolve's with the final attitude upright "
        "(|roll| < 45 deg, |pitch| < 60 deg at the end), or that and |roll| < 45 deg over the "
        "2 s before the contact (the resolve's whole rule, touchdown.landing_metrics); exact: "
        "that rule with every figure over its own resolve bound (roll at contact 45 deg: a "
        "case costs under 1 exactly where it meets the resolve)",
    )
    for flag, kw in LS.SETTING_OPTIONS:
        ap.add_argument(flag, **kw)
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
        default=list(LS.CASES),
        choices=list(LS.CASES),
        help="the still-air start cases flown (none: only the turbulence ones)",
    )
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    try:
        cruise, _, in_cruise = LS.cruise_setting(args.rough, args.rough_orbit)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    c = model.build(seagull_vehicle(), mjcf.Physics(contact=True, dynamics="mjx"))
    cases = {k: LS.CASES[k] for k in args.cases}
    turb_cases, airs = LS.turbulence_cases(
        c.bird, args.turbulence_seeds, args.onset == "start", json.loads(args.fix), log
    )
    cases.update(turb_cases)
    defaults = L.LandingPlan(target=np.zeros(3, np.float32))
    fixed = json.loads(args.fix)
    try:
        space = LS.search_space(fixed, json.loads(args.bounds))
    except ValueError as e:
        raise SystemExit(str(e)) from None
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

    best = LS.search(
        lambda plans: LS.evaluate(
            c.bird, c.mj, plans, fixed, args.cost, cases, airs, cruise, in_cruise
        ),
        best,
        space,
        write,
        rounds=args.rounds,
        candidates=args.candidates,
        spread=args.spread,
        seed=args.seed,
        log=log,
    )
    print(json.dumps({**fixed, **best}, indent=1))
