"""``mjx-bird fly``: free flight from rest at the perch (Figs. 12-14, 18a)."""

from __future__ import annotations

import json
import sys

from mjx_bird.cli.common import (
    add_air_args,
    add_eq5_arg,
    add_frequency_law_arg,
    add_model_args,
    add_out_args,
    add_seconds_arg,
    air_spec,
    build_model,
    crashed,
    default_of,
    interrupted,
    plan_flight,
    positive,
    preset_gains,
    wingbeat_frequency,
)


def add_arguments(p) -> None:
    from mjx_bird.runs import flight

    add_model_args(p)
    add_frequency_law_arg(p)
    add_seconds_arg(
        p,
        default_of(flight.fly, "seconds"),
        "simulated time, s (default %(default)g, at most 3600)",
    )
    add_eq5_arg(p, "Eq. (5) variant: 'range' (range-preserving, default) or 'printed'")
    add_out_args(p, "runs/fly")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    from mjx_bird.cosine import gaits

    p.add_argument(
        "--gait",
        choices=list(gaits.GAITS),
        default="continuous",
        help="wingbeat gait: 'continuous' (continuous-vortex, cruise; default) or 'vortex_ring' "
        "(slow flight: flexed, feathered up-stroke; Eq. 5 eq5='range' only)",
    )
    p.add_argument(
        "--speed",
        type=positive(float, 30.0, "--speed"),
        default=None,
        help="speed reference v_ref, m/s (default: the guidance's "
        f"{default_of(flight.G.GuidanceGains, 'v_ref'):g} m/s with the continuous gait, "
        f"{gaits.VORTEX_RING_V_REF:g} m/s with the vortex-ring gait)",
    )
    add_air_args(p)


def run(args) -> int:
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import sim
    from mjx_bird.physics.morphology import preset
    from mjx_bird.runs import flight

    if args.gait != "continuous" and args.eq5 != "range":
        raise ValueError(f"--gait {args.gait} flies with --eq5 range only")
    plan_flight("fly", args, args.seconds)
    frequency = wingbeat_frequency(args)
    air = air_spec(args, preset(args.morphology).perch_height)
    folder = RunFolder(args.out, "fly", overwrite=args.overwrite)  # before anything is simulated
    c = build_model(args)
    print(
        f"mjx-bird fly: {args.seconds:g} s from rest at the perch "
        f"({c.bird.morph.perch_height:g} m); compiling the MJX step first (~10-20 s)...",
        file=sys.stderr,
    )
    try:
        _, summary = flight.fly(
            c.bird,
            args.seconds,
            gains=preset_gains(args),
            eq5=args.eq5,
            out_dir=folder,
            progress=not args.quiet,
            frequency=frequency,
            air=air,
            gait=args.gait,
            speed=args.speed,
        )
    except sim.SimulationInterrupted as e:
        raise interrupted(e, args.out) from None
    except sim.SimulationCrashed as e:
        raise crashed(e, args.out) from None
    f = summary["flight"]
    skip = ("joint_limits", "wingbeat_frequency_hz")
    print(json.dumps({k: f[k] for k in f if k not in skip}, indent=2))
    if "wingbeat_frequency_hz" in f:
        fh = f["wingbeat_frequency_hz"]
        print(
            f"wingbeat frequency: {fh['min']:.3f}-{fh['max']:.3f} Hz "
            f"({fh['min_after']:.3f}-{fh['max_after']:.3f} Hz after {f['after_s']:g} s)"
        )
    print(
        f"joint limits: max excursion {f['joint_limits']['max_violation_deg']:.2f} deg "
        f"({f['joint_limits']['worst_joint']}), inside mechanical stops: "
        f"{f['joint_limits']['inside_mechanical_stops']}"
    )
    print(f"wall {summary['wall_time_s']:.1f} s; wrote {args.out}/")
    return 0
