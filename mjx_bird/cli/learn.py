"""``mjx-bird learn``: train the evolved guidance (``cosine.policy``, a residual on the cascade)
with an evosax strategy; writes policy.npz + policy.json, the training curve and checkpoints.
``--resume`` continues a killed run from its checkpoint and ends as the uninterrupted run
would."""

from __future__ import annotations

import json
import os
import sys

from mjx_bird.cli.common import (
    CliError,
    add_aero_arg,
    add_options,
    opt,
    positive,
    seed_arg,
)
from mjx_bird.studies.learn import LIMITS, LearnConfig

#: The settings a run stores (learn.json) and --resume reads back: flag -> config field.
FIELDS = {
    "strategy": "strategy",
    "population": "population",
    "generations": "generations",
    "episodes": "episodes",
    "episode_seconds": "episode_s",
    "sigma": "sigma",
    "seed": "seed",
    "aero": "aero",
}


def _bounded(kind, name: str, field: str):
    lo, hi = LIMITS[field]
    return positive(kind, hi, name, lower=lo)


def add_arguments(p) -> None:
    d = LearnConfig()
    add_options(
        p,
        (
            opt("--out", required=True, help="output folder of the run"),
            opt(
                "--strategy",
                default=None,
                help=f"an evosax algorithm by name, any letter case (default {d.strategy}; "
                "Open_ES needs an even --population)",
            ),
            opt(
                "--population",
                type=_bounded(int, "--population", "population"),
                default=None,
                help=f"members per generation, {LIMITS['population'][0]}-"
                f"{LIMITS['population'][1]} (default {d.population})",
            ),
            opt(
                "--generations",
                type=_bounded(int, "--generations", "generations"),
                default=None,
                help=f"generations (default {d.generations}; with --resume the run may be "
                "extended)",
            ),
            opt(
                "--episodes",
                type=_bounded(int, "--episodes", "episodes"),
                default=None,
                help=f"episodes every member flies per generation, {LIMITS['episodes'][0]}-"
                f"{LIMITS['episodes'][1]} (default {d.episodes})",
            ),
            opt(
                "--episode-seconds",
                type=_bounded(float, "--episode-seconds", "episode_s"),
                default=None,
                help=f"simulated seconds of an episode, s (default {d.episode_s:g})",
            ),
            opt(
                "--sigma",
                type=positive(float, 1.0, "--sigma"),
                default=None,
                help=f"the strategy's first search step in weight units, (0, 1] (default "
                f"{d.sigma:g})",
            ),
            opt("--seed", type=seed_arg, default=None, help=f"random seed (default {d.seed})"),
            opt("--resume", action="store_true", help="continue the run in --out"),
            opt("--overwrite", action="store_true", help="replace a learn run in --out"),
            opt("--quiet", action="store_true", help="no progress bar"),
        ),
    )
    add_aero_arg(p)
    p.set_defaults(aero=None)


def _settings(args) -> dict:
    """The run's settings: the stored ones with --resume (a flag given must agree, except
    --generations, which may extend the run), else the flags over the defaults."""
    given = {f: getattr(args, a) for a, f in FIELDS.items() if getattr(args, a) is not None}
    path = os.path.join(args.out, "learn.json")
    if not args.resume:
        return given
    if not os.path.isfile(path):
        raise CliError(f"--resume: {args.out} holds no learn run (no learn.json)")
    try:
        with open(path) as f:
            stored = json.load(f)["settings"]
        if not isinstance(stored, dict):
            raise ValueError("its settings are not an object")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CliError(f"--resume: {path} unreadable ({' '.join(str(e).split())})") from None
    for k, v in given.items():
        if k != "generations" and stored.get(k) != v:
            flag = next(a for a, f in FIELDS.items() if f == k).replace("_", "-")
            raise CliError(f"--{flag} {v} differs from the resumed run's {stored.get(k)}")
    return {**stored, **({"generations": given["generations"]} if "generations" in given else {})}


def _config(settings: dict) -> LearnConfig:
    from mjx_bird.ga.config import canonical_optimizer

    s = dict(settings)
    if "strategy" in s:
        try:
            s["strategy"] = canonical_optimizer(s["strategy"])
        except ValueError:
            s["strategy"] = None
        if s["strategy"] in (None, "paper_ga"):
            from evosax.algorithms import algorithms

            raise CliError(
                f"--strategy must be an evosax algorithm ({', '.join(algorithms)}), "
                f"got {settings['strategy']!r}"
            )
    try:
        return LearnConfig(**s).validate()
    except ValueError as e:
        raise CliError(str(e)) from None


def run(args) -> int:
    import dataclasses

    from mjx_bird.io import writers
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import model
    from mjx_bird.physics.mjcf import Physics
    from mjx_bird.physics.morphology import preset
    from mjx_bird.studies import learn

    settings = _settings(args)
    config = _config(settings)
    ckpt = os.path.join(args.out, "checkpoint.npz")
    if args.resume and not os.path.isfile(ckpt):
        raise CliError(f"--resume: {args.out} holds no checkpoint.npz to continue")
    if not args.resume and os.path.exists(ckpt) and not args.overwrite:
        raise CliError(
            f"--out {args.out} holds a learn run; continue it with --resume, or pass --overwrite"
        )
    folder = RunFolder(args.out, "learn", overwrite=args.overwrite)
    stored = {k: getattr(config, k) for k in FIELDS.values()}
    planned = ["learn.json", *learn.OUTPUTS]
    writers.write_json(
        folder.file("learn.json"), {"command": "learn", "settings": stored, "files": planned}
    )
    phys = dataclasses.replace(Physics(), aero=config.aero)
    bird = model.build(preset(config.morphology), phys).bird
    print(
        f"mjx-bird learn: {config.strategy}, population {config.population} x "
        f"{config.episodes} episodes of {config.episode_s:g} s, {config.generations} "
        f"generations, {config.spec.n_params} weights; compiling (~1-3 min)...",
        file=sys.stderr,
    )
    flags = " ".join(f"--{a.replace('_', '-')} {stored[f]}" for a, f in FIELDS.items())
    meta = {"command": f"mjx-bird learn --out {args.out} {flags}"}
    summary = learn.train(bird, config, args.out, args.resume, not args.quiet, meta)
    for name in summary["files"]:
        folder.file(name)
    folder.finish({k: v for k, v in summary.items() if k != "files"} | {"settings": stored})
    last = summary["last"]
    print(
        json.dumps(
            {
                "generations": summary["generations"],
                "wall_time_s": summary["wall_time_s"],
                "mean_policy": last.get("mean_policy"),
                "cascade": last.get("cascade"),
            },
            indent=2,
        )
    )
    print(f"wrote {args.out}/policy.npz")
    return 0
