"""Batched random search of the flare (the plan fields that act only from the flare on) from
simulated states just before it: each start case is flown once under the base plan to a branch
point on its straight approach, ``BRANCH_MARGIN_M`` further out than the largest ``flare_to_go``
searched (so no candidate's flare has begun; ``branch``, ``branch_starts``); every round then
flies every candidate's flare on every case from those states, as members of one vmapped MJX
flight with contact (``evaluate``), and the next round samples around the best so far with a
smaller spread (``studies.landing_search.search``, scored by ``studies.landing_search.score``).

A member's flight is the one a full flight under the base plan with the candidate's flare fields
would fly (the branch state is the simulation's own, and the flare fields do not act before the
flare); a batched member is not bit for bit its single flight, so a plan found here is confirmed
by single flights (``experiments/landing.py``). ``experiments/flare_search.py`` runs it.
"""

from __future__ import annotations

import time

import jax
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import landing as L
from mjx_bird.physics import pytree, sim, wind
from mjx_bird.runs import landing
from mjx_bird.studies.landing_search import score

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
#: s: the chunk of the branch flights and of the candidates' flights
CHUNK_S = 0.5
#: m: how much further out than the largest ``flare_to_go`` searched the branch point lies
BRANCH_MARGIN_M = 6.0


class BranchFailed(RuntimeError):
    """A base flight that cannot give a branch state (lost, ended, or in its flare too early)."""


def branch_distance() -> float:
    """m to go on the straight approach at the branch point."""
    return SPACE["flare_to_go"][1] + BRANCH_MARGIN_M


def chunk(bird, setting=()):
    """The compiled chunk of ``CHUNK_S`` every flight of the search flies (``setting``: the
    rough-air setting's arguments of ``landing.landings_chunk`` after the gains)."""
    return landing.landings_chunk(int(round(CHUNK_S / bird.dt)), G.GuidanceGains(), *setting)


def branch(bird, plan, branch_m, step, air=None):
    """Fly one member under ``plan`` (in the ``wind.AirSpec`` ``air``, None: still air) until it
    is ``branch_m`` m to go on its straight approach (``L.to_go``; no longer on the orbit);
    returns (state, cstate, records so far, the steps left of the whole flight).
    ``BranchFailed`` if it cannot."""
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
            raise BranchFailed("the base flight failed or ended before its branch point")
        if phase >= L.FLARE:
            raise BranchFailed("the base flight began its flare before the branch point")
        on_course = phase == L.APPROACH and float(np.asarray(lst.orbit)[0]) == 0.0
        com = np.asarray(state.data.subtree_com)[0, bird.trunk_id]
        s = float(L.to_go(plan, jax.tree.map(lambda v: np.asarray(v)[0], lst), com))
        if on_course and s <= branch_m:
            break
    if s <= SPACE["flare_to_go"][1]:
        raise BranchFailed(f"the branch is {s:.1f} m to go: within the searched flare_to_go")
    recs = {k: np.concatenate([o[k] for o in out], axis=1) for k in out[0]}
    return state, cstate, recs, n_total - done


def branch_starts(bird, cases: dict, base: dict, airs: dict, setting=(), log=None):
    """Every case's plan (``base`` over the defaults, to the case's target from its cruise
    altitude) and branch state (``branch``): (plans, starts), name -> ``L.LandingPlan`` and
    name -> ``branch``'s tuple. A case in moving air (in ``airs``) whose base flight gives no
    branch is left out of ``starts`` (told to ``log``); any other raises ``BranchFailed``."""
    step = chunk(bird, setting)
    branch_m = branch_distance()
    plans, starts = {}, {}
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
        except BranchFailed as e:
            if name not in airs:
                raise
            if log:
                log(f"{name}: {e}; not searched")
            continue
        t_b = float(np.asarray(starts[name][0].data.time)[0])
        if log:
            log(f"{name}: branch at t = {t_b:.2f} s ({time.time() - t0:.0f} s)")
    return plans, starts


def evaluate(bird, mj, starts, plans, candidates, bounds, after_s, airs=None, setting=()):
    """Fly every candidate's flare on every case from its branch state (one batched flight);
    ``airs``: case name -> ``wind.AirSpec`` of the cases in moving air; ``setting``: the
    rough-air setting's arguments of ``landing.landings_chunk`` after the gains."""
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
        return landing.landings_chunk(take, gains, *setting)(bird, state, cstate, air)

    rec, state, _ = sim.population_chunks(run, state, cstate, n_left, n_chunk, landing.KEEP)

    def record(j):
        _, name = keys[j]
        pre = starts[name][2]
        n_case = pre["time"].shape[1] + min(starts[name][3], n_left)
        return {k: np.concatenate([pre[k][0], rec[k][j]])[:n_case] for k in rec}

    cases = {name: (plans[name].target, plans[name].cruise_z) for name in starts}
    return score(bird, mj, candidates, keys, record, np.asarray(state.fail), bounds, cases)
