"""``mjx-bird ga``: Algorithm 5.1 against the cosine generator on the same flight (Sec. 5.3).

The desired positions are, in order of preference:

- ``--reference DIR/record.npz --start-time T``: a recorded cosine flight (``mjx-bird fly`` or
  ``mjx-bird track``, the paper's Fig. 18 reference): the GA starts from the recorded state at the
  first degree boundary at or after T and wants the recorded mass centre after every degree;
- ``--waypoints FILE``: (n, 3) positions, one per degree, from ``--start`` or the default start;
- otherwise the open-loop cosine generator (``--delta``) flown from the start state.

The search is the receding-horizon GA by default (``search.SearchConfig``); ``--literal`` runs
Algorithm 5.1 as printed (horizon 1, fixed mutation step, no elite). Writes to ``--out``:

- ``record.npz`` and ``model.xml``: the flight the GA committed, step by step (the format of
  ``mjx-bird fly``; replays in C MuJoCo, renders with ``mjx-bird render``), on the reference's clock;
- ``per_degree.csv``: best fitness (m^2), evaluations, generations, desired and reached position,
  best genes;
- ``trajectory.csv`` and ``trajectory.png``: the GA's trajectory beside the reference, error (m);
- ``summary.json``: settings, seed, versions, costs of both methods in evaluations and in
  simulated degrees, wall times, their ratios next to the paper's 1e5, position error,
  projected paper-scale wall time;
- ``settings.json`` and ``checkpoint.npz`` (every degree): ``--resume DIR`` continues a killed
  run and ends as the uninterrupted run would (same seed, same results).

Bad settings give a one-line error and exit code 2; a folder holding another GA run is refused
unless ``--resume`` or ``--overwrite``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
import os
import platform
import subprocess
import sys
import time

import numpy as np

from mjx_bird.ga.algorithm import GENE_LAYOUTS, STEP_ADAPTATIONS
from mjx_bird.ga.evaluate import SCORES
from mjx_bird.ga.search import ALIASES, SearchConfig

#: The paper's figures (Sec. 5.3): GA 100 individuals x 1000 generations x 360 degrees.
PAPER_POPULATION, PAPER_GENERATIONS = 100, 1000
PAPER_GA_EVALUATIONS = PAPER_POPULATION * PAPER_GENERATIONS * 360  # 3.6e7
PAPER_COSINE_EVALUATIONS = 360
PAPER_RATIO = PAPER_GA_EVALUATIONS / PAPER_COSINE_EVALUATIONS  # 1e5

_TRACE = SearchConfig()
#: Defaults of the settings (None on the command line = not given, so --resume can tell).
DEFAULTS = {
    "wingbeats": 1,
    "population": _TRACE.population_size,
    "generations": _TRACE.generations,
    "seed": 0,
    "optimizer": _TRACE.optimizer,
    "elitism": _TRACE.elitism,
    "horizon": _TRACE.horizon_degrees,
    "score": _TRACE.score,
    "step": _TRACE.step,
    "genes": _TRACE.genes,
    "reevaluate": _TRACE.reevaluate,
    "tolerance": _TRACE.tolerance,
    "literal": False,
    "crossover_rate": None,  # None: the optimiser's default (PaperGA: 0.8)
    "mutation_rate": None,  # PaperGA: 1/18
    "mutation_scale": None,  # PaperGA: 0.1 of the range (the first step when self-adaptive)
    "selection_pressure": None,  # PaperGA: 1.5
    "start_speed": 7.0,  # m/s, forward speed of the start state
    "start": None,  # npz with qpos, qvel (and theta) of the start state
    "delta": 0.3,  # cosine reference: Delta of both wings
    "delta_tail": 0.0,  # cosine reference: Delta of the tail
    "waypoints": None,  # csv/npy (n, 3) m, desired positions instead of the reference
    "reference": None,  # record.npz of a cosine flight: start state and desired positions
    "start_time": None,  # s, where the GA starts in --reference (default: its first step)
    "align": "degree",  # --reference: start at a degree boundary or at a wingbeat's start
}
_OPT_PARAMS = ("crossover_rate", "mutation_rate", "mutation_scale", "selection_pressure")
#: What --literal sets (Algorithm 5.1 as printed), from ``SearchConfig.literal``.
_LITERAL = SearchConfig.literal()
LITERAL = {
    "horizon": _LITERAL.horizon_degrees,
    "score": _LITERAL.score,
    "step": _LITERAL.step,
    "elitism": _LITERAL.elitism,
    "reevaluate": _LITERAL.reevaluate,
}
_OUTPUTS = (
    "settings.json",
    "checkpoint.npz",
    "per_degree.csv",
    "trajectory.csv",
    "trajectory.png",
    "summary.json",
    "record.npz",
    "model.xml",
)


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``ga`` subcommand's options to ``parser``."""
    a = parser.add_argument
    d = DEFAULTS
    a("--wingbeats", type=int, help="wingbeats to search, 360 degrees each (default 1)")
    a(
        "--population",
        type=int,
        help=f"individuals P per generation, >= 2 (default {d['population']})",
    )
    a(
        "--generations",
        type=int,
        help=f"generations G per degree, >= 1 (default {d['generations']}; paper 1000)",
    )
    a("--seed", type=int, help="random seed, in [0, 2**31) (default 0)")
    a(
        "--optimizer",
        help=f"paper_ga (default), {', '.join(ALIASES)}, or any evosax algorithm by name "
        "(e.g. CMA_ES, SAMR_GA, xNES; see evosax.algorithms.algorithms)",
    )
    a("--out", help="output folder (default runs/ga, or the --resume folder)")
    a("--resume", metavar="DIR", help="continue the run whose checkpoint is in DIR")
    a("--overwrite", action="store_true", help="replace another GA run's files in --out")
    a(
        "--elitism",
        type=int,
        help=f"paper_ga: best individuals kept unchanged (default {d['elitism']}; 0 = paper)",
    )
    a(
        "--horizon",
        type=int,
        help=f"degrees each individual is flown and scored over, in [1, 360] "
        f"(default {d['horizon']}; 1 = Algorithm 5.1)",
    )
    a("--score", choices=SCORES, help=f"horizon error summed or at its end (default {d['score']})")
    a(
        "--step",
        choices=STEP_ADAPTATIONS,
        help=f"paper_ga mutation step: the paper's fixed one or self-adaptive (default {d['step']})",
    )
    a(
        "--genes",
        choices=GENE_LAYOUTS,
        help="mirrored: the paper's 18 genes; asymmetric: 30, each wing its own (turns) "
        f"(default {d['genes']})",
    )
    a(
        "--reevaluate",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="re-score the carried population at the start of every degree (default on)",
    )
    a(
        "--tolerance",
        type=float,
        help="m: stop a degree's generations once the best RMS error over the horizon is below "
        "it, in [0, 10) (default 0: always G)",
    )
    a(
        "--literal",
        action="store_const",
        const=True,
        help="Algorithm 5.1 as printed: --horizon 1 --score end --step fixed --elitism 0 "
        "--no-reevaluate (its fitness cannot tell genes apart: see the README)",
    )
    a("--crossover-rate", type=float, help="in [0, 1] (paper_ga default 0.8)")
    a("--mutation-rate", type=float, help="paper_ga: per-gene rate in [0, 1] (default 1/18)")
    a(
        "--mutation-scale",
        type=float,
        help="paper_ga: (first) step std / gene range, in [0, 1] (default 0.1)",
    )
    a("--selection-pressure", type=float, help="paper_ga: linear ranking s in [1, 2] (default 1.5)")
    a(
        "--reference",
        metavar="RECORD",
        help="record.npz of a cosine flight (mjx-bird fly/track): start state and desired positions",
    )
    a(
        "--start-time",
        type=float,
        help="s: with --reference, start at the first degree boundary at or after it (default: "
        "the record's start)",
    )
    a(
        "--align",
        choices=("degree", "wingbeat"),
        help="with --reference: start at the first degree boundary (default) or the first "
        "wingbeat start at or after --start-time",
    )
    a("--start-speed", type=float, help="start state forward speed, m/s (default 7)")
    a("--start", metavar="NPZ", help="start state: npz with qpos, qvel (and theta, rad)")
    a("--delta", type=float, help="cosine reference Delta of both wings, in (0, 1] (default 0.3)")
    a("--delta-tail", type=float, help="cosine reference Delta of the tail, in [0, 1] (default 0)")
    a(
        "--waypoints",
        metavar="FILE",
        help="desired positions (n, 3) m, .csv or .npy, one per degree",
    )
    a("--no-progress", action="store_true", help="no progress bar")
    return parser


# ---------------------------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------------------------


def _given(args) -> dict:
    return {k: getattr(args, k) for k in DEFAULTS if getattr(args, k, None) is not None}


def _check_out(out: str, overwrite: bool) -> None:
    """Refuse a folder that holds another GA run (unless ``overwrite``) or that is not a
    folder; ``--resume`` is the way to continue one."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out} exists and is not a folder")
    found = [f for f in _OUTPUTS if os.path.exists(os.path.join(out, f))]
    if found and not overwrite:
        raise ValueError(
            f"--out {out} holds another GA run ({', '.join(found[:3])}); continue it with "
            "--resume, or pass --overwrite to replace it"
        )


def resolve_settings(args) -> tuple[dict, str, str | None]:
    """(settings, out dir, resume dir) from the arguments; with --resume the stored settings,
    which given options must match. ValueError on a bad or conflicting setting."""
    given = _given(args)
    resume = getattr(args, "resume", None)
    if resume:
        path = os.path.join(resume, "settings.json")
        if not os.path.exists(path):
            raise ValueError(f"--resume {resume}: no settings.json there (not a ga run folder)")
        try:
            with open(path) as f:
                settings = json.load(f)
        except (OSError, ValueError) as e:
            raise ValueError(f"--resume {resume}: settings.json unreadable ({e})") from None
        missing = sorted(set(DEFAULTS) - set(settings))
        if missing:
            raise ValueError(
                f"--resume {resume}: settings.json lacks {', '.join(missing)} (written by "
                "another version of mjx_bird); start the run again in a new folder"
            )
        for k, v in given.items():
            if settings.get(k) != v:
                raise ValueError(
                    f"--{k.replace('_', '-')} {v} differs from the resumed run's "
                    f"{settings.get(k)}; leave it out to resume"
                )
        out = getattr(args, "out", None) or resume
        if os.path.abspath(out) != os.path.abspath(resume):
            raise ValueError("--out must be the --resume folder (or left out)")
    else:
        if given.get("literal"):
            clash = sorted(k for k in LITERAL if k in given and given[k] != LITERAL[k])
            if clash:
                raise ValueError(f"--literal sets --{clash[0]} {LITERAL[clash[0]]}; leave it out")
            given = {**LITERAL, **given}
        settings = {**DEFAULTS, **given}
        out = getattr(args, "out", None) or os.path.join("runs", "ga")
        _check_out(out, bool(getattr(args, "overwrite", False)))
    check_settings(settings)
    return settings, out, resume


def search_config(settings: dict) -> SearchConfig:
    return SearchConfig(
        population_size=settings["population"],
        generations=settings["generations"],
        optimizer=settings["optimizer"],
        elitism=settings["elitism"] if settings["optimizer"] == "paper_ga" else 0,
        horizon_degrees=settings["horizon"],
        score=settings["score"],
        step=settings["step"],
        genes=settings["genes"],
        reevaluate=bool(settings["reevaluate"]),
        tolerance=float(settings["tolerance"]),
    )


def param_overrides(settings: dict) -> dict:
    return {k: settings[k] for k in _OPT_PARAMS if settings.get(k) is not None}


def _finite(settings: dict, key: str, lo: float, hi: float, lo_open=False) -> None:
    v = settings.get(key)
    if v is None:
        return
    ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"--{key.replace('_', '-')} must be in {left}{lo:g}, {hi:g}], got {v}")


def check_settings(settings: dict) -> None:
    """Raise ValueError (naming the allowed range) for a bad setting, before anything is built."""
    from mjx_bird.ga.search import canonical_optimizer

    canonical_optimizer(settings["optimizer"])
    if settings["population"] < 2 or settings["population"] > 100_000:
        raise ValueError(f"--population must be in [2, 100000], got {settings['population']}")
    if settings["generations"] < 1 or settings["generations"] > 100_000:
        raise ValueError(f"--generations must be in [1, 100000], got {settings['generations']}")
    if not 1 <= settings["wingbeats"] <= 1000:
        raise ValueError(f"--wingbeats must be in [1, 1000], got {settings['wingbeats']}")
    if not 0 <= settings["seed"] < 2**31:
        raise ValueError(f"--seed must be in [0, 2**31), got {settings['seed']}")
    for k in ("crossover_rate", "mutation_rate", "mutation_scale"):
        _finite(settings, k, 0.0, 1.0)
    _finite(settings, "selection_pressure", 1.0, 2.0)
    _finite(settings, "delta", 0.0, 1.0, lo_open=True)
    _finite(settings, "delta_tail", 0.0, 1.0)
    _finite(settings, "start_speed", 0.0, 30.0)
    _finite(settings, "tolerance", 0.0, 10.0)
    if settings["optimizer"] != "paper_ga":
        bad = [
            k
            for k in ("mutation_rate", "mutation_scale", "selection_pressure")
            if settings.get(k) is not None
        ]
        if bad:
            raise ValueError(f"--{bad[0].replace('_', '-')} applies to paper_ga only")
    if settings.get("reference"):
        if settings.get("waypoints") or settings.get("start"):
            raise ValueError(
                "--reference gives the start and the desired positions: leave out "
                "--waypoints and --start"
            )
    elif settings.get("start_time") is not None or settings.get("align") != "degree":
        raise ValueError("--start-time and --align apply to --reference only")
    search_config(settings).validate()


def load_waypoints(path: str) -> np.ndarray:
    """(n, 3) desired positions, m, from a .npy or a .csv (x, y, z columns; a header is skipped)."""
    if path.endswith(".npy"):
        w = np.load(path)
    else:
        try:
            w = np.loadtxt(path, delimiter=",", ndmin=2)
        except ValueError:
            w = np.loadtxt(path, delimiter=",", ndmin=2, skiprows=1)
    w = np.asarray(w, np.float32)
    if w.ndim != 2 or w.shape[1] != 3 or len(w) == 0:
        raise ValueError(f"--waypoints {path}: need an (n, 3) array of x, y, z in m, got {w.shape}")
    return w


def start_state(bird, settings: dict):
    """The start state: ``--start`` npz, else the perch pose moving forward at --start-speed."""
    from mjx_bird import sim

    if settings.get("start"):
        try:
            with np.load(settings["start"], allow_pickle=False) as z:
                theta = float(z["theta"]) if "theta" in z.files else 0.0
                qpos, qvel = z["qpos"], z["qvel"]
        except (OSError, ValueError, KeyError) as e:
            raise ValueError(
                f"--start {settings['start']}: not an npz with qpos, qvel ({e})"
            ) from None
        if qpos.shape != (bird.mx.nq,) or qvel.shape != (bird.mx.nv,):
            raise ValueError(
                f"--start {settings['start']}: qpos {qpos.shape} / qvel {qvel.shape}, need "
                f"({bird.mx.nq},) / ({bird.mx.nv},)"
            )
        return sim.init(bird, qpos=qpos, qvel=qvel, theta=theta)
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = settings["start_speed"]
    return sim.init(bird, qvel=qvel)


@dataclasses.dataclass
class Problem:
    """What the search gets (start, desired) and what it is compared with afterwards."""

    start: object  # sim.State
    desired: np.ndarray  # (m >= n, 3) m
    n_degrees: int
    ref_pos: np.ndarray  # (n, 3) m, the reference flight after each degree
    ref_times: np.ndarray  # (n,) s
    source: str  # what the reference is


def build_problem(bird, settings: dict) -> Problem:
    """The start state and desired positions of the settings (see the module docstring)."""
    from mjx_bird.record import load_record

    n = 360 * settings["wingbeats"]
    if settings.get("reference"):
        from mjx_bird.ga import reference

        rec, mj = load_record(settings["reference"])
        t0 = settings.get("start_time")
        t0 = float(rec["time"][0]) if t0 is None else t0
        ref = reference.from_record(
            bird, rec, mj, t0, n, source=settings["reference"], align=settings["align"]
        )
        return Problem(
            ref.start,
            ref.desired,
            n,
            ref.desired[:n],
            ref.times[:n],
            f"recorded flight {settings['reference']} from t = {float(ref.start.data.time):.4f} s",
        )
    start = start_state(bird, settings)
    if settings.get("waypoints"):
        w = load_waypoints(settings["waypoints"])
        return Problem(
            start, w, len(w), w, np.full(len(w), np.nan), f"waypoints {settings['waypoints']}"
        )
    return Problem(
        start, None, n, None, None, f"open-loop cosine generator, Delta = {settings['delta']}"
    )


def versions() -> dict:
    from importlib import metadata

    out = {"python": platform.python_version(), "platform": platform.platform()}
    for pkg in ("mjx_bird", "jax", "jaxlib", "mujoco", "mujoco-mjx", "evosax", "numpy", "flax"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        out["git_commit"] = (
            subprocess.run(
                ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
            ).stdout.strip()
            or None
        )
    except (OSError, subprocess.SubprocessError):
        out["git_commit"] = None
    return out


# ---------------------------------------------------------------------------------------------
# Outputs
# ---------------------------------------------------------------------------------------------


def _write_csv(path: str, header: list[str], rows) -> None:
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        w.writerows(rows)


def write_tables(out: str, res, ref_pos, ref_times, theta0_deg: float) -> None:
    n = res.degrees_done
    err = np.linalg.norm(res.com[:n] - ref_pos[:n], axis=1)
    genes = [f"gene_{i:02d}_rad" for i in range(res.genes.shape[1])]
    _write_csv(
        os.path.join(out, "per_degree.csv"),
        [
            "degree",
            "theta_deg",
            "time_s",
            "best_fitness_m2",
            "evaluations",
            "generations",
            "simulated_degrees",
            "desired_x_m",
            "desired_y_m",
            "desired_z_m",
            "ga_x_m",
            "ga_y_m",
            "ga_z_m",
        ]
        + genes,
        (
            [
                d,
                (theta0_deg + d) % 360.0,
                float(res.times[d]),
                float(res.fitness[d]),
                int(res.evaluations[d] + res.population_evaluations[d]),
                int(res.generations[d]),
                int(res.degrees[d]) + 1,
                *map(float, res.desired[d]),
                *map(float, res.com[d]),
                *map(float, res.genes[d]),
            ]
            for d in range(n)
        ),
    )
    _write_csv(
        os.path.join(out, "trajectory.csv"),
        [
            "degree",
            "time_s",
            "reference_x_m",
            "reference_y_m",
            "reference_z_m",
            "ga_x_m",
            "ga_y_m",
            "ga_z_m",
            "error_m",
        ],
        (
            [
                d,
                float(res.times[d]),
                *map(float, ref_pos[d]),
                *map(float, res.com[d]),
                float(err[d]),
            ]
            for d in range(n)
        ),
    )


def plot(out: str, res, ref_pos, ref_times, title: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = res.degrees_done
    ga, cos = res.com[:n], ref_pos[:n]
    deg = np.arange(n)
    fig, ax = plt.subplots(2, 2, figsize=(11, 8))
    ax[0, 0].plot(cos[:, 0], cos[:, 2], label="reference (desired)", lw=2)
    ax[0, 0].plot(ga[:, 0], ga[:, 2], "--", label="GA")
    ax[0, 0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0, 0].legend()
    ax[0, 1].plot(cos[:, 0], cos[:, 1], lw=2)
    ax[0, 1].plot(ga[:, 0], ga[:, 1], "--")
    ax[0, 1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    ax[1, 0].semilogy(deg, np.maximum(np.linalg.norm(ga - cos, axis=1), 1e-12))
    ax[1, 0].set(xlabel="degree of wingbeat", ylabel="|GA - reference| (m)", title="position error")
    ax[1, 1].semilogy(deg, np.maximum(res.fitness[:n], 1e-20))
    ax[1, 1].set(xlabel="degree of wingbeat", ylabel="best fitness (m^2)", title="per-degree best")
    fig.suptitle(title)
    fig.tight_layout()
    path = os.path.join(out, "trajectory.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# main
# ---------------------------------------------------------------------------------------------


def _error(msg: str) -> int:
    print(f"mjx-bird ga: error: {msg}", file=sys.stderr)
    return 2


def main(args) -> int:
    """Run the subcommand; returns the exit code (0 ok, 2 bad settings, 3 diverged)."""
    try:
        settings, out, resume = resolve_settings(args)
        if settings.get("waypoints"):
            load_waypoints(settings["waypoints"])
    except (ValueError, OSError) as e:
        return _error(str(e))

    import jax

    from mjx_bird import model, sim
    from mjx_bird.cosine.generator import CosineParams
    from mjx_bird.ga import search
    from mjx_bird.record import save_record

    try:
        bird = model.build().bird
        config = search_config(settings)
        params = search.optimizer_params(config, bird, **param_overrides(settings))
        problem = build_problem(bird, settings)
    except (ValueError, OSError, KeyError) as e:
        return _error(str(e))
    os.makedirs(out, exist_ok=True)
    if not resume:
        _write_json(os.path.join(out, "settings.json"), settings)

    n = problem.n_degrees
    cos_params = CosineParams.make(settings["delta"], delta_tail=settings["delta_tail"])
    # The cosine method from the same start over the same degrees, timed apart from its
    # compilation: the cost of the cosine generator (and the reference without --reference).
    ref_c, cos_compile_s = search.compiled(
        search.reference, {"n_degrees": n}, bird, problem.start, cos_params
    )
    t0 = time.perf_counter()
    ref = jax.block_until_ready(ref_c(bird, problem.start, cos_params))
    cos_run_s = time.perf_counter() - t0
    cos_evals = int(ref.evaluations)
    if problem.desired is None:
        try:
            sim.check(ref.final, "the cosine reference")
        except sim.SimulationDiverged as e:
            print(f"mjx-bird ga: {e}", file=sys.stderr)
            return 3
        problem.desired = problem.ref_pos = np.asarray(ref.positions)
        problem.ref_times = np.asarray(ref.times)

    ckpt = os.path.join(out, "checkpoint.npz")
    done = 0
    if resume:
        try:
            done = int(search.load_checkpoint(ckpt)["degree"])
        except (FileNotFoundError, KeyError, ValueError) as e:
            return _error(f"--resume {resume}: {e}")
    bar = None
    if not getattr(args, "no_progress", False):
        from tqdm import tqdm

        bar = tqdm(
            total=n,
            initial=done,
            unit="deg",
            desc=f"ga {settings['optimizer']}",
            dynamic_ncols=True,
        )
    session = {"evals": 0, "run_s": 0.0}

    def progress(d, info):
        session["evals"] += info["evaluations"]
        session["run_s"] += info["run_s"]
        if bar is not None:
            bar.update(1)
            rate = session["evals"] / max(session["run_s"], 1e-9)
            err = float(np.linalg.norm(info["result"].com[d] - problem.ref_pos[d]))
            bar.set_postfix_str(f"{rate:,.0f} eval/s, error {err:.3g} m")

    try:
        res = search.run_search(
            bird,
            problem.start,
            problem.desired,
            config,
            params,
            seed=settings["seed"],
            checkpoint=ckpt,
            resume=bool(resume),
            callback=progress,
            n_degrees=n,
        )
    except ValueError as e:
        return _error(str(e))
    except FileNotFoundError as e:
        return _error(f"--resume: {e}")
    except sim.SimulationDiverged as e:
        print(f"mjx-bird ga: {e}", file=sys.stderr)
        return 3
    finally:
        if bar is not None:
            bar.close()

    save_record(out, res.flight(), bird.xml)
    write_tables(
        out, res, problem.ref_pos, problem.ref_times, math.degrees(float(problem.start.theta))
    )
    title = (
        f"{settings['optimizer']} P={config.population_size} G={config.generations} "
        f"H={config.horizon_degrees} seed={settings['seed']} vs {problem.source}"
    )
    plot_path = plot(out, res, problem.ref_pos, problem.ref_times, title)
    summary = make_summary(
        settings, config, params, res, cos_evals, cos_run_s, cos_compile_s, problem, bird
    )
    _write_json(os.path.join(out, "summary.json"), summary)
    m = summary["measured"]
    print(
        f"GA {m['ga']['evaluations']:,} evaluations ({m['ga']['simulated_degrees']:,} simulated "
        f"degrees) in {m['ga']['run_s']:.1f} s; cosine {cos_evals} in {cos_run_s:.3f} s; "
        f"ratio {m['ratio']['evaluations']:.3g} (evaluations), "
        f"{m['ratio']['simulated_degrees']:.3g} (degrees), {m['ratio']['wall']:.3g} (wall; "
        f"paper {PAPER_RATIO:.0e}); error to the reference max {m['position_error_m']['max']:.3g} m, "
        f"mean {m['position_error_m']['mean']:.3g} m. Wrote {out} ({plot_path})"
    )
    return 0


def _write_json(path: str, obj) -> None:
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1, default=float)
    os.replace(tmp, path)


def make_summary(
    settings, config, params, res, cos_evals, cos_run_s, cos_compile_s, problem, bird
) -> dict:
    n = res.degrees_done
    ref_pos = problem.ref_pos
    err = np.linalg.norm(res.com[:n] - ref_pos[:n], axis=1)
    track = np.linalg.norm(res.com[:n] - res.desired[:n], axis=1)
    rate = res.ga_evaluations / max(res.run_s, 1e-12)
    wingbeats = n / 360.0
    cos_n = cos_evals * n / problem.n_degrees  # the cosine's cost over the degrees done
    return {
        "settings": settings,
        "reference": problem.source,
        "config": dataclasses.asdict(config),
        "optimizer_params": {
            f.name: np.asarray(getattr(params, f.name)).tolist() for f in dataclasses.fields(params)
        },
        "seed": settings["seed"],
        "versions": versions(),
        "physics": {
            "steps_per_degree": bird.physics.steps_per_degree,
            "timestep_s": bird.dt,
            "flap_frequency_hz": bird.physics.flap_frequency_hz,
        },
        "evaluation": (
            "one evaluation = one individual flown from the current state for horizon_degrees "
            "degrees and scored; GA evaluations = initial population + P x G per degree (+ P per "
            "degree with reevaluate; fewer generations where tolerance stopped a degree); "
            "simulated degrees = horizon_degrees per evaluation + 1 committed degree per degree; "
            "the paper's 3.6e7 counts only P x G x 360 at horizon 1. The cosine generator costs 1 "
            "evaluation = 1 simulated degree per degree"
        ),
        "complete": res.complete,
        "degrees": n,
        "sessions": res.sessions,
        "measured": {
            "ga": {
                "evaluations": res.ga_evaluations,
                "init_evaluations": res.init_evaluations,
                "generation_evaluations": res.generation_evaluations,
                "reevaluations": res.reevaluations,
                "failed_evaluations": res.failed,
                "simulated_degrees": res.simulated_degrees,
                "generations_run": int(np.sum(res.generations[:n])),
                "run_s": res.run_s,
                "compile_s": res.compile_s,
                "checkpoint_s": res.checkpoint_s,
                "evaluations_per_s": rate,
                "simulated_degrees_per_s": res.simulated_degrees / max(res.run_s, 1e-12),
                "evaluations_per_wingbeat": res.ga_evaluations / wingbeats,
                "simulated_degrees_per_wingbeat": res.simulated_degrees / wingbeats,
            },
            "cosine": {
                "evaluations": cos_evals,
                "simulated_degrees": cos_evals,
                "run_s": cos_run_s,
                "compile_s": cos_compile_s,
                "evaluations_per_wingbeat": 360,
            },
            "ratio": {
                "evaluations": res.ga_evaluations / max(cos_n, 1e-12),
                "generation_evaluations": res.generation_evaluations / max(cos_n, 1e-12),
                "simulated_degrees": res.simulated_degrees / max(cos_n, 1e-12),
                "wall": res.run_s / max(cos_run_s * n / problem.n_degrees, 1e-12),
                "paper": PAPER_RATIO,
            },
            "position_error_m": {
                "mean": float(np.mean(err)) if n else None,
                "rms": float(np.sqrt(np.mean(err**2))) if n else None,
                "max": float(np.max(err)) if n else None,
                "final": float(err[-1]) if n else None,
            },
            "tracking_error_m": {
                # GA against its desired positions (the reference's unless --waypoints)
                "max": float(np.max(track)) if n else None,
                "final": float(track[-1]) if n else None,
            },
            "best_fitness_m2": {
                "median": float(np.median(res.fitness[:n])) if n else None,
                "max": float(np.max(res.fitness[:n])) if n else None,
            },
            "projection": {
                "paper_ga_evaluations_per_wingbeat": PAPER_GA_EVALUATIONS,
                "paper_scale_wingbeat_s": PAPER_GA_EVALUATIONS / rate,
                "note": "P=100, G=1000, 360 degrees at this run's evaluations/s (valid near "
                "P=100 and this run's horizon)",
            },
        },
    }


def _parser() -> argparse.ArgumentParser:
    return add_arguments(
        argparse.ArgumentParser(prog="mjx-bird ga", description=__doc__.split("\n")[0])
    )


if __name__ == "__main__":
    sys.exit(main(_parser().parse_args()))
