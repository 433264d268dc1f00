"""The slowest level flight of each gait family, by a batched search over its parameters.

python experiments/slow_flight.py --family vortex_ring --out runs/slow/vortex_ring

Every round flies one vmapped population of free flights from the perch (``envelope.
fly_population``, the gait from the release on) and scores each member by the speed it holds:
a member holds level flight if it flies the whole flight, stays in the perch band after 15 s,
and its last two windows of ``--window`` wingbeats agree (climb rates within 0.05 m/s of each
other and of 0, speeds within 3 %). The next round samples around the best members so far, in
the unit box of the family's parameters, with a spread 0.6 times the last
(``mjx_bird.studies.slow_flight``).

Families (all with the same guidance gains searched: v_ref, theta_trim, delta_min, k_psi):

- ``continuous``: the paper's continuous gait (bounds = the joint limits, Eqs. 4-5 as printed);
- ``continuous_twists``: the same with the arm and forearm twists' bounds searched too;
- ``vortex_ring``: the vortex-ring gait (elbow and wrist on Eq. 5, extended in the down-stroke,
  flexed in the up-stroke) with its twists, its fold and the fold's saturation searched.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os

from mjx_bird import presets
from mjx_bird.io import writers
from mjx_bird.physics import model
from mjx_bird.studies import envelope
from mjx_bird.studies import slow_flight as slow

log = functools.partial(print, flush=True)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", choices=tuple(slow.FAMILIES), required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--rounds", type=int, default=6)
    p.add_argument("--members", type=int, default=64)
    p.add_argument("--seconds", type=float, default=60.0)
    p.add_argument("--window", type=int, default=4, help="wingbeats per measured window")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--elite", type=int, default=8)
    p.add_argument("--spread", type=float, default=0.25)
    p.add_argument("--trim-max", type=float, default=10.0, help="largest pitch trim, deg")
    p.add_argument(
        "--trim-min",
        type=float,
        default=None,
        help=f"smallest pitch trim, deg (default {math.degrees(slow.GAINS['theta_trim'][0]):g})",
    )
    p.add_argument(
        "--v-ref-min",
        type=float,
        default=None,
        help=f"smallest speed reference searched, m/s (default {slow.GAINS['v_ref'][0]})",
    )
    p.add_argument("--verify", type=int, default=0, help="best members flown again, alone")
    p.add_argument("--verify-seconds", type=float, default=120.0)
    p.add_argument("--aero", choices=list(model.AERO_MODELS), default="paper")
    p.add_argument(
        "--v-ref-max",
        type=float,
        default=None,
        help=f"largest speed reference searched, m/s (default {slow.GAINS['v_ref'][1]})",
    )
    a = p.parse_args(argv)
    try:  # the box, before anything is built
        slow.decode(
            a.family,
            [0.0] * len(slow.FAMILIES[a.family]),
            a.trim_max,
            a.v_ref_max,
            a.trim_min,
            a.v_ref_min,
        )
    except ValueError as e:
        p.error(str(e))
    os.makedirs(a.out, exist_ok=True)
    bird = model.build(physics=presets.physics("seagull_vehicle", a.aero)).bird
    # the preset's gains on the model, under the searched ones (none on the paper model)
    base = presets.gain_fields("seagull_vehicle", a.aero)
    cfg = envelope.EnvelopeConfig(
        speeds=(0.0,) * a.members, seconds=a.seconds, measure_wingbeats=a.window
    )

    def save(history, best, **more):
        doc = {"family": a.family, "args": vars(a), "history": history, "best": best, **more}
        writers.write_json(f"{a.out}/search.json", doc)

    history, best = slow.search(
        bird,
        a.family,
        cfg,
        rounds=a.rounds,
        seed=a.seed,
        elite=a.elite,
        spread=a.spread,
        trim_max=a.trim_max,
        on_round=save,
        log=log,
        base=base,
        v_ref_max=a.v_ref_max,
        trim_min=a.trim_min,
        v_ref_min=a.v_ref_min,
    )
    verified = []
    if a.verify:
        verified = slow.verify(
            bird, a.family, history, a.verify, a.verify_seconds, a.window, log, base
        )
        save(history, best, verified=verified)
    return {"best": best, "verified": verified}


if __name__ == "__main__":
    print(json.dumps(main()["best"], indent=1))
