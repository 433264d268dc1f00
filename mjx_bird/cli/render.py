"""``mjx-bird render``: contact sheet, video and plots of a recorded flight (any record.npz)."""

from __future__ import annotations

import os
import sys

from mjx_bird.cli.common import add_out_args, default_of, finite, positive

#: Bounds of a render: frames of the video (the GIF holds its frames in memory) and image size.
MAX_FRAMES = 20_000
MAX_PIXELS = 4096


def add_arguments(p) -> None:
    from mjx_bird.viz.render import render_all

    p.add_argument("--record", required=True, help="record.npz (or its folder, with model.xml)")
    add_out_args(p, None, "output folder (default: <record folder>/render)")
    p.add_argument(
        "--start",
        type=finite("--start", lower=0.0),
        default=None,
        help="start of the rendered window, s (default: the last --duration seconds)",
    )
    p.add_argument(
        "--duration",
        type=finite("--duration", lower=0.0, upper=3600.0),
        default=8.0,
        help="length of the rendered window, s (default %(default)g; 0 = the whole flight)",
    )
    p.add_argument(
        "--fps",
        type=positive(float, 240.0, "--fps"),
        default=default_of(render_all, "fps"),
        help="video frames per second, (0, 240] (default %(default)g)",
    )
    p.add_argument(
        "--speed",
        type=positive(float, 100.0, "--speed", lower=0.01),
        default=default_of(render_all, "speed"),
        help="playback speed, [0.01, 100] (default %(default)g = real time)",
    )
    p.add_argument(
        "--width",
        type=positive(int, MAX_PIXELS, "--width", lower=16),
        default=default_of(render_all, "width"),
        help=f"video width, px, [16, {MAX_PIXELS}] (default %(default)s)",
    )
    p.add_argument(
        "--height",
        type=positive(int, MAX_PIXELS, "--height", lower=16),
        default=default_of(render_all, "height"),
        help=f"video height, px, [16, {MAX_PIXELS}] (default %(default)s)",
    )
    p.add_argument(
        "--path",
        default=None,
        help="desired path CSV (x,y,z) to trace; default path.csv beside the record, when the "
        "run that wrote the record wrote it",
    )
    p.add_argument("--no-video", action="store_true", help="plots and contact sheet only")


def _window(rec: dict, start, duration) -> dict:
    t = rec["time"]
    if duration is not None and duration < 0:
        raise ValueError(f"--duration must be >= 0 s, got {duration}")
    if not duration:
        return rec
    if start is None:
        t0 = max(t[0], t[-1] - duration)  # the last --duration seconds, or all of a short record
    else:
        t0 = start
        if not (t[0] - 1e-9 <= t0 <= t[-1]):
            raise ValueError(
                f"--start {t0:.3f} s is outside the record [{t[0]:.3f}, {t[-1]:.3f}] s"
            )
    keep = (t >= t0) & (t <= t0 + duration)
    if keep.sum() < 2:
        raise ValueError(f"the window [{t0:.3f}, {t0 + duration:.3f}] s holds < 2 steps")
    return {
        k: (v[keep] if getattr(v, "shape", ()) and len(v) == len(t) else v) for k, v in rec.items()
    }


def _desired_path(args, rdir: str):
    """The path to draw: --path, or path.csv beside the record if its run wrote it (a path.csv
    left by another run in a reused folder is not this flight's)."""
    from mjx_bird.cosine import paths
    from mjx_bird.io.runfolder import read_manifest

    if args.path:
        return paths.load_csv(args.path)
    path_csv = os.path.join(rdir, "path.csv")
    if not os.path.exists(path_csv):
        return None
    _, files = read_manifest(rdir)
    if files is not None and "path.csv" not in files:
        return None
    return paths.load_csv(path_csv)


def run(args) -> int:
    from mjx_bird.io import record
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.viz import plots, render

    rec, mj = record.load_record(args.record)
    rdir = args.record if os.path.isdir(args.record) else os.path.dirname(args.record)
    rdir = rdir or "."
    desired = _desired_path(args, rdir)
    win = _window(rec, args.start, args.duration)
    span = float(win["time"][-1] - win["time"][0])
    n_frames = span * args.fps / args.speed
    if not args.no_video and n_frames > MAX_FRAMES:
        raise ValueError(
            f"{n_frames:,.0f} video frames ({span:.1f} s at {args.fps:g} fps, speed "
            f"{args.speed:g}) is more than {MAX_FRAMES:,}; shorten --duration or raise --speed"
        )
    out = args.out or os.path.join(rdir, "render")
    # what this render reads beside the record is never removed by --overwrite
    inputs = [
        os.path.join(rdir, n) for n in ("record.npz", "model.xml", "path.csv", "per_degree.csv")
    ]
    inputs += [args.record] + ([args.path] if args.path else [])
    folder = RunFolder(
        out, "render", overwrite=args.overwrite, manifest="render.json", inputs=inputs
    )
    files = {}
    print(
        f"mjx-bird render: {len(win['time'])} steps "
        f"({win['time'][0]:.2f}-{win['time'][-1]:.2f} s) -> {out}/",
        file=sys.stderr,
    )
    files["time_series"] = plots.time_series(rec, folder.file("time_series.png"), mj)
    files["joints_wingbeat"] = plots.joints_wingbeat(
        rec, folder.file("joints_wingbeat.png"), mj_model=mj
    )
    files["aero_per_surface"] = plots.aero_per_surface(rec, mj, folder.file("aero_per_surface.png"))
    files["coefficients"] = plots.coefficients(folder.file("coefficients.png"))
    if desired is not None:
        files["path_3d"] = plots.path_3d(
            desired, rec["com"], folder.file("path_3d.png"), title="desired vs flown"
        )
    ga_csv = os.path.join(rdir, "per_degree.csv")
    if os.path.lexists(ga_csv):  # a GA run's: its fitness per degree
        from mjx_bird.io import readers

        readers.check_file(ga_csv, "per_degree.csv")
        try:
            files["ga_fitness"] = plots.ga_fitness(ga_csv, folder.file("ga_fitness.png"))
        except (ValueError, IndexError, KeyError, TypeError) as e:
            why = " ".join(str(e).split())[:200] or type(e).__name__
            raise readers.InputError(f"{ga_csv}: not a GA run's per_degree.csv ({why})") from None
    if args.no_video:
        files["contact_sheet"] = render.contact_sheet((win, mj), folder.file("contact_sheet.png"))
    else:
        for name in ("contact_sheet.png", "flight.mp4", "flight.gif"):
            folder.file(name)
        files.update(
            render.render_all(
                (win, mj),
                folder.dir,
                desired_path=desired,
                fps=args.fps,
                width=args.width,
                height=args.height,
                speed=args.speed,
            )
        )
    folder.finish(
        {
            "record": os.path.abspath(args.record),
            **{k: os.path.basename(v) for k, v in files.items()},
        }
    )
    for k, v in files.items():
        print(f"  {k:18s} {v}")
    return 0
