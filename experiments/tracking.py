"""Fly the paper's three paths, the combined path of Fig. 18 and three paths the guidance was not
tuned on; write one report (report.md, report.csv, report.json) and a folder per path.

    python experiments/tracking.py --out runs/tracking
    python experiments/tracking.py --aero unsteady --no-generalisation --out runs/tracking_unsteady
"""

import argparse

from mjx_bird.physics.mjcf import AERO_MODELS
from mjx_bird.runs import tracking

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/tracking")
    ap.add_argument("--paths", nargs="*", default=None, help="subset of built-in paths")
    ap.add_argument("--no-generalisation", action="store_true")
    ap.add_argument("--aero", choices=list(AERO_MODELS), default="paper")
    a = ap.parse_args()
    res = tracking.tracking_report(
        a.out, a.paths, generalisation=not a.no_generalisation, aero=a.aero
    )
    for name, r in res.items():
        print(
            f"{name:16s} mean {r['mean_error_3d_m']:.3f} m  max {r['max_error_3d_m']:.3f} m  "
            f"all reached: {r['all_reached_in_order']}"
        )
    print(f"report: {a.out}/report.md")
