"""``mjx-bird optimize``: gradient-based wingbeat optimisation against the GA and CMA-ES, the
memory of its backward pass, and gradient tuning of the guidance gains.

Writes summary.json, comparison.csv/.md, traces.csv, trajectories.csv and
error_vs_evaluations.png (and memory.csv/.md, tuning_path.csv, tracking_before_after.csv/.md
with --memory and --tune-guidance) into --out.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Sequence

import numpy as np

from mjx_bird.cli.common import (
    add_aero_arg,
    add_options,
    add_out_args,
    default_of,
    finite,
    opt,
    positive,
    seed_arg,
)
from mjx_bird.grad.baselines import CMAConfig
from mjx_bird.grad.guidance_tuning import TuneConfig
from mjx_bird.grad.loss import REMAT_MODES, Problem
from mjx_bird.grad.optimize import OPTIMIZERS, OptimizeConfig
from mjx_bird.io import writers

SUMMARY_NOTES = {
    "evaluation": "one evaluation = one vehicle advanced one degree; a gradient step "
    "= forward + backward rollout = 2 x 360 per wingbeat",
    "loss": "mean over degrees of |com - desired|^2 (m^2); the GA's per-degree "
    "fitness is that / 3 (mean over x, y, z)",
}


#: The options of ``mjx-bird optimize``, in --help order (``common.add_options``); defaults from
#: Problem, OptimizeConfig, CMAConfig and TuneConfig.
OPTIONS = (
    opt(
        "--wingbeats",
        type=positive(int, 20, "--wingbeats"),
        default=default_of(Problem, "wingbeats"),
        help="horizon in wingbeats, 360 degrees each (default %(default)s)",
    ),
    opt(
        "--steps",
        type=positive(int, 100_000, "--steps"),
        default=default_of(OptimizeConfig, "steps"),
        help="gradient steps (default %(default)s)",
    ),
    opt(
        "--optimizer",
        default=default_of(OptimizeConfig, "optimizer"),
        help=f"one of {', '.join(OPTIMIZERS)} (default %(default)s)",
    ),
    opt(
        "--lr",
        type=positive(float, 1e3, "--lr"),
        default=default_of(OptimizeConfig, "learning_rate"),
        help="learning rate in z units (default %(default)s; lbfgs: 1)",
    ),
    opt(
        "--clip-norm",
        type=positive(float, 1e6, "--clip-norm"),
        default=default_of(OptimizeConfig, "clip_norm"),
        help="clip_by_global_norm of the gradient of the normalised loss (default %(default)g)",
    ),
    opt(
        "--remat",
        "--checkpoint",
        dest="remat",
        default=default_of(OptimizeConfig, "remat"),
        help=f"rematerialisation of the backward pass: one of {', '.join(REMAT_MODES)} "
        "(default %(default)s)",
    ),
    opt(
        "--segment-degrees",
        type=positive(int, 7200, "--segment-degrees"),
        default=default_of(OptimizeConfig, "segment_degrees"),
        help="segment length of --remat nested",
    ),
    opt(
        "--init-std",
        type=finite("--init-std", 0.0, 10.0),
        default=default_of(OptimizeConfig, "init_std"),
        help="z0 ~ N(0, std) (default %(default)g: genes at the centre of their ranges)",
    ),
    opt(
        "--seed",
        type=seed_arg,
        default=default_of(OptimizeConfig, "seed"),
        help="seed of z0 and of the GA / CMA-ES baselines",
    ),
    lambda p: add_out_args(p, os.path.join("runs", "optimize")),
    opt(
        "--start-speed",
        type=finite("--start-speed", 0.0, 30.0),
        default=default_of(Problem, "start_speed"),
        help="start state forward speed, m/s (default %(default)g)",
    ),
    opt(
        "--delta",
        type=finite("--delta", 0.0, 1.0),
        default=default_of(Problem, "delta"),
        help="cosine reference Delta (default %(default)s)",
    ),
    add_aero_arg,
    opt(
        "--compare",
        action="store_true",
        help="also run the baselines: whole-wingbeat CMA-ES and the per-degree GA / CMA-ES",
    ),
    opt(
        "--cma-population",
        type=positive(int, 4096, "--cma-population", lower=2),
        default=default_of(CMAConfig, "population_size"),
        help="whole-wingbeat CMA-ES P (default %(default)s)",
    ),
    opt(
        "--cma-generations",
        type=positive(int, 10_000, "--cma-generations"),
        default=default_of(CMAConfig, "generations"),
        help="whole-wingbeat CMA-ES G (default %(default)s)",
    ),
    opt(
        "--ga-settings",
        default="16x5",
        help="per-degree searches, comma-separated PxG (population x generations; default "
        "%(default)s)",
    ),
    opt(
        "--per-degree",
        default="paper_ga,cma_es",
        help="per-degree optimisers of mjx_bird.ga, comma-separated ('' for none)",
    ),
    opt(
        "--memory",
        action="store_true",
        help="measure backward-pass memory with and without rematerialisation (subprocesses)",
    ),
    opt("--memory-wingbeats", default="1,2", help="horizons of --memory (default %(default)s)"),
    opt(
        "--tune-guidance",
        action="store_true",
        help="tune guidance gains by gradients, then track the paper's paths before/after (slow)",
    ),
    opt(
        "--tune-gains",
        default=",".join(default_of(TuneConfig, "gains")),
        help="gains to tune, comma-separated",
    ),
    opt(
        "--tune-steps",
        type=positive(int, 10_000, "--tune-steps"),
        default=default_of(TuneConfig, "steps"),
        help="Adam steps of --tune-guidance (default %(default)s)",
    ),
    opt(
        "--tune-seconds",
        type=positive(float, 600.0, "--tune-seconds"),
        default=default_of(TuneConfig, "seconds"),
        help="tuning flight, s (default %(default)g)",
    ),
    opt(
        "--tune-window",
        type=finite("--tune-window", 0.0, 600.0),
        default=default_of(TuneConfig, "window_s") or 0.0,
        help="truncated back-propagation window, s (default %(default)g = the whole flight)",
    ),
    opt(
        "--tune-lr",
        type=positive(float, 10.0, "--tune-lr"),
        default=default_of(TuneConfig, "learning_rate"),
        help="Adam rate on log-gains (default %(default)s)",
    ),
    opt("--no-tracking", action="store_true", help="--tune-guidance without the tracking flights"),
    opt("--skip-optimize", action="store_true", help="skip the wingbeat optimisation"),
)


def add_arguments(parser):
    """Options of ``mjx-bird optimize`` (``OPTIONS``)."""
    add_options(parser, OPTIONS)
    return parser


def physics(args):
    """The ``mjcf.Physics`` every flight of the run flies: the default one on the --aero model."""
    from mjx_bird.physics import mjcf

    return mjcf.Physics(aero=args.aero)


def _ga_settings(text: str) -> list[tuple[int, int]]:
    try:
        out = [tuple(int(v) for v in x.lower().split("x")) for x in text.split(",") if x]
    except ValueError:
        raise ValueError(f"--ga-settings must look like 16x5,32x10; got {text!r}") from None
    if any(len(t) != 2 or not 2 <= t[0] <= 4096 or not 1 <= t[1] <= 10_000 for t in out):
        raise ValueError("--ga-settings: each PxG needs P in [2, 4096] and G in [1, 10000]")
    return out


def _memory_wingbeats(text: str) -> list[int]:
    try:
        out = [int(x) for x in text.split(",") if x]
    except ValueError:
        raise ValueError(f"--memory-wingbeats must look like 1,2; got {text!r}") from None
    if any(not 1 <= w <= 20 for w in out):
        raise ValueError("--memory-wingbeats: each horizon must be in [1, 20] wingbeats")
    return out


def settings(args) -> dict:
    """The validated configs of ``args`` (raises ValueError naming the bad option)."""
    from mjx_bird.ga import OPTIMIZERS as GA_OPT

    problem = Problem(wingbeats=args.wingbeats, start_speed=args.start_speed, delta=args.delta)
    problem.validate()
    opt_config = OptimizeConfig(
        steps=args.steps,
        optimizer=args.optimizer,
        learning_rate=args.lr,
        clip_norm=args.clip_norm,
        remat=args.remat,
        segment_degrees=args.segment_degrees,
        init_std=args.init_std,
        seed=args.seed,
    )
    opt_config.validate()
    if opt_config.remat == "nested" and problem.n_degrees % args.segment_degrees:
        raise ValueError(f"--segment-degrees must divide {problem.n_degrees}")
    cma = CMAConfig(args.cma_population, args.cma_generations, seed=args.seed)
    if cma.population_size < 2 or cma.generations < 1:
        raise ValueError("--cma-population must be >= 2 and --cma-generations >= 1")
    per_degree = [s for s in args.per_degree.split(",") if s]
    bad = [s for s in per_degree if s not in GA_OPT]
    if bad:
        raise ValueError(f"--per-degree: unknown {bad}; choose from {', '.join(GA_OPT)}")
    tune = TuneConfig(
        gains=tuple(x for x in args.tune_gains.split(",") if x),
        steps=args.tune_steps,
        seconds=args.tune_seconds,
        window_s=args.tune_window or None,
        learning_rate=args.tune_lr,
    )
    tune.validate()
    return {
        "problem": problem,
        "opt": opt_config,
        "cma": cma,
        "per_degree": per_degree,
        "ga_settings": _ga_settings(args.ga_settings),
        "tune": tune,
        "memory_wingbeats": _memory_wingbeats(args.memory_wingbeats),
    }


def _log(msg: str) -> None:
    print(msg, flush=True)


def write_traces(out: str, results: Sequence, desired) -> None:
    """traces.csv (each method's iterations) and trajectories.csv (desired and flown mass
    centre after every degree) in ``out``."""
    writers.write_rows(
        os.path.join(out, "traces.csv"),
        ["method", "iteration", "evaluations", "loss_m2", "best_loss_m2", "run_s"],
        (
            [r.method, i, t.evaluations[i], t.loss[i], t.best[i], t.wall_s[i]]
            for r in results
            for t in [r.trace]
            for i in range(len(t.loss))
        ),
    )
    writers.write_rows(
        os.path.join(out, "trajectories.csv"),
        ["degree", "desired_x_m", "desired_y_m", "desired_z_m"]
        + [f"{r.method}:{a}" for r in results for a in ("x_m", "y_m", "z_m")],
        (
            [d, *map(float, desired[d])]
            + [float(v) for r in results for v in (r.com[d] if d < len(r.com) else (math.nan,) * 3)]
            for d in range(len(desired))
        ),
    )


class _Run:
    """One ``mjx-bird optimize``: its summary.json, rewritten after every stage."""

    def __init__(self, args, bird, cfg, folder):
        from mjx_bird.io import runinfo

        self.args, self.bird, self.cfg, self.out = args, bird, cfg, args.out
        self.folder, self.t0 = folder, time.time() - 1.0  # mtime resolution
        self.summary = {
            "command": "optimize",
            "settings": vars(args).copy(),
            "versions": runinfo.package_versions(),
            **SUMMARY_NOTES,
        }

    def save(self) -> None:
        """summary.json, listing the files this run has written so far (its manifest)."""
        for name in os.listdir(self.out):
            path = os.path.join(self.out, name)
            if not name.startswith(".") and os.path.isfile(path):
                if os.path.getmtime(path) >= self.t0:
                    self.folder.file(name)
        self.folder.finish(self.summary)

    def write_results(self, results, desired) -> list[dict]:
        from mjx_bird.grad.loss import cosine_genes
        from mjx_bird.grad.optimize import describe, table_rows
        from mjx_bird.viz import plots

        problem, s = self.cfg["problem"], self.summary
        title = (
            f"{problem.wingbeats} wingbeat(s), cosine reference Delta={problem.delta}, "
            f"start {problem.start_speed:g} m/s"
        )
        rows = table_rows(results, desired)
        writers.write_table(self.out, rows, "comparison")
        write_traces(self.out, results, desired)
        s["comparison"] = rows
        s["plot"] = plots.error_vs_evaluations(
            self.out,
            [
                (
                    f"{r.method}, {describe(r)}",
                    r.trace.evaluations,
                    r.trace.best,
                    r.note,
                    len(r.com),
                )
                for r in results
            ],
            title,
        )
        ref_genes = np.asarray(cosine_genes(self.bird, problem.cosine_params()))
        whole = [r for r in results if r.search == "whole-wingbeat"]
        s["genes_rad"] = {r.method: np.asarray(r.genes).tolist() for r in whole}
        s["reference_genes_rad"] = ref_genes.tolist()
        s["max_gene_distance_to_reference_rad"] = {
            r.method: float(np.max(np.abs(np.asarray(r.genes) - ref_genes))) for r in whole
        }
        self.save()
        return rows

    def wingbeat(self) -> None:
        from mjx_bird.grad.baselines import compare
        from mjx_bird.grad.loss import reference, start_state
        from mjx_bird.grad.optimize import optimize

        args, cfg, bird = self.args, self.cfg, self.bird
        if args.compare:
            cmp = compare(
                bird,
                cfg["problem"],
                cfg["opt"],
                cfg["cma"],
                cfg["ga_settings"],
                cfg["per_degree"],
                args.seed,
                _log,
                on_result=self.write_results,
            )
            results, desired = cmp["results"], cmp["desired"]
            self.summary["cosine_reference"] = {
                "run_s": cmp["reference_run_s"],
                "compile_s": cmp["reference_compile_s"],
                "evaluations": len(desired),
            }
        else:
            state = start_state(bird, cfg["problem"])
            desired, _, _ = reference(bird, state, cfg["problem"])
            results = [
                optimize(
                    bird,
                    state,
                    desired,
                    cfg["opt"],
                    callback=lambda k, i: k % 10 or _log(f"  step {k}: loss {i['loss']:.4g} m^2"),
                )
            ]
        for r in self.write_results(results, desired):
            _log(
                f"{r['method']:28s} {r['settings']:40s} {r['evaluations']:>9,} evals "
                f"{r['run_s']:8.1f} s  rms {r['rms_error_m']:.4g} m  "
                f"final {r['final_error_m']:.4g} m"
            )

    def memory(self) -> None:
        from mjx_bird.grad.memory import memory_report

        _log("memory: value-and-gradient per horizon and rematerialisation mode (subprocesses)")
        mem = memory_report(
            self.cfg["memory_wingbeats"],
            REMAT_MODES,
            self.args.segment_degrees,
            aero=self.bird.physics.aero,
        )
        self.summary["memory"] = mem
        writers.write_table(self.out, mem, "memory")
        self.save()
        for m in mem:
            _log(
                f"  {m['wingbeats']} wingbeat(s) {m['remat']:6s}: residuals "
                f"{m['residual_bytes'] / 2**20:.2f} MiB, XLA temp "
                f"{m['xla_temp_bytes'] / 2**20:.2f} MiB, run RSS increase "
                f"{(m['rss_increase_run_bytes'] or 0) / 2**20:.1f} MiB"
            )

    def guidance(self) -> None:
        from mjx_bird.grad.guidance_tuning import tune_guidance

        _log("guidance tuning")
        tuned = tune_guidance(
            self.bird,
            self.cfg["tune"],
            callback=lambda k, i: _log(
                f"  step {k}: loss {i['loss']:.4g} m^2, grad {np.round(i['grad'], 4)}"
            ),
        )
        g = {k: v for k, v in tuned.items() if k not in ("gains", "follower", "points")}
        g["tuned_gains"] = {k: float(v) for k, v in tuned["gains"].__dict__.items()}
        g["tuned_follower"] = {k: float(v) for k, v in tuned["follower"].__dict__.items()}
        self.summary["guidance"] = g
        writers.write_path_csv(os.path.join(self.out, "tuning_path.csv"), tuned["points"])
        self.save()
        _log(
            f"  {tuned['before']} -> {tuned['after']}; loss {tuned['loss_before_m2']:.4g}"
            f" -> {tuned['loss_after_m2']:.4g} m^2"
        )
        if not self.args.no_tracking:
            self.tracking(tuned)

    def tracking(self, tuned: dict) -> None:
        from mjx_bird.runs.tracking import tracking_before_after

        rows = tracking_before_after(self.bird, tuned)
        self.summary["guidance"]["tracking"] = rows
        writers.write_table(self.out, rows, "tracking_before_after")
        self.save()
        for r in rows:
            _log(
                f"  {r['path']:16s} {r['gains']:8s} "
                + (
                    "crashed"
                    if r["crashed"]
                    else f"mean {r['mean_error_3d_m']:.3f} m, max {r['max_error_3d_m']:.3f}"
                    f" m, reached {r['n_reached']}/{r['n_points']}"
                )
            )


def run(args) -> int:
    from mjx_bird.io.runfolder import RunFolder
    from mjx_bird.physics import model

    cfg = settings(args)
    folder = RunFolder(args.out, "optimize", overwrite=args.overwrite)
    r = _Run(args, model.build(physics=physics(args)).bird, cfg, folder)
    if not args.skip_optimize:
        r.wingbeat()
    if args.memory:
        r.memory()
    if args.tune_guidance:
        r.guidance()
    _log(f"wrote {args.out}")
    return 0
