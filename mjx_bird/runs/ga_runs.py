"""Runs and reports of the GA (floor 3): the problem of a run, its files, its summary, and the
GA-vs-cosine comparison table.

A run's desired positions are, in order of preference: a recorded cosine flight
(``reference``: ``record.npz`` of ``mjx-bird fly`` or ``track``, the paper's Fig. 18 reference;
the GA starts from the recorded state at the first degree boundary at or after a start time),
waypoints (one per degree), or the open-loop cosine generator flown from the start state.

A run folder holds ``record.npz`` and ``model.xml`` (the committed flight, the format of
``mjx-bird fly``, on the reference's clock), ``per_degree.csv``, ``trajectory.csv`` and
``trajectory.png`` (the GA beside the reference), ``summary.json`` (costs of both methods in
evaluations and simulated degrees, wall times, ratios, errors) and the search's
``settings.json`` / ``checkpoint.npz``. The comparison (``ga_comparison``) reads run folders:
the cosine generator reproduces its own flight exactly at 360 evaluations (= 360 simulated
degrees) per wingbeat; the GA/cosine cost ratio at equal accuracy is that of the cheapest GA run
whose error stays within a bound at every degree.
"""

from __future__ import annotations

import dataclasses
import os
import time
import zipfile

import jax
import numpy as np

from mjx_bird.cosine.generator import CosineParams
from mjx_bird.ga import reference as ga_reference
from mjx_bird.ga.search import reference as cosine_flight
from mjx_bird.io import writers
from mjx_bird.io.record import load_record, save_record
from mjx_bird.io.runfolder import KNOWN_OUTPUTS
from mjx_bird.io.runinfo import package_versions
from mjx_bird.physics import sim
from mjx_bird.runtime import timeline
from mjx_bird.runtime.executables import compiled
from mjx_bird.viz import ga_plots

#: The paper's figures (Sec. 5.3): GA 100 individuals x 1000 generations x 360 degrees.
PAPER_POPULATION, PAPER_GENERATIONS = 100, 1000
PAPER_GA_EVALUATIONS = PAPER_POPULATION * PAPER_GENERATIONS * 360  # 3.6e7
PAPER_COSINE_EVALUATIONS = 360
PAPER_RATIO = PAPER_GA_EVALUATIONS / PAPER_COSINE_EVALUATIONS  # 1e5

#: Farthest a desired position may lie from the origin, m (as a path's way-point may).
WAYPOINT_EXTENT_M = 20_000.0
#: Most desired positions (degrees) of --waypoints: 1000 wingbeats, as --wingbeats allows.
MAX_WAYPOINTS = 360 * 1000
#: Every file a GA run folder may hold.
OUTPUTS = KNOWN_OUTPUTS["ga"]


def clear_run(out: str) -> list[str]:
    """Remove the files a GA run writes (``OUTPUTS``) from ``out``; returns those removed."""
    gone = []
    for f in OUTPUTS:
        path = os.path.join(out, f)
        if os.path.isfile(path):
            os.remove(path)
            gone.append(path)
    return gone


def load_waypoints(path: str) -> np.ndarray:
    """(n, 3) desired positions, m, from a .npy or a .csv (x, y, z columns; a header is skipped),
    read boundedly and strictly (``io.readers``); ValueError naming the file and the row."""
    from mjx_bird.io import readers

    what = f"--waypoints {path}"
    if path.endswith(".npy"):
        readers.check_file(path, "--waypoints", readers.MAX_RECORD_BYTES)
        try:
            w = np.load(path, allow_pickle=False)
        except (ValueError, OSError, EOFError) as e:
            why = " ".join(str(e).split())
            raise ValueError(f"{what}: not a readable .npy array ({why})") from None
        if not isinstance(w, np.ndarray) or not np.issubdtype(w.dtype, np.number):
            raise ValueError(f"{what}: need an (n, 3) array of numbers")
        first = 0
    else:
        text = readers.read_text(path, "--waypoints")
        rows = [line.split(",") for line in text.splitlines()]
        first = 0
        if rows and rows[0] and not readers.DECIMAL.fullmatch(rows[0][0].strip()):
            first = 1  # a header
        w = []
        for r, row in enumerate(rows[first:], start=first + 1):
            if not "".join(row).strip():
                continue
            if len(row) != 3:
                raise ValueError(f"{what}: row {r} has {len(row)} fields, expected 3 (x, y, z)")
            w.append(
                [
                    readers.parse_number(c, what, f"row {r} column {'xyz'[i]}")
                    for i, c in enumerate(row)
                ]
            )
        w = np.asarray(w, np.float64).reshape(-1, 3) if w else np.zeros((0, 3))
    if w.ndim != 2 or w.shape[1] != 3 or len(w) == 0:
        raise ValueError(f"{what}: need an (n, 3) array of x, y, z in m, got {w.shape}")
    if len(w) > MAX_WAYPOINTS:
        raise ValueError(
            f"{what}: {len(w):,} positions, more than the {MAX_WAYPOINTS:,} degrees a GA run may "
            "search (1000 wingbeats)"
        )
    bad = np.argwhere(~(np.isfinite(w) & (np.abs(w) <= WAYPOINT_EXTENT_M)))
    if len(bad):
        r, c = (int(i) for i in bad[0])
        raise ValueError(
            f"{what}: row {r + 1 + first} column {'xyz'[c]} = {w[r, c]:g} is not a finite "
            f"number within {WAYPOINT_EXTENT_M:g} m"
        )
    return np.asarray(w, np.float32)


def _start_array(z, key: str, shape: tuple, start: str) -> np.ndarray:
    a = z[key]
    if not np.issubdtype(a.dtype, np.number) or a.shape != shape:
        raise ValueError(
            f"--start {start}: {key!r} is a {a.dtype} array of shape {a.shape}, need shape {shape}"
        )
    if not np.all(np.isfinite(a)):
        raise ValueError(f"--start {start}: {key!r} is not finite")
    return a


def start_state(bird, start: str | None = None, start_speed: float = 7.0):
    """The start state: an npz with qpos, qvel (and theta), else the perch pose moving forward
    at ``start_speed`` (m/s)."""
    if start:
        from mjx_bird.io import readers

        readers.check_file(start, "--start", readers.MAX_RECORD_BYTES)
        try:
            z = np.load(start, allow_pickle=False)
            if not isinstance(z, np.lib.npyio.NpzFile):
                raise ValueError("a single .npy array")
            with z:
                missing = [k for k in ("qpos", "qvel") if k not in z.files]
                if missing:
                    raise KeyError(", ".join(missing))
                qpos = _start_array(z, "qpos", (bird.mx.nq,), start)
                qvel = _start_array(z, "qvel", (bird.mx.nv,), start)
                theta = float(_start_array(z, "theta", (), start)) if "theta" in z.files else 0.0
        except (OSError, KeyError, EOFError, zipfile.BadZipFile) as e:
            raise ValueError(f"--start {start}: not an npz with qpos, qvel ({e})") from None
        except ValueError as e:
            if str(e).startswith("--start"):
                raise
            raise ValueError(f"--start {start}: not an npz with qpos, qvel ({e})") from None
        return sim.init(bird, qpos=qpos, qvel=qvel, theta=theta)
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = start_speed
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


def build_problem(
    bird,
    wingbeats: int,
    reference: str | None = None,
    start_time: float | None = None,
    align: str = "degree",
    waypoints: str | None = None,
    start: str | None = None,
    start_speed: float = 7.0,
) -> Problem:
    """The start state and desired positions of a run (see the module docstring); without a
    reference or waypoints ``desired`` is None until ``cosine_cost`` flies the cosine."""
    n = 360 * wingbeats
    if reference:
        rec, mj = load_record(reference)
        t0 = float(rec["time"][0]) if start_time is None else start_time
        ref = ga_reference.from_record(bird, rec, mj, t0, n, source=reference, align=align)
        t_start = float(ref.start.data.time)
        return Problem(
            ref.start,
            ref.desired,
            n,
            ref.desired[:n],
            ref.times[:n],
            f"recorded flight {reference} from t = {t_start:.4f} s",
        )
    s = start_state(bird, start, start_speed)
    if waypoints:
        w = load_waypoints(waypoints)
        return Problem(s, w, len(w), w, np.full(len(w), np.nan), f"waypoints {waypoints}")
    return Problem(s, None, n, None, None, "open-loop cosine generator")


def cosine_cost(bird, problem: Problem, params: CosineParams) -> dict:
    """The cosine generator flown from the run's start over its degrees, timed apart from its
    compilation: its cost (1 evaluation = 1 simulated degree per degree), and the desired
    positions of a run without a reference or waypoints (``SimulationDiverged`` if it fails)."""
    fn, compile_s = compiled(
        cosine_flight, {"n_degrees": problem.n_degrees}, bird, problem.start, params
    )
    timeline.note_once("first step starts")
    t0 = time.perf_counter()
    ref = jax.block_until_ready(fn(bird, problem.start, params))
    run_s = time.perf_counter() - t0
    if problem.desired is None:
        sim.check(ref.final, "the cosine reference")
        problem.desired = problem.ref_pos = np.asarray(ref.positions)
        problem.ref_times = np.asarray(ref.times)
    return {"evaluations": int(ref.evaluations), "run_s": run_s, "compile_s": compile_s}


def write_tables(out: str, res, ref_pos, ref_times, theta0_deg: float) -> None:
    n = res.degrees_done
    err = np.linalg.norm(res.com[:n] - ref_pos[:n], axis=1)
    genes = [f"gene_{i:02d}_rad" for i in range(res.genes.shape[1])]
    writers.write_rows(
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
    writers.write_rows(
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


def make_summary(settings: dict, config, params, res, cosine: dict, problem: Problem, bird) -> dict:
    """summary.json of a run: settings, costs of both methods, ratios, errors, projection."""
    return {
        "settings": settings,
        "reference": problem.source,
        "config": dataclasses.asdict(config),
        "optimizer_params": {
            f.name: np.asarray(getattr(params, f.name)).tolist() for f in dataclasses.fields(params)
        },
        "seed": settings["seed"],
        "versions": package_versions(),
        "physics": {
            "steps_per_degree": bird.physics.steps_per_degree,
            "timestep_s": bird.dt,
            "flap_frequency_hz": bird.physics.flap_frequency_hz,
            "aero": bird.physics.aero,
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
        "degrees": res.degrees_done,
        "sessions": res.sessions,
        "measured": _measured(res, cosine, problem),
    }


def _measured(res, cosine: dict, problem: Problem) -> dict:
    """The ``measured`` part of ``make_summary``: the GA's and the cosine's costs, their ratios,
    the errors and the paper-scale projection, over the degrees done."""
    cos_evals, cos_run_s, cos_compile_s = (
        cosine["evaluations"],
        cosine["run_s"],
        cosine["compile_s"],
    )
    n = res.degrees_done
    rate = res.ga_evaluations / max(res.run_s, 1e-12)
    wingbeats = n / 360.0
    cos_n = cos_evals * n / problem.n_degrees  # the cosine's cost over the degrees done
    return {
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
            # the memetic step (--polish): gradient steps and the degrees they flew forward,
            # each with its reverse pass; not in the evaluations nor the simulated degrees
            "gradient_steps": res.gradient_steps,
            "polish_degrees": res.polish_degrees,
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
        **_errors(res, problem, n),
        "projection": {
            "paper_ga_evaluations_per_wingbeat": PAPER_GA_EVALUATIONS,
            "paper_scale_wingbeat_s": PAPER_GA_EVALUATIONS / rate,
            "note": "P=100, G=1000, 360 degrees at this run's evaluations/s (valid near "
            "P=100 and this run's horizon)",
        },
    }


def _errors(res, problem: Problem, n: int) -> dict:
    """The committed flight's error to the reference and to its desired positions, and the best
    fitness per degree, over the first ``n`` degrees (None if none)."""
    err = np.linalg.norm(res.com[:n] - problem.ref_pos[:n], axis=1)
    track = np.linalg.norm(res.com[:n] - res.desired[:n], axis=1)
    return {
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
    }


def write_outputs(out: str, bird, res, problem: Problem, summary: dict, title: str) -> list[str]:
    """The run's record.npz + model.xml, tables, figure and, last, summary.json, whose
    ``files`` lists every file of the run (the manifest of ``runfolder``); returns the paths."""
    save_record(out, res.flight(), bird.xml)
    write_tables(
        out, res, problem.ref_pos, problem.ref_times, float(np.degrees(problem.start.theta))
    )
    n = res.degrees_done
    ga_plots.ga_trajectory(out, res.com[:n], problem.ref_pos[:n], res.fitness[:n], title)
    files = [f for f in OUTPUTS if f == "summary.json" or os.path.exists(os.path.join(out, f))]
    summary = {"command": "ga", **summary, "files": files}
    writers.write_json(os.path.join(out, "summary.json"), summary, indent=1)
    return [os.path.join(out, f) for f in files]
