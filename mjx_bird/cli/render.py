"""``mjx-bird render``: contact sheet, video and plots of a recorded flight (any record.npz)."""

from __future__ import annotations

import os
import sys

import numpy as np

from mjx_bird.cli.common import default_of


def add_arguments(p) -> None:
    from mjx_bird.render import render_all

    p.add_argument("--record", required=True, help="record.npz (or its folder, with model.xml)")
    p.add_argument("--out", default=None, help="output folder (default: <record folder>/render)")
    p.add_argument(
        "--start",
        type=float,
        default=None,
        help="start of the rendered window, s (default: the last --duration seconds)",
    )
    p.add_argument(
        "--duration",
        type=float,
        default=8.0,
        help="length of the rendered window, s (default %(default)g; 0 = the whole flight)",
    )
    p.add_argument(
        "--fps",
        type=float,
        default=default_of(render_all, "fps"),
        help="video frames per second (default %(default)g)",
    )
    p.add_argument(
        "--speed",
        type=float,
        default=default_of(render_all, "speed"),
        help="playback speed (default %(default)g = real time)",
    )
    p.add_argument(
        "--width",
        type=int,
        default=default_of(render_all, "width"),
        help="video width, px (default %(default)s)",
    )
    p.add_argument(
        "--height",
        type=int,
        default=default_of(render_all, "height"),
        help="video height, px (default %(default)s)",
    )
    p.add_argument(
        "--path",
        default=None,
        help="desired path CSV (x,y,z) to trace; default path.csv beside the record",
    )
    p.add_argument("--no-video", action="store_true", help="plots and contact sheet only")


def _window(rec: dict, start, duration) -> dict:
    t = rec["time"]
    if duration is not None and duration < 0:
        raise ValueError(f"--duration must be >= 0 s, got {duration}")
    if not duration:
        return rec
    t0 = (t[-1] - duration) if start is None else start
    if not (t[0] - 1e-9 <= t0 <= t[-1]):
        raise ValueError(f"--start {t0:.3f} s is outside the record [{t[0]:.3f}, {t[-1]:.3f}] s")
    keep = (t >= t0) & (t <= t0 + duration)
    return {
        k: (v[keep] if getattr(v, "shape", ()) and len(v) == len(t) else v) for k, v in rec.items()
    }


def run(args) -> int:
    from mjx_bird import paths, plots, record, render, writers

    rec, mj = record.load_record(args.record)
    rdir = args.record if os.path.isdir(args.record) else os.path.dirname(args.record)
    out = args.out or os.path.join(rdir or ".", "render")
    os.makedirs(out, exist_ok=True)
    desired = None
    path_csv = args.path or os.path.join(rdir, "path.csv")
    if os.path.exists(path_csv):
        desired = (
            paths.load_csv(path_csv)
            if args.path
            else np.loadtxt(path_csv, delimiter=",", skiprows=1)
        )
    win = _window(rec, args.start, args.duration)
    files = {}
    print(
        f"mjx-bird render: {len(win['time'])} steps "
        f"({win['time'][0]:.2f}-{win['time'][-1]:.2f} s) -> {out}/",
        file=sys.stderr,
    )
    files["time_series"] = plots.time_series(rec, os.path.join(out, "time_series.png"), mj)
    files["joints_wingbeat"] = plots.joints_wingbeat(
        rec, os.path.join(out, "joints_wingbeat.png"), mj_model=mj
    )
    files["aero_per_surface"] = plots.aero_per_surface(
        rec, mj, os.path.join(out, "aero_per_surface.png")
    )
    files["coefficients"] = plots.coefficients(os.path.join(out, "coefficients.png"))
    if desired is not None:
        files["path_3d"] = plots.path_3d(
            desired, rec["com"], os.path.join(out, "path_3d.png"), title="desired vs flown"
        )
    ga_csv = os.path.join(rdir, "per_degree.csv")
    if os.path.exists(ga_csv):
        files["ga_fitness"] = plots.ga_fitness(ga_csv, os.path.join(out, "ga_fitness.png"))
    if args.no_video:
        files["contact_sheet"] = render.contact_sheet(
            (win, mj), os.path.join(out, "contact_sheet.png")
        )
    else:
        files.update(
            render.render_all(
                (win, mj),
                out,
                desired_path=desired,
                fps=args.fps,
                width=args.width,
                height=args.height,
                speed=args.speed,
            )
        )
    writers.write_json(
        os.path.join(out, "render.json"), {k: os.path.basename(v) for k, v in files.items()}
    )
    for k, v in files.items():
        print(f"  {k:18s} {v}")
    return 0
