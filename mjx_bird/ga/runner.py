"""``mjx-bird ga``: Algorithm 5.1 against the cosine generator on the same flight (Sec. 5.3).

Flies the cosine generator (``--delta``) for ``--wingbeats`` from the start state, takes the mass
centre after every degree as the desired positions (or ``--waypoints``), runs the per-degree GA
(or another evosax optimiser) on them, and writes to ``--out``:

- ``per_degree.csv``: best fitness (m^2), evaluations, desired and reached position, best genes;
- ``trajectory.csv`` and ``trajectory.png``: the GA's trajectory beside the cosine one, error (m);
- ``summary.json``: settings, seed, versions, evaluation counts and wall times of both methods,
  their ratios next to the paper's 1e5, position error, projected paper-scale wall time;
- ``settings.json`` and ``checkpoint.npz`` (every degree): ``--resume DIR`` continues a killed
  run and ends as the uninterrupted run would (same seed, same results).

Bad settings give a one-line error and exit code 2.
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

from mjx_bird.ga.search import OPTIMIZERS, SearchConfig

#: The paper's figures (Sec. 5.3): GA 100 individuals x 1000 generations x 360 degrees.
PAPER_POPULATION, PAPER_GENERATIONS = 100, 1000
PAPER_GA_EVALUATIONS = PAPER_POPULATION * PAPER_GENERATIONS * 360  # 3.6e7
PAPER_COSINE_EVALUATIONS = 360
PAPER_RATIO = PAPER_GA_EVALUATIONS / PAPER_COSINE_EVALUATIONS  # 1e5

#: Defaults of the settings (None on the command line = not given, so --resume can tell).
DEFAULTS = {
    "wingbeats": 1,
    "population": 32,
    "generations": 10,
    "seed": 0,
    "optimizer": "paper_ga",
    "elitism": 1,
    "horizon": 1,
    "reevaluate": False,
    "crossover_rate": None,  # None: the optimiser's default (PaperGA: 0.8)
    "mutation_rate": None,  # PaperGA: 1/18
    "mutation_scale": None,  # PaperGA: 0.1 of the range
    "selection_pressure": None,  # PaperGA: 1.5
    "start_speed": 7.0,  # m/s, forward speed of the start state
    "start": None,  # npz with qpos, qvel (and theta) of the start state
    "delta": 0.3,  # cosine reference: Delta of both wings
    "delta_tail": 0.0,  # cosine reference: Delta of the tail
    "waypoints": None,  # csv/npy (n, 3) m, desired positions instead of the reference
}
_OPT_PARAMS = ("crossover_rate", "mutation_rate", "mutation_scale", "selection_pressure")


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``ga`` subcommand's options to ``parser``."""
    a = parser.add_argument
    a("--wingbeats", type=int, help="wingbeats to search, 360 degrees each (default 1)")
    a("--population", type=int, help="individuals P per generation, >= 2 (>= 4 for de; default 32)")
    a("--generations", type=int, help="generations G per degree, >= 1 (default 10; paper 1000)")
    a("--seed", type=int, help="random seed (default 0)")
    a("--optimizer", help=f"one of {', '.join(OPTIMIZERS)} (default paper_ga)")
    a("--out", help="output folder (default runs/ga, or the --resume folder)")
    a("--resume", metavar="DIR", help="continue the run whose checkpoint is in DIR")
    a(
        "--elitism",
        type=int,
        help="paper_ga: best individuals kept unchanged (default 1; 0 = paper)",
    )
    a("--horizon", type=int, help="degrees the fitness looks ahead (default 1 = Algorithm 5.1)")
    a(
        "--reevaluate",
        action="store_const",
        const=True,
        help="re-evaluate the carried population at the start of every degree",
    )
    a("--crossover-rate", type=float, help="in [0, 1] (paper_ga default 0.8)")
    a("--mutation-rate", type=float, help="paper_ga: per-gene rate in [0, 1] (default 1/18)")
    a(
        "--mutation-scale",
        type=float,
        help="paper_ga: step std / gene range, in [0, 1] (default 0.1)",
    )
    a("--selection-pressure", type=float, help="paper_ga: linear ranking s in [1, 2] (default 1.5)")
    a("--start-speed", type=float, help="start state forward speed, m/s (default 7)")
    a("--start", metavar="NPZ", help="start state: npz with qpos, qvel (and theta, rad)")
    a("--delta", type=float, help="cosine reference Delta of both wings (default 0.3)")
    a("--delta-tail", type=float, help="cosine reference Delta of the tail (default 0)")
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


def resolve_settings(args) -> tuple[dict, str, str | None]:
    """(settings, out dir, resume dir) from the arguments; with --resume the stored settings,
    which given options must match. ValueError on a bad or conflicting setting."""
    given = _given(args)
    resume = getattr(args, "resume", None)
    if resume:
        path = os.path.join(resume, "settings.json")
        if not os.path.exists(path):
            raise ValueError(f"--resume {resume}: no settings.json there (not a ga run folder)")
        with open(path) as f:
            settings = json.load(f)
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
        settings = {**DEFAULTS, **given}
        out = getattr(args, "out", None) or os.path.join("runs", "ga")
    check_settings(settings)
    return settings, out, resume


def search_config(settings: dict) -> SearchConfig:
    return SearchConfig(
        population_size=settings["population"],
        generations=settings["generations"],
        optimizer=settings["optimizer"],
        elitism=settings["elitism"] if settings["optimizer"] == "paper_ga" else 0,
        horizon_degrees=settings["horizon"],
        reevaluate=bool(settings["reevaluate"]),
    )


def param_overrides(settings: dict) -> dict:
    return {k: settings[k] for k in _OPT_PARAMS if settings.get(k) is not None}


def check_settings(settings: dict) -> None:
    """Raise ValueError (naming the allowed range) for a bad setting, before anything is built."""
    if settings["optimizer"] not in OPTIMIZERS:
        raise ValueError(
            f"--optimizer must be one of {', '.join(OPTIMIZERS)}; got {settings['optimizer']!r}"
        )
    if settings["population"] < 2:
        raise ValueError(f"--population must be >= 2, got {settings['population']}")
    if settings["generations"] < 1:
        raise ValueError(f"--generations must be >= 1, got {settings['generations']}")
    if settings["wingbeats"] < 1:
        raise ValueError(f"--wingbeats must be >= 1, got {settings['wingbeats']}")
    for k in ("crossover_rate", "mutation_rate", "mutation_scale"):
        v = settings.get(k)
        if v is not None and not 0.0 <= v <= 1.0:
            raise ValueError(f"--{k.replace('_', '-')} must be in [0, 1], got {v}")
    s = settings.get("selection_pressure")
    if s is not None and not 1.0 <= s <= 2.0:
        raise ValueError(f"--selection-pressure must be in [1, 2], got {s}")
    if settings["optimizer"] != "paper_ga":
        bad = [
            k
            for k in ("mutation_rate", "mutation_scale", "selection_pressure")
            if settings.get(k) is not None
        ]
        if bad:
            raise ValueError(f"--{bad[0].replace('_', '-')} applies to paper_ga only")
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
        with np.load(settings["start"]) as z:
            theta = float(z["theta"]) if "theta" in z.files else 0.0
            return sim.init(bird, qpos=z["qpos"], qvel=z["qvel"], theta=theta)
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = settings["start_speed"]
    return sim.init(bird, qvel=qvel)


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
                int(res.evaluations[d]),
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
            "cosine_x_m",
            "cosine_y_m",
            "cosine_z_m",
            "ga_x_m",
            "ga_y_m",
            "ga_z_m",
            "error_m",
        ],
        (
            [
                d,
                float(ref_times[d]),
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
    ax[0, 0].plot(cos[:, 0], cos[:, 2], label="cosine (desired)", lw=2)
    ax[0, 0].plot(ga[:, 0], ga[:, 2], "--", label="GA")
    ax[0, 0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0, 0].legend()
    ax[0, 1].plot(cos[:, 0], cos[:, 1], lw=2)
    ax[0, 1].plot(ga[:, 0], ga[:, 1], "--")
    ax[0, 1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    ax[1, 0].semilogy(deg, np.maximum(np.linalg.norm(ga - cos, axis=1), 1e-12))
    ax[1, 0].set(xlabel="degree of wingbeat", ylabel="|GA - cosine| (m)", title="position error")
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
    """Run the subcommand; returns the exit code (0 ok, 1 diverged, 2 bad settings)."""
    try:
        settings, out, resume = resolve_settings(args)
        waypoints = load_waypoints(settings["waypoints"]) if settings.get("waypoints") else None
    except (ValueError, OSError) as e:
        return _error(str(e))

    import jax

    from mjx_bird import model, sim
    from mjx_bird.cosine.generator import CosineParams
    from mjx_bird.ga import search

    try:
        bird = model.build().bird
        config = search_config(settings)
        params = search.optimizer_params(config, bird, **param_overrides(settings))
        start = start_state(bird, settings)
    except (ValueError, OSError, KeyError) as e:
        return _error(str(e))
    os.makedirs(out, exist_ok=True)
    if not resume:
        with open(os.path.join(out, "settings.json"), "w") as f:
            json.dump(settings, f, indent=1, sort_keys=True)

    n = len(waypoints) if waypoints is not None else 360 * settings["wingbeats"]
    cos_params = CosineParams.make(settings["delta"], delta_tail=settings["delta_tail"])
    # The cosine method, timed apart from its compilation.
    ref_c, cos_compile_s = search.compiled(
        search.reference, {"n_degrees": n}, bird, start, cos_params
    )
    t0 = time.perf_counter()
    ref = jax.block_until_ready(ref_c(bird, start, cos_params))
    cos_run_s = time.perf_counter() - t0
    try:
        sim.check(ref.final, "the cosine reference")
    except sim.SimulationDiverged as e:
        print(f"mjx-bird ga: {e}", file=sys.stderr)
        return 1
    ref_pos, ref_times = np.asarray(ref.positions), np.asarray(ref.times)
    cos_evals = int(ref.evaluations)
    desired = waypoints if waypoints is not None else ref_pos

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
            bar.set_postfix_str(f"{rate:,.0f} eval/s, best {info['fitness']:.2e} m^2")

    try:
        res = search.run_search(
            bird,
            start,
            desired,
            config,
            params,
            seed=settings["seed"],
            checkpoint=ckpt,
            resume=bool(resume),
            callback=progress,
        )
    except ValueError as e:
        return _error(str(e))
    except FileNotFoundError as e:
        return _error(f"--resume: {e}")
    except sim.SimulationDiverged as e:
        print(f"mjx-bird ga: {e}", file=sys.stderr)
        return 1
    finally:
        if bar is not None:
            bar.close()

    write_tables(out, res, ref_pos, ref_times, math.degrees(float(start.theta)))
    title = (
        f"{settings['optimizer']} P={config.population_size} G={config.generations} "
        f"seed={settings['seed']} vs cosine Delta={settings['delta']}"
    )
    plot_path = plot(out, res, ref_pos, ref_times, title)
    summary = make_summary(
        settings, config, params, res, cos_evals, cos_run_s, cos_compile_s, ref_pos, bird
    )
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=1)
    m = summary["measured"]
    print(
        f"GA {m['ga']['evaluations']:,} evaluations in {m['ga']['run_s']:.1f} s "
        f"({m['ga']['evaluations_per_s']:,.0f}/s); cosine {cos_evals} in {cos_run_s:.3f} s; "
        f"evaluation ratio {m['ratio']['evaluations']:.3g}, wall ratio {m['ratio']['wall']:.3g} "
        f"(paper {PAPER_RATIO:.0e}); GA-cosine error max {m['position_error_m']['max']:.3g} m, "
        f"final {m['position_error_m']['final']:.3g} m; projected paper-scale wingbeat "
        f"{m['projection']['paper_scale_wingbeat_s'] / 3600:.2f} h. Wrote {out} ({plot_path})"
    )
    return 0


def make_summary(
    settings, config, params, res, cos_evals, cos_run_s, cos_compile_s, ref_pos, bird
) -> dict:
    n = res.degrees_done
    err = np.linalg.norm(res.com[:n] - ref_pos[:n], axis=1)
    track = np.linalg.norm(res.com[:n] - res.desired[:n], axis=1)
    rate = res.ga_evaluations / max(res.run_s, 1e-12)
    wingbeats = n / 360.0
    return {
        "settings": settings,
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
            "one evaluation = one individual advanced one degree (horizon_degrees degrees with "
            "--horizon) and scored; GA evaluations = initial population + P x G per degree "
            "(+ P per degree with --reevaluate); the paper's 3.6e7 counts only P x G x 360"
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
                "run_s": res.run_s,
                "compile_s": res.compile_s,
                "checkpoint_s": res.checkpoint_s,
                "evaluations_per_s": rate,
                "evaluations_per_wingbeat": res.ga_evaluations / wingbeats,
            },
            "cosine": {
                "evaluations": cos_evals,
                "run_s": cos_run_s,
                "compile_s": cos_compile_s,
                "evaluations_per_wingbeat": cos_evals / (len(ref_pos) / 360.0),
            },
            "ratio": {
                "evaluations": res.ga_evaluations / max(cos_evals * n / len(ref_pos), 1e-12),
                "generation_evaluations": res.generation_evaluations
                / max(cos_evals * n / len(ref_pos), 1e-12),
                "wall": res.run_s / max(cos_run_s * n / len(ref_pos), 1e-12),
                "paper": PAPER_RATIO,
            },
            "position_error_m": {
                "mean": float(np.mean(err)) if n else None,
                "rms": float(np.sqrt(np.mean(err**2))) if n else None,
                "max": float(np.max(err)) if n else None,
                "final": float(err[-1]) if n else None,
            },
            "tracking_error_m": {
                # GA against its desired positions (the cosine's unless --waypoints)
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
                "note": "P=100, G=1000, 360 degrees at this run's evaluations/s (valid near P=100)",
            },
        },
    }


def _parser() -> argparse.ArgumentParser:
    return add_arguments(
        argparse.ArgumentParser(prog="mjx-bird ga", description=__doc__.split("\n")[0])
    )


if __name__ == "__main__":
    sys.exit(main(_parser().parse_args()))
