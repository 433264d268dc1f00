"""Search the guidance gains of a vehicle and aerodynamic model (``mjx_bird.studies.gain_search``):
CMA-ES over batched flights from the perch; writes the best gains and the history as JSON.

    python experiments/gain_search.py --aero unsteady --population 16 --generations 12 \
        --out docs/results/aero/gain_search.json
"""

import argparse
import dataclasses
import json
import os
import time

from mjx_bird import presets
from mjx_bird.io import writers
from mjx_bird.physics import model
from mjx_bird.physics.morphology import preset
from mjx_bird.studies import gain_search

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="unsteady")
    ap.add_argument("--morphology", default="seagull_vehicle")
    ap.add_argument(
        "--frequency",
        type=float,
        default=None,
        help="wingbeat frequency, Hz (default: the preset's)",
    )
    ap.add_argument("--population", type=int, default=16)
    ap.add_argument("--generations", type=int, default=12)
    ap.add_argument("--seconds", type=float, default=24.0)
    ap.add_argument(
        "--settle", type=float, default=15.0, help="s: the altitude is scored after this"
    )
    ap.add_argument("--spread", type=float, default=0.25)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--base", default=None, help="JSON of gains over the preset's (a start point)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    f = presets.flight(a.morphology, a.aero)
    bird = model.build(
        preset(a.morphology),
        model.Physics(flap_frequency_hz=a.frequency or f.flap_frequency_hz, aero=a.aero),
    ).bird
    base = f.gains
    if a.base:
        base = base.replace(**json.load(open(a.base)))
    cfg = gain_search.SearchConfig(
        population=a.population,
        generations=a.generations,
        seconds=a.seconds,
        settle_s=a.settle,
        spread=a.spread,
        seed=a.seed,
    )
    t0 = time.time()
    res = gain_search.search(bird, base, cfg, log=lambda r: print(json.dumps(r), flush=True))
    out = {
        "command": "python experiments/gain_search.py "
        + " ".join(f"--{k.replace('_', '-')} {v}" for k, v in vars(a).items() if v is not None),
        "config": dataclasses.asdict(cfg),
        "changed": presets.changed_fields(res["gains"], f.gains),
        "cost": res["cost"],
        "history": res["history"],
        "wall_s": time.time() - t0,
    }
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    writers.write_json(a.out, out, indent=1)
    print(json.dumps(out["changed"]))
