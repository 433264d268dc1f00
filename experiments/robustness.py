"""Fly the paper's three paths, combined and the generalisation paths under each air condition
(still air, a 3 m/s crosswind, a 2 m/s vertical and a 3 m/s lateral 1 - cosine gust met mid-turn,
light and moderate Dryden turbulence at three seeds), every condition of a path one member of
one batched flight; write table.md / table.csv / table.json, one figure per path and the air of
every case (airs/PATH__CONDITION.json, for ``mjx-bird track --path PATH --air FILE``). In
turbulence the vehicle flies its rough-air setting (``presets.rough_air``), as ``mjx-bird track``
does there; ``--calm`` flies the calm-air setting everywhere. ``--aero unsteady``: the same on
the unsteady aerodynamic model, with its own settings (it has no rough-air setting).

    python experiments/robustness.py --out runs/robustness
    python experiments/robustness.py --out runs/calm --calm --only light_turbulence_s0 ...
"""

import argparse

from mjx_bird.physics.mjcf import AERO_MODELS
from mjx_bird.studies import robustness

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/robustness")
    ap.add_argument("--paths", nargs="*", default=None, help="subset of built-in paths")
    ap.add_argument("--no-generalisation", action="store_true")
    ap.add_argument("--seeds", type=int, nargs="*", default=list(robustness.SEEDS))
    ap.add_argument("--calm", action="store_true", help="the calm-air setting in turbulence too")
    ap.add_argument("--only", nargs="*", default=None, help="fly only these conditions")
    ap.add_argument("--aero", choices=list(AERO_MODELS), default="paper", help="aerodynamic model")
    a = ap.parse_args()
    rows = robustness.report(
        a.out,
        a.paths,
        not a.no_generalisation,
        tuple(a.seeds),
        rough=not a.calm,
        only=a.only,
        aero=a.aero,
    )
    for k, s in robustness.summarise(rows).items():
        print(
            f"{k:20s} flown {s['flown']}/{s['cases']}  ok {s['ok']}/{s['cases']}  "
            f"mean of mean {s['mean_of_mean_error_m']:.3f} m  "
            f"worst max {s['worst_max_error_m']:.3f} m"
        )
    print(f"report: {a.out}/table.md")
