"""Sec. 5.3: the GA of Algorithm 5.1 against the cosine generator, error against cost.

    python experiments/ga_vs_cosine.py --out runs/ga_vs_cosine            # the whole table
    python experiments/ga_vs_cosine.py --cases literal_p100_g20,default --wingbeats 1

The reference is the paper's: the cosine + guidance flight of the combined path
(``mjx-bird track --path combined``, flown first into OUT/reference unless --reference is given),
from the first degree boundary at or after --start-time (20 s: cruise, before the turn). Every case is one
``mjx-bird ga`` run into OUT/<case> (a finished case is not run again; an interrupted one resumes),
then OUT/comparison.{csv,md,json} and the figures are written (``mjx_bird.runs.ga_comparison``,
``mjx_bird.viz.ga_plots.ga_comparison``).
"""

import argparse
import os
import sys

import numpy as np

from mjx_bird import cli
from mjx_bird.runs import ga_comparison
from mjx_bird.viz import ga_plots

#: The earlier default horizon (90 degrees), with which the variants below were measured.
H90 = ["--horizon", "90"]
#: Up to 20 generations per degree, stopping once the horizon's RMS error is below 1 cm.
ADAPTIVE = [*H90, "--generations", "20", "--tolerance", "0.01"]
#: The compared searches: ``mjx-bird ga`` flags per case (the defaults: P 32, G 5, H 180, the
#: error summed over the horizon, the self-adaptive step, 30 asymmetric genes).
CASES = {
    "literal_p100_g20": ["--literal", "--population", "100", "--generations", "20"],
    "default": [],
    "h90": H90,
    "h90_fixed_step": [*H90, "--step", "fixed"],
    "adaptive": ADAPTIVE,
    "adaptive_cma_es": [*ADAPTIVE, "--optimizer", "CMA_ES"],
    "adaptive_mirrored": [*ADAPTIVE, "--genes", "mirrored"],
    "adaptive_wingbeat_horizon": [*ADAPTIVE, "--wingbeat-horizon"],
    "adaptive_score_end": [*ADAPTIVE, "--score", "end"],
    "h30": ["--horizon", "30"],
    "h90_p64": [*H90, "--population", "64"],
    "mirrored_p64": ["--genes", "mirrored", "--population", "64"],
    "plan_two": ["--plan", "two"],
    # the memetic GA at about the plain plan of two's wall time: one generation and one
    # gradient step a degree (a step costs 110-141 evaluations: experiments/ga_rate.py)
    "memetic_lamarckian": ["--plan", "two", "--generations", "1", "--polish", "1"],
    "memetic_baldwinian": [
        *["--plan", "two", "--generations", "1", "--polish", "1"],
        *["--polish-mode", "baldwinian"],
    ],
}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="runs/ga_vs_cosine")
    p.add_argument("--reference", help="record.npz of the reference flight (default: fly it)")
    p.add_argument("--start-time", type=float, default=20.0)
    p.add_argument("--wingbeats", type=int, default=3)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--cases", default=",".join(CASES), help=f"comma-separated of {list(CASES)}")
    p.add_argument(
        "--cma-generations", type=int, default=40, help="whole-wingbeat CMA-ES (0: skip)"
    )
    p.add_argument("--gradient-steps", type=int, default=50, help="whole-wingbeat Adam (0: skip)")
    args = p.parse_args()
    cases = [c for c in args.cases.split(",") if c]
    unknown = [c for c in cases if c not in CASES]
    if unknown:
        p.error(f"unknown cases {unknown}; choose from {list(CASES)}")
    ref = args.reference or os.path.join(args.out, "reference", "record.npz")
    if not os.path.exists(ref):
        rc = cli.main(["track", "--path", "combined", "--out", os.path.dirname(ref)])
        if rc:
            return rc
    common = [
        "--reference",
        ref,
        "--start-time",
        str(args.start_time),
        "--wingbeats",
        str(args.wingbeats),
        "--seed",
        str(args.seed),
        "--no-progress",
    ]
    folders = []
    for case in cases:
        folder = os.path.join(args.out, case)
        if not os.path.exists(os.path.join(folder, "summary.json")):
            resume = os.path.exists(os.path.join(folder, "checkpoint.npz"))
            argv = (
                ["ga", "--resume", folder]
                if resume
                else ["ga", *CASES[case], *common, "--out", folder, "--overwrite"]
            )
            print(f"case {case}: mjx-bird {' '.join(argv)}", flush=True)
            if cli.main(argv):
                print(f"case {case} failed; left out of the table", file=sys.stderr)
                continue
        folders.append(folder)
    rows = [ga_comparison.load_run(f) for f in folders]
    rows += whole_wingbeat(ref, args, rows)
    summary = ga_comparison.write_comparison(args.out, rows)
    paths = ga_plots.ga_comparison(args.out, rows, highlight="default")
    print(open(os.path.join(args.out, "comparison.md")).read())
    print("wrote", ", ".join(paths), summary["equal_accuracy"])
    return 0


def whole_wingbeat(ref: str, args, rows: list[dict]) -> list[dict]:
    """The gradient experiment's whole-wingbeat methods (one gene set per wingbeat: CMA-ES and
    Adam through the simulator, ``mjx_bird.grad``) on the same reference."""
    from mjx_bird.ga import reference
    from mjx_bird.grad.baselines import CMAConfig, cma_es_wingbeat
    from mjx_bird.grad.optimize import OptimizeConfig, optimize
    from mjx_bird.io import record
    from mjx_bird.physics import model

    bird = model.build().bird
    rec, mj = record.load_record(ref)
    n = 360 * args.wingbeats
    problem = reference.from_record(bird, rec, mj, args.start_time, n)
    desired, times = problem.desired[:n], problem.times[:n]
    per_degree = [r["cosine_run_s"] / r["degrees"] for r in rows] or [float("nan")]
    cos_s = float(np.median(per_degree))
    out = []
    if args.cma_generations > 0:
        r = cma_es_wingbeat(bird, problem.start, desired, CMAConfig(16, args.cma_generations))
        out.append(ga_comparison.whole_wingbeat_row("wingbeat_cma_es", r, desired, times, cos_s))
    if args.gradient_steps > 0:
        r = optimize(bird, problem.start, desired, OptimizeConfig(steps=args.gradient_steps))
        out.append(ga_comparison.whole_wingbeat_row("wingbeat_gradient", r, desired, times, cos_s))
    return out


if __name__ == "__main__":
    sys.exit(main())
