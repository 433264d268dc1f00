"""Batched random search of the flare (the plan fields that act only from the flare on) from
simulated states just before it: each start case is flown once under the base plan to a branch
point on its straight approach, 6 m further out than the largest ``flare_to_go`` searched (so no
candidate's flare has begun); every round then flies every candidate's flare on every case from
those states, as members of one vmapped MJX flight with contact, for ``--after-s`` seconds, and
the next round samples around the best so far with a smaller spread
(``mjx_bird.studies.flare_search``, scored and searched as ``mjx_bird.studies.landing_search``).

A member's flight is the one a full flight under the base plan with the candidate's flare fields
would fly (the branch state is the simulation's own, and the flare fields do not act before the
flare); as in ``landing_search.py``, a batched member is not bit for bit its single flight, so a
plan found here is confirmed by single flights (``landing.py``).

``--turbulence-seeds`` adds the ground case in light turbulence at those seeds, beginning where
the landing starts (``landing.start_time``), each member flying its own case's air; a seed whose
base flight is lost before the branch is left out of the search. ``--rough-orbit`` flies the orbit
at the rough-air setting.

python experiments/flare_search.py --plan "$(cat docs/results/landing/plan_orbit.json)" \
    --out runs/flare_search --rounds 8 --candidates 16 --cost exact
"""

import argparse
import functools
import json
import os

from mjx_bird.io import writers
from mjx_bird.physics import mjcf, model
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.runs import landing
from mjx_bird.studies import flare_search as FS
from mjx_bird.studies import landing_search as LS

log = functools.partial(print, flush=True)

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--plan", default="{}", help="JSON of the base plan's fields over the defaults")
    ap.add_argument("--out", default="runs/flare_search")
    ap.add_argument("--cases", nargs="*", default=list(landing.START_CASES))
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--candidates", type=int, default=16)
    ap.add_argument("--spread", type=float, default=0.15, help="first round's spread (of range)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--start", default="{}", help="JSON of flare fields to start from")
    ap.add_argument(
        "--after-s",
        type=float,
        default=12.0,
        help="seconds flown after the branch (the final attitude is the one at that time)",
    )
    ap.add_argument("--cost", choices=LS.COSTS, default="exact")
    ap.add_argument(
        "--turbulence-seeds",
        type=int,
        nargs="*",
        default=[],
        help="add the ground case in light Dryden turbulence at these seeds, from where the "
        "landing starts (the still-air flight's time 100 m before the target), ramped in over 4 s",
    )
    ap.add_argument(
        "--rough-orbit",
        action="store_true",
        help="the orbit at the vehicle's rough-air setting (presets.rough_air), the cruise and "
        "the straight approach on at the calm-air one",
    )
    args = ap.parse_args()
    unknown = sorted(set(args.cases) - set(landing.START_CASES))
    if unknown:
        raise SystemExit(f"--cases: unknown {unknown}; allowed {list(landing.START_CASES)}")
    os.makedirs(args.out, exist_ok=True)
    base = json.loads(args.plan)
    if float(base.get("floor_height", 0.0)) <= 0.0:
        raise SystemExit("--plan: the flare search needs a floor (floor_height > 0)")
    c = model.build(seagull_vehicle(), mjcf.Physics(contact=True, dynamics="mjx"))
    bird = c.bird
    setting = (landing.rough_cruise(), True, False) if args.rough_orbit else ()
    cases = {name: landing.START_CASES[name] for name in args.cases}
    turb_cases, airs = LS.turbulence_cases(bird, args.turbulence_seeds, True, base, log)
    cases.update(turb_cases)
    try:
        plans, starts = FS.branch_starts(bird, cases, base, airs, setting, log)
    except FS.BranchFailed as e:
        raise SystemExit(str(e)) from None
    best = {k: float(getattr(plans[next(iter(cases))], k)) for k in FS.SPACE}
    best.update(json.loads(args.start))

    def write(history, best_row):
        writers.write_json(
            os.path.join(args.out, "rounds.json"),
            {
                "base": base,
                "cases": cases,
                "turbulence_seeds": args.turbulence_seeds,
                "rough_orbit": args.rough_orbit,
                "branch_m": FS.branch_distance(),
                "space": FS.SPACE,
                "cost": args.cost,
                "rounds": history,
                "best": best_row,
            },
        )

    def fly(cands):
        return FS.evaluate(bird, c.mj, starts, plans, cands, args.cost, args.after_s, airs, setting)

    best = LS.search(
        fly,
        best,
        FS.SPACE,
        write,
        rounds=args.rounds,
        candidates=args.candidates,
        spread=args.spread,
        seed=args.seed,
        log=log,
    )
    print(json.dumps({**base, **best}, indent=1))
