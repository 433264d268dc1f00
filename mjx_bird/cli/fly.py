"""``mjx-bird fly``: free flight from rest at the perch (Figs. 12-14, 18a)."""

from __future__ import annotations

import json
import sys

from mjx_bird.cli.common import add_eq5_arg, add_model_args, build_model, default_of, positive


def add_arguments(p) -> None:
    from mjx_bird import flight

    add_model_args(p)
    p.add_argument(
        "--seconds",
        type=positive(float, 3600.0, "--seconds"),
        default=default_of(flight.fly, "seconds"),
        help="simulated time, s (default %(default)g)",
    )
    add_eq5_arg(p, "Eq. (5) variant: 'range' (range-preserving, default) or 'printed'")
    p.add_argument("--out", default="runs/fly", help="output folder (default %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from mjx_bird import flight

    c = build_model(args)
    print(
        f"mjx-bird fly: {args.seconds:g} s from rest at the perch "
        f"({c.bird.morph.perch_height:g} m); compiling the MJX step first (~10-20 s)...",
        file=sys.stderr,
    )
    _, summary = flight.fly(
        c.bird, args.seconds, eq5=args.eq5, out_dir=args.out, progress=not args.quiet
    )
    f = summary["flight"]
    print(json.dumps({k: f[k] for k in f if k != "joint_limits"}, indent=2))
    print(
        f"joint limits: max excursion {f['joint_limits']['max_violation_deg']:.2f} deg "
        f"({f['joint_limits']['worst_joint']}), inside mechanical stops: "
        f"{f['joint_limits']['inside_mechanical_stops']}"
    )
    print(f"wall {summary['wall_time_s']:.1f} s; wrote {args.out}/")
    return 0
