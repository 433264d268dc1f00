"""``mjx-bird land``: take off, cruise, approach a target on a glide slope, flare and touch down
(with contact: the ground, or ``--perch`` a bar whose top is at the target)."""

from __future__ import annotations

import json
import sys

from mjx_bird.cli.common import (
    CliError,
    add_aero_arg,
    add_air_args,
    add_out_args,
    air_spec,
    finite,
    read_json,
)


def add_arguments(p) -> None:
    from mjx_bird.runs import landing

    p.add_argument(
        "--target",
        nargs=3,
        type=finite("--target"),
        metavar=("X", "Y", "Z"),
        required=True,
        help=f"touchdown point, m: {landing.MIN_DISTANCE:g}-{landing.MAX_DISTANCE:g} m "
        f"(horizontally) from the take-off point at the origin, Z in "
        f"[{landing.MIN_Z:g}, {landing.MAX_Z:g}] m (0: the ground)",
    )
    p.add_argument(
        "--perch",
        action="store_true",
        help=f"land on a bar (radius {landing.PERCH_RADIUS:g} m, {2 * landing.PERCH_HALF_LENGTH:g} "
        "m long, along y) whose top is at the target, instead of the ground",
    )
    p.add_argument(
        "--cruise-z",
        type=finite("--cruise-z"),
        default=None,
        help="altitude held before the approach, m (default: the perch height, 10 m; "
        "in [Z + 3, 40] m)",
    )
    p.add_argument(
        "--plan",
        metavar="FILE.json",
        help="landing plan fields over the default landing plan (mjx_bird.runs.landing.PLAN), a "
        "JSON object of mjx_bird.cosine.landing.LandingPlan fields (finite numbers; not "
        "target, cruise_z, release_z); a plan that names every field flies as it is, e.g. "
        "docs/results/landing/plan_straight.json (the straight approach)",
    )
    add_aero_arg(p)
    add_air_args(p)
    add_out_args(p, "runs/land")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args) -> int:
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import model
    from mjx_bird.physics.morphology import seagull_vehicle
    from mjx_bird.runs import landing

    morph = seagull_vehicle()
    cruise_z = morph.perch_height if args.cruise_z is None else args.cruise_z
    landing.check_target(args.target, cruise_z)  # before anything is built
    overrides = _plan(args.plan) if args.plan else None
    air = air_spec(args, cruise_z)
    folder = RunFolder(args.out, "land", overwrite=args.overwrite)
    perch = landing.perch_geometry(args.target) if args.perch else None
    c = model.build(morph, physics(args, perch))
    print(
        f"mjx-bird land: target {tuple(args.target)} m{' on a perch bar' if perch else ''}; "
        "compiling the MJX step with contact first (~1-2 min)...",
        file=sys.stderr,
    )
    _, summary = landing.land(
        c.bird,
        c.mj,
        args.target,
        perch=bool(perch),
        cruise_z=cruise_z,
        plan_overrides=overrides,
        out_dir=folder,
        progress=not args.quiet,
        air=air,
    )
    print(json.dumps(summary["landing"], indent=2))
    print(f"wall {summary['wall_time_s']:.1f} s; wrote {args.out}/")
    return 0


def physics(args, perch=None):
    """The ``mjcf.Physics`` of a landing: contact (MJX's own pipeline), the perch bar ``perch``
    (None: the ground alone) and the --aero model at its preset's frequency
    (``landing.landing_physics``)."""
    from mjx_bird.runs import landing

    return landing.landing_physics(args.aero, perch)


def _plan(path: str) -> dict:
    """The checked plan overrides of a plan file (CliError or FileNotFoundError: exit 2)."""
    from mjx_bird.runs import landing

    d = read_json(path, "plan")
    try:
        return landing.plan_overrides(d)
    except ValueError as e:
        raise CliError(f"{path}: {e}") from None
