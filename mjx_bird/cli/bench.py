"""``mjx-bird bench``: C MuJoCo vs batched MJX, the GA projection, the gradient's cost."""

from __future__ import annotations

import os
import re
import sys

from mjx_bird.cli.common import default_of, positive

#: Bounds of the counts and lengths a bench run is given.
MAX_BATCH = 100_000
MAX_STEPS = 360_000
MAX_C_STEPS = 100_000_000


def add_arguments(p) -> None:
    from mjx_bird.bench.run import run

    def d(name):
        return default_of(run, name)

    p.add_argument("--out", default="runs/bench", help="output folder (bench.json)")
    p.add_argument(
        "--batches",
        default=",".join(map(str, d("batches"))),
        help="comma-separated batch sizes (default %(default)s)",
    )
    p.add_argument(
        "--reps",
        type=positive(int, 1000, "--reps"),
        default=d("reps"),
        help="timed repetitions per figure (median)",
    )
    p.add_argument(
        "--steps",
        type=positive(int, MAX_STEPS, "--steps"),
        default=d("n_steps"),
        help="steps per batched rollout (default one wingbeat)",
    )
    p.add_argument(
        "--c-steps",
        type=positive(int, MAX_C_STEPS, "--c-steps"),
        default=d("c_steps"),
        help="C MuJoCo steps per repetition",
    )
    p.add_argument(
        "--cosine-seconds",
        type=positive(float, 3600.0, "--cosine-seconds"),
        default=d("cosine_seconds"),
        help="simulated seconds, one vehicle",
    )
    p.add_argument(
        "--rollout-vehicles",
        type=positive(int, MAX_BATCH, "--rollout-vehicles"),
        default=d("rollout_vehicles"),
        help="vehicles of the C MuJoCo rollout on every core (default %(default)s)",
    )
    p.add_argument(
        "--aero-steps",
        type=positive(int, MAX_STEPS, "--aero-steps"),
        default=d("aero_steps"),
        help="C MuJoCo steps with NumPy aerodynamics per repetition (default %(default)s)",
    )
    p.add_argument("--no-gradient", action="store_true", help="skip the gradient benchmark")
    p.add_argument(
        "--no-roofline",
        action="store_true",
        help="skip the flops count of an env-step and its comparison with the core's peak",
    )
    p.add_argument(
        "--ga-generations",
        type=positive(int, 100_000, "--ga-generations"),
        default=d("ga_generations"),
        help="generations per degree of the GA rate",
    )
    p.add_argument(
        "--ga-degrees",
        type=positive(int, MAX_STEPS, "--ga-degrees", lower=0),
        default=d("ga_degrees"),
        help="degrees the GA rate is measured over (0: skip)",
    )
    p.add_argument(
        "--ga-horizon",
        type=positive(int, 360, "--ga-horizon", lower=2),
        default=d("ga_horizon"),
        help="horizon (degrees) of the receding-horizon GA timed beside the literal one "
        "(default %(default)s)",
    )


def run(args) -> int:
    from mjx_bird.bench import run as bench

    try:
        batches = tuple(
            int(b) if re.fullmatch(r"\s*\d+\s*", b) else -1 for b in args.batches.split(",")
        )
        if not all(1 <= b <= MAX_BATCH for b in batches):
            raise ValueError
    except ValueError:
        raise ValueError(
            f"--batches must be comma-separated integers in [1, {MAX_BATCH:,}], got "
            f"{args.batches!r}"
        ) from None
    counts = (args.reps, args.steps, args.c_steps, args.rollout_vehicles, args.aero_steps)
    if any(b < 1 for b in batches) or min(counts) < 1:
        raise ValueError(
            "--batches, --reps, --steps, --c-steps, --rollout-vehicles and --aero-steps must "
            "be >= 1"
        )
    if args.ga_generations < 1 or args.ga_degrees < 0 or not 2 <= args.ga_horizon <= 360:
        raise ValueError(
            "--ga-generations must be >= 1, --ga-degrees >= 0, --ga-horizon in [2, 360]"
        )
    from mjx_bird.io import runfolder

    runfolder.check_output_folder(args.out)
    runfolder.FolderLock(args.out).acquire()  # released as the command ends
    print(
        "mjx-bird bench: compiling each configuration first; timings are medians after compile.",
        file=sys.stderr,
    )
    res = bench.run(
        args.out,
        batches,
        args.reps,
        args.steps,
        args.c_steps,
        args.cosine_seconds,
        gradient=not args.no_gradient,
        ga_generations=args.ga_generations,
        ga_degrees=args.ga_degrees,
        ga_horizon=args.ga_horizon,
        rollout_vehicles=args.rollout_vehicles,
        aero_steps=args.aero_steps,
        roofline=not args.no_roofline,
    )
    print(bench.table(res))
    print(f"wrote {os.path.join(args.out, 'bench.json')}")
    return 0
