"""``mjx-bird track``: fly a way-point path (built-in or CSV) and write the tracking results."""

from __future__ import annotations

import json
import os
import sys

from mjx_bird import paths
from mjx_bird.cli.common import add_eq5_arg, add_model_args, build_model, positive


def add_arguments(p) -> None:
    add_model_args(p)
    p.add_argument(
        "--path",
        required=True,
        help=f"one of {', '.join(paths.BUILTIN)}, or a CSV file with header x,y,z "
        "(m, world frame, >= 2 rows)",
    )
    p.add_argument(
        "--seconds",
        type=positive(float, 3600.0, "--seconds"),
        default=None,
        help="simulated time, s (default: path length / 7.5 m/s + 8 s)",
    )
    add_eq5_arg(p, "Eq. (5) variant (default %(default)s)")
    p.add_argument("--out", default=None, help="output folder (default runs/track_<path>)")
    p.add_argument("--no-plot", action="store_true", help="skip the 3D plot")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from mjx_bird import plots, tracking

    c = build_model(args)
    name, pts = paths.get_path(args.path, c.bird.morph.perch_height)
    out = args.out or os.path.join("runs", f"track_{name}")
    print(
        f"mjx-bird track: path {name!r}, {len(pts)} points; compiling (~10-20 s)...",
        file=sys.stderr,
    )
    rec, m, summary = tracking.track(
        c.bird, pts, args.seconds, eq5=args.eq5, progress=not args.quiet, name=name
    )
    tracking.write_track_outputs(out, c.bird, pts, rec, m, summary)
    if not args.no_plot:
        plot = plots.path_3d(
            pts,
            rec["com"],
            os.path.join(out, "path_3d.png"),
            via_points=tracking.via_points(pts, name),
            title=f"{name}: desired vs flown",
        )
        summary["plot"] = os.path.basename(plot)
    keys = (
        "path",
        "n_points",
        "mean_error_3d_m",
        "max_error_3d_m",
        "all_reached_in_order",
        "stabilisation_time_s",
        "wall_time_s",
    )
    print(json.dumps({k: summary[k] for k in keys}, indent=2, default=float))
    print(f"wrote {out}/")
    return 0
