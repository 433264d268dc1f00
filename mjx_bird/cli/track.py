"""``mjx-bird track``: fly a way-point path (built-in or CSV) and write the tracking results."""

from __future__ import annotations

import dataclasses
import json
import os
import sys

from mjx_bird import presets
from mjx_bird.cli.common import (
    CliError,
    add_air_args,
    add_eq5_arg,
    add_frequency_law_arg,
    add_model_args,
    add_out_args,
    add_seconds_arg,
    air_spec,
    build_model,
    crashed,
    interrupted,
    plan_flight,
    positive,
    preset_gains,
    wingbeat_frequency,
)
from mjx_bird.cosine import paths

#: the longest future --horizon allows, wingbeats
MAX_HORIZON = 6
#: the most CMA-ES generations per wingbeat --generations allows
MAX_GENERATIONS = 16


def add_arguments(p) -> None:
    add_model_args(p)
    add_frequency_law_arg(p)
    p.add_argument(
        "--path",
        required=True,
        help=f"one of {', '.join(paths.BUILTIN)}, or a CSV file with header x,y,z "
        f"(m, world frame, 2 to {paths.MAX_POINTS:,} rows, |x|, |y|, |z| <= "
        f"{paths.MAX_EXTENT_M:g} m, z >= 0)",
    )
    add_seconds_arg(
        p,
        None,
        "simulated time, s (default: path length / 7.5 m/s + 8 s; a path needing more than "
        "3600 s is refused unless --seconds is given)",
    )
    add_eq5_arg(p, "Eq. (5) variant (default %(default)s)")
    add_out_args(p, None, "output folder (default runs/track_<path>)")
    p.add_argument(
        "--guidance",
        choices=("auto", "cascade", "predictive", "policy"),
        default="auto",
        help="cascade: the guidance law alone; policy: the cascade with the evolved residual "
        "policy of --policy (mjx-bird learn; docs/results/evolved_guidance); predictive: the "
        "cascade adjusted every "
        "wingbeat by a CMA-ES search over simulated futures (mjx_bird.cosine.planner; 1.2-3.2 s of "
        "wall time per simulated second on 2 cores: docs/results/planner); auto (default): "
        "predictive in turbulence, where it flew every light-turbulence case of the paper's "
        "paths, cascade elsewhere",
    )
    p.add_argument(
        "--horizon",
        type=positive(int, MAX_HORIZON, "--horizon"),
        default=None,
        help="wingbeats each simulated future of --guidance predictive flies (default 2, the "
        f"planner's, 3 at the rough-air setting; 1-{MAX_HORIZON}); 3 tracked the paper's "
        "paths closer in a vertical gust, at about 1.5 times the wall time "
        "(docs/results/planner)",
    )
    p.add_argument(
        "--generations",
        type=positive(int, MAX_GENERATIONS, "--generations"),
        default=None,
        help="CMA-ES generations per wingbeat of --guidance predictive (default 2, the "
        f"planner's; 1-{MAX_GENERATIONS}); the wall time grows with it",
    )
    p.add_argument(
        "--rough-air",
        choices=("auto", "on", "off"),
        default="auto",
        help="the preset's rough-air setting (seagull_vehicle: 2 Hz, about 10 m/s, with its "
        "gains, and for the predictive guidance its planner's horizon, speed floor and rate "
        "penalty; "
        "presets.RoughAir): auto (default) flies it in turbulence only, on always, off "
        "never; --frequency still sets the frequency",
    )
    p.add_argument(
        "--policy",
        metavar="FILE",
        default=None,
        help="the policy.npz (with its policy.json beside it) of --guidance policy",
    )
    p.add_argument("--no-plot", action="store_true", help="skip the 3D plot")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_air_args(p)


def run(args) -> int:
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import sim
    from mjx_bird.physics.morphology import preset
    from mjx_bird.runs import tracking

    perch = preset(args.morphology).perch_height
    name, pts = paths.get_path(args.path, perch)
    air = air_spec(args, perch)
    seconds = args.seconds or tracking.planned_seconds(perch, pts, air=air)
    plan_flight("track", args, seconds)
    frequency, gains, fgains, setting = _air_setting(args, air)
    guidance, planner_config = _guidance(args, air, setting)
    policy = _policy(args, guidance)
    out = args.out or os.path.join("runs", f"track_{name}")
    folder = RunFolder(out, "track", overwrite=args.overwrite)  # before anything is simulated
    c = build_model(args)
    print(
        f"mjx-bird track: path {name!r}, {len(pts)} points, {seconds:.0f} s; "
        "compiling (~10-20 s)...",
        file=sys.stderr,
    )
    try:
        rec, m, summary = tracking.track(
            c.bird,
            pts,
            seconds,
            gains=gains,
            fgains=fgains,
            eq5=args.eq5,
            progress=not args.quiet,
            frequency=frequency,
            name=name,
            air=air,
            guidance=guidance,
            planner_config=planner_config,
            policy=policy,
        )
    except sim.SimulationInterrupted as e:
        if e.records is not None:
            from mjx_bird.runtime import interrupts

            with interrupts.saving():  # a second Ctrl-C waits for it
                e.summary["rough_air"] = setting is not None
                tracking.write_track_outputs(folder, c.bird, pts, e.records, e.metrics, e.summary)
        raise interrupted(e, out) from None
    except sim.SimulationCrashed as e:
        if e.records is not None:
            e.summary["rough_air"] = setting is not None
            tracking.write_track_outputs(folder, c.bird, pts, e.records, e.metrics, e.summary)
        raise crashed(e, out) from None
    summary["rough_air"] = setting is not None
    tracking.write_track_outputs(folder, c.bird, pts, rec, m, summary, finish=False)
    if not args.no_plot:
        from mjx_bird.viz import plots  # matplotlib: after the flight, not before its first step

        plot = plots.path_3d(
            pts,
            rec["com"],
            folder.file("path_3d.png"),
            via_points=tracking.via_points(pts, name),
            title=f"{name}: desired vs flown",
        )
        summary["plot"] = os.path.basename(plot)
    folder.finish(summary)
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


def _policy(args, guidance):
    """(PolicySpec, weights) of --policy for --guidance policy (None otherwise); a bad file is
    refused with one line."""
    if guidance != "policy":
        if args.policy is not None:
            raise CliError("--policy: only with --guidance policy")
        return None
    if args.policy is None:
        raise CliError("--guidance policy needs --policy FILE (a policy.npz of mjx-bird learn)")
    from mjx_bird.cosine.policy import PolicySpec
    from mjx_bird.io.policy_file import read_policy

    try:
        weights, meta = read_policy(args.policy)
        spec = PolicySpec.from_dict(meta.get("architecture") or {})
    except ValueError as e:
        raise CliError(f"--policy {args.policy}: {e}") from None
    if weights.size != spec.n_params:
        raise CliError(
            f"--policy {args.policy}: {weights.size} weights, its architecture needs "
            f"{spec.n_params}"
        )
    if meta.get("aero") != args.aero:
        print(
            f"mjx-bird track: note: the policy was trained with --aero {meta.get('aero')}, "
            f"flown here with --aero {args.aero}",
            file=sys.stderr,
        )
    return spec, weights


def _air_setting(args, air):
    """(wingbeat frequency, gains, follower gains, the rough-air setting or None) of
    --rough-air: the setting of the preset in rough air (``presets.rough_air``), its frequency
    unless --frequency is given."""
    from mjx_bird.runs import tracking

    frequency = wingbeat_frequency(args)
    gains, fgains = preset_gains(args), None
    rough = args.rough_air == "on" or (args.rough_air == "auto" and tracking.is_rough(air))
    setting = presets.rough_air(args.morphology, gains, aero=args.aero) if rough else None
    if args.rough_air == "on" and setting is None:
        raise CliError(
            f"--rough-air on: {args.morphology} has no rough-air setting (use --rough-air off)"
        )
    if setting is not None:
        f_rough, gains, fgains = setting
        frequency = f_rough if frequency is None else frequency
    return frequency, gains, fgains, setting


def _guidance(args, air, setting):
    """(guidance, PlannerConfig or None) of --guidance, --horizon and --generations: auto is the
    predictive guidance in rough air (with the range-preserving Eq. 5), the cascade otherwise;
    the planner flies the rough-air setting's fields under the flags given."""
    from mjx_bird.runs import tracking

    planner_config = None
    guidance = args.guidance
    if guidance == "policy" and args.eq5 != "range":
        raise CliError("--guidance policy flies the range-preserving Eq. (5) only (--eq5 range)")
    if guidance == "auto":
        # the planner flies the range-preserving Eq. 5 only
        guidance = "predictive" if tracking.is_rough(air) and args.eq5 == "range" else "cascade"
    # flag -> (PlannerConfig field, value given)
    chosen = {
        "--horizon": ("horizon_beats", args.horizon),
        "--generations": ("generations", args.generations),
    }
    chosen = {flag: fv for flag, fv in chosen.items() if fv[1] is not None}
    if chosen and guidance != "predictive":
        raise CliError(f"{' and '.join(chosen)}: only with --guidance predictive")
    if setting is not None and guidance == "predictive":
        planner_config = presets.rough_planner(args.morphology, args.aero)
    if chosen:
        from mjx_bird.cosine.planner import PlannerConfig

        planner_config = dataclasses.replace(
            planner_config or PlannerConfig(), **dict(chosen.values())
        )
    return guidance, planner_config
