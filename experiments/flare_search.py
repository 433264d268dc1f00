"""Batched random search of the flare (the plan fields that act only from the flare on) from
simulated states just before it: each start case is flown once under the base plan to a branch
point on its straight approach, 6 m further out than the largest ``flare_to_go`` searched (so no
candidate's flare has begun); every round then flies every candidate's flare on every case from
those states, as members of one vmapped MJX flight with contact, for ``--after-s`` seconds, and
the next round samples around the best so far with a smaller spread (``landing_search.search``,
scored by ``landing_search.score``).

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
import json
import os
import time

import jax
import numpy as np
from landing_search import score, search, turbulence_cases

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import landing as L
from mjx_bird.io import writers
from mjx_bird.physics import mjcf, model, pytree, sim, wind
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.runs import landing

#: The flare's plan fields and their search bounds (none acts before the flare; with a floor the
#: flare starts ``flare_to_go`` m before the target, so the branch must come before the largest).
SPACE = {
    "flare_to_go": (0.0, 14.0),
    "theta_flare": (0.0, 1.2),
    "tau_flare": (0.03, 0.6),
    "delta_flare": (0.0, 0.3),
    "hold_height": (0.0, 2.5),
    "k_zt_flare": (0.0, 4.0),
    "dihedral_ground": (-0.3, 0.8),
    "roll_flare": (-1.0, 1.0),
    "ground_height": (0.02, 0.6),
    "dihedral_touch": (-0.8, 0.3),
}
CHUNK_S = 0.5


def branch(bird, plan, branch_m, step, air=None):
    """Fly one member under ``plan`` (in the ``wind.AirSpec`` ``air``, None: still air) until it
    is ``branch_m`` m to go on its straight approach (``L.to_go``; no longer on the orbit);
    returns (state, cstate, records so far, the steps left of the whole flight)."""
    n_total = int(round(landing.flight_seconds(np.asarray(plan.target), plan=plan) / bird.dt))
    state = pytree.broadcast(sim.init(bird), 1)
    cstate = jax.vmap(L.init_state)(landing.jax_plan(landing.stack_plans([plan])))
    air = None if air is None else wind.population([air])
    out, done = [], 0
    while True:
        state, cstate, recs = step(bird, state, cstate, air)
        out.append({k: np.asarray(v) for k, v in recs.items()})
        done += int(round(CHUNK_S / bird.dt))
        lst = cstate[1]
        phase = int(np.asarray(lst.phase)[0])
        if int(np.asarray(state.fail)[0]) != sim.OK or done >= n_total:
            raise SystemExit("the base flight failed or ended before its branch point")
        if phase >= L.FLARE:
            raise SystemExit("the base flight began its flare before the branch point")
        on_course = phase == L.APPROACH and float(np.asarray(lst.orbit)[0]) == 0.0
        com = np.asarray(state.data.subtree_com)[0, bird.trunk_id]
        s = float(L.to_go(plan, jax.tree.map(lambda v: np.asarray(v)[0], lst), com))
        if on_course and s <= branch_m:
            break
    if s <= SPACE["flare_to_go"][1]:
        raise SystemExit(f"the branch is {s:.1f} m to go: within the searched flare_to_go")
    recs = {k: np.concatenate([o[k] for o in out], axis=1) for k in out[0]}
    return state, cstate, recs, n_total - done


def evaluate(bird, mj, starts, plans, candidates, bounds, after_s, airs=None, setting=()):
    """Fly every candidate's flare on every case from its branch state (one batched flight);
    ``airs``: case name -> ``wind.AirSpec`` of the cases in moving air; ``setting``: the
    rough-air setting's arguments of ``landing._landings_chunk`` after the gains."""
    states, cstates, keys = [], [], []
    for i, cand in enumerate(candidates):
        for name, (state, cstate, _, _) in starts.items():
            new = plans[name].replace(**{k: np.float32(v) for k, v in cand.items()})
            p = landing.jax_plan(landing.stack_plans([new]))
            states.append(state)
            cstates.append((cstate[0], cstate[1], p))
            keys.append((i, name))
    cat = lambda *x: np.concatenate([np.asarray(v) for v in x])  # noqa: E731
    state = jax.tree.map(cat, *states)
    cstate = jax.tree.map(cat, *cstates)
    n_left = min(max(s[3] for s in starts.values()), int(round(after_s / bird.dt)))
    n_chunk = int(round(CHUNK_S / bird.dt))
    gains = G.GuidanceGains()
    air = None
    if airs:
        air = wind.population([airs.get(name, wind.AirSpec()) for _, name in keys])

    def run(take, state, cstate):
        return landing._landings_chunk(take, gains, *setting)(bird, state, cstate, air)

    rec, state, _ = sim.population_chunks(run, state, cstate, n_left, n_chunk, landing.KEEP)

    def record(j):
        _, name = keys[j]
        pre = starts[name][2]
        n_case = pre["time"].shape[1] + min(starts[name][3], n_left)
        return {k: np.concatenate([pre[k][0], rec[k][j]])[:n_case] for k in rec}

    cases = {name: (plans[name].target, plans[name].cruise_z) for name in starts}
    return score(bird, mj, candidates, keys, record, np.asarray(state.fail), bounds, cases)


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
    ap.add_argument(
        "--cost", choices=("goal", "resolve", "upright", "rule", "exact"), default="exact"
    )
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
    branch_m = SPACE["flare_to_go"][1] + 6.0
    setting = (landing.rough_cruise(), True, False) if args.rough_orbit else ()
    step = landing._landings_chunk(int(round(CHUNK_S / bird.dt)), G.GuidanceGains(), *setting)
    plans, starts = {}, {}
    cases = {name: landing.START_CASES[name] for name in args.cases}
    turb_cases, airs = turbulence_cases(bird, args.turbulence_seeds, True, base)
    cases.update(turb_cases)
    t0 = time.time()
    for name, (target, cruise_z) in cases.items():
        plans[name] = L.LandingPlan(
            target=np.asarray(target, np.float32),
            cruise_z=cruise_z,
            release_z=bird.morph.perch_height,
            **base,
        )
        try:
            starts[name] = branch(bird, plans[name], branch_m, step, airs.get(name))
        except SystemExit as e:
            if name not in airs:
                raise
            print(f"{name}: {e}; not searched", flush=True)
            continue
        t_b = float(np.asarray(starts[name][0].data.time)[0])
        print(f"{name}: branch at t = {t_b:.2f} s ({time.time() - t0:.0f} s)", flush=True)
    best = {k: float(getattr(plans[next(iter(cases))], k)) for k in SPACE}
    best.update(json.loads(args.start))

    def write(history, best_row):
        writers.write_json(
            os.path.join(args.out, "rounds.json"),
            {
                "base": base,
                "cases": cases,
                "turbulence_seeds": args.turbulence_seeds,
                "rough_orbit": args.rough_orbit,
                "branch_m": branch_m,
                "space": SPACE,
                "cost": args.cost,
                "rounds": history,
                "best": best_row,
            },
        )

    def fly(cands):
        return evaluate(bird, c.mj, starts, plans, cands, args.cost, args.after_s, airs, setting)

    best = search(fly, best, SPACE, args, write)
    print(json.dumps({**base, **best}, indent=1))
