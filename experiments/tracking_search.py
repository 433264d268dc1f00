"""Search the guidance gains for path tracking (``mjx_bird.studies.tracking_search``): CMA-ES over
batched tracking flights of the paper's three paths, each member's cost its largest tabled
error over the paper model's on the same path; writes the best gains and the history as JSON
(rewritten after every generation, so an interrupted search keeps what it flew).

    python experiments/tracking_search.py --aero unsteady --population 10 --generations 10 \
        --out docs/results/aero/tracking_search.json
"""

from mjx_bird.runtime import parallel

parallel.use_all_cores()  # before JAX starts: each path's population split over the cores

import argparse  # noqa: E402
import csv  # noqa: E402
import dataclasses  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import time  # noqa: E402

from mjx_bird import presets  # noqa: E402
from mjx_bird.io import writers  # noqa: E402
from mjx_bird.physics import model  # noqa: E402
from mjx_bird.runs import tracking  # noqa: E402
from mjx_bird.studies import tracking_search  # noqa: E402

REFERENCE = "docs/results/tracking/tracking_report.csv"


def reference_errors(path: str) -> dict:
    """Per path, the largest 3D error at the tabled points in a tracking report's CSV."""
    rows: dict = {}
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            rows.setdefault(r["trajectory"], []).append(r)
    return {name: tracking.tabled_max_error_3d(r) for name, r in rows.items()}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="unsteady")
    ap.add_argument("--morphology", default="seagull_vehicle")
    ap.add_argument(
        "--names",
        default=",".join(tracking_search.TRACK_GAINS),
        help="comma-separated guidance gains to search",
    )
    ap.add_argument("--population", type=int, default=10)
    ap.add_argument("--generations", type=int, default=10)
    ap.add_argument("--spread", type=float, default=0.25)
    ap.add_argument(
        "--floor", type=float, default=0.02, help="the smallest step of a searched gain"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--reference",
        default=REFERENCE,
        help="tracking report CSV whose tabled errors a cost of 1 stands for (the paper model's)",
    )
    ap.add_argument("--base", default=None, help="JSON of gains over the preset's (a start point)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    f = presets.flight(a.morphology, a.aero)
    bird = model.build(physics=presets.physics(a.morphology, a.aero)).bird
    base = f.gains
    if a.base:
        base = base.replace(**json.load(open(a.base)))
    cfg = tracking_search.TrackSearchConfig(
        names=tuple(n.strip() for n in a.names.split(",") if n.strip()),
        population=a.population,
        generations=a.generations,
        spread=a.spread,
        floor=a.floor,
        seed=a.seed,
    )
    reference = reference_errors(a.reference)
    command = "python experiments/tracking_search.py " + " ".join(
        f"--{k.replace('_', '-')} {v}" for k, v in vars(a).items() if v is not None
    )
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    t0, rows = time.time(), []

    def log(row):
        rows.append(row)
        print(json.dumps(row), flush=True)
        writers.write_json(a.out, {"command": command, "history": rows, "finished": False})

    res = tracking_search.search(bird, base, reference, cfg, log=log)
    out = {
        "command": command,
        "config": dataclasses.asdict(cfg),
        "reference_m": reference,
        "base": presets.changed_fields(base, f.gains),
        "changed": presets.changed_fields(res["gains"], f.gains),
        "cost": res["cost"],
        "per_path": res["per_path"],
        "history": res["history"],
        "wall_s": time.time() - t0,
        "finished": True,
    }
    writers.write_json(a.out, out, indent=1)
    print(json.dumps(out["changed"]))
