"""``mjx-bird sweep``: a grid or a seeded random sample of guidance, gait and path parameters,
every case one member of a sharded population; one row per case; resumable."""

from __future__ import annotations

import sys

from mjx_bird.cli.common import add_aero_arg, add_out_args, positive

SPEC_HELP = """spec (JSON object): "parameters" (required) maps a parameter to a list of values or
{"low": a, "high": b} (random) / {"low": a, "high": b, "num": n} (grid); "sample": grid or random;
"samples" (random: how many cases); "seed" (default 0); "seconds" (per case, default 1.0);
"chunk_size" (cases per batch, default 64); "morphology", "steps_per_degree", "eq5", "aero"
(paper or unsteady, default paper; --aero fills it in).
Parameters: start_speed (m/s), path (built-in or CSV, relative to the spec), frequency_hz, every
guidance gain (GuidanceGains) and follower gain (lookahead, z_lead)."""


def add_arguments(p) -> None:
    p.description = SPEC_HELP
    p.add_argument("--spec", required=True, help="the sweep's JSON spec (see above)")
    add_aero_arg(p, None, 'default, or the spec\'s "aero"; a spec naming another is refused')
    add_out_args(p, None, "output folder (required); a sweep of the same spec there is resumed")
    p.add_argument(
        "--max-chunks",
        type=positive(int, None, "--max-chunks"),
        default=None,
        help="stop after computing this many chunks (a rerun resumes)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument(
        "--force",
        action="store_true",
        help="run a sweep whose chunk needs more memory than one fly may use "
        "(flight.MAX_RECORD_BYTES, 4 GiB) or whose estimated time exceeds a day "
        "(sweep.MAX_WALL_S)",
    )


def run(args) -> int:
    from mjx_bird.cli.common import CliError
    from mjx_bird.runtime import parallel
    from mjx_bird.studies import sweep

    if not args.out:
        raise CliError("--out is required")
    # a bad spec (or one naming another --aero) fails here, before any folder is touched
    spec = sweep.load_spec(args.spec, args.aero)
    est = sweep.estimate(spec, force=args.force)  # memory and time: before anything is built
    if est["wall_s"] > 120 or est["chunk_bytes"] > 2**28:
        print(
            f"mjx-bird sweep: {est['cases']:,} cases x {est['steps_per_case']:,} steps, "
            f"~{est['chunk_bytes'] / 2**20:,.0f} MiB per chunk, roughly "
            f"{est['wall_s'] / 60:,.0f} min on one core",
            file=sys.stderr,
        )

    def say(msg: str) -> None:
        if not args.quiet and parallel.process_index() == 0:
            print(f"mjx-bird sweep: {msg}", file=sys.stderr, flush=True)

    try:
        s = sweep.run_sweep(
            spec, args.out, overwrite=args.overwrite, max_chunks=args.max_chunks, progress=say
        )
    except KeyboardInterrupt as e:
        raise KeyboardInterrupt(
            f"{' '.join(str(e).split()) or 'interrupted'}; the finished chunks are in "
            f"{args.out}/, the same command resumes"
        ) from None
    if parallel.process_index() == 0:
        if s["complete"]:
            print(
                f"{s['n_cases']} cases ({s['chunks_computed']} chunks computed, "
                f"{s['chunks_reused']} reused) in {s['wall_time_s']:.1f} s on {s['devices']} "
                f"device(s); wrote {args.out}/results.csv"
            )
        else:
            print(
                f"stopped after {s['chunks_computed']} chunks (--max-chunks); "
                f"{s['chunks_reused'] + s['chunks_computed']} of {s['n_chunks']} done in "
                f"{args.out}/, the same command resumes"
            )
    return 0
