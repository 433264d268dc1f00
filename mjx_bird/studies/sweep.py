"""Parameter sweeps (``mjx-bird sweep``): many flights, each one member of a sharded population.

A spec (JSON) names the parameters to vary and how: a full grid, or a seeded random sample.
Every *case* is one flight from the perch under the cosine generator, the guidance law and the
path follower (as ``mjx-bird track`` flies), for ``seconds`` of simulated time; its row of the
results table holds its parameters and its measures (``MEASURES``).

Parameters (``parameter_names()``): every field of ``guidance.GuidanceGains`` and
``follower.FollowerGains`` (traced: cases differing only in them share one compiled program),
``start_speed`` (m/s, forward, at release), ``path`` (a built-in path or a CSV file, relative to
the spec's folder) and ``frequency_hz`` (the flapping frequency: a model setting, it fixes the
timestep, so each value is its own model).

Batches: cases that share a model and a path form a group; a group is cut into chunks of
``chunk_size`` cases, each chunk one population split across every device (``parallel.shard``)
and one call of a function compiled once per group (the last chunk is padded with copies of its
last case, whose rows are dropped). Different paths are not batched together: the follower's
segment count is a static size and its way-points are baked into the program; padding paths to
one length would change how the follower extrapolates past a path's end.

Files (``--out``): ``sweep.json`` first (the spec, its fingerprint and the planned files: the
run's manifest until it finishes), one ``chunk_NNNNN.json`` per chunk as it finishes,
``results.csv`` and ``results.json`` (one row per case, in case order) and ``summary.json``
(manifest) at the end; every file atomic. A rerun with the same spec in the same folder reuses
every finished chunk (nothing is recomputed) and computes the rest: the table is the same as an
uninterrupted run's, bit for bit, on the same devices (a chunk's values depend only on its cases
and the compiled program, and every float is written as its shortest round-trip repr). A folder
holding a sweep of another spec is refused unless ``overwrite``.

Several processes (``parallel.initialize_distributed``): every process builds the same cases
and chunks, each chunk is split across all their devices, results are gathered to every
process, and process 0 alone reads and writes the folder (it tells the others which chunks are
done).
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import os
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.io import readers, runinfo, writers
from mjx_bird.io.runfolder import FolderInUse, RunFolder
from mjx_bird.physics import mjcf, model, sim
from mjx_bird.runs import metrics
from mjx_bird.runtime import interrupts, parallel
from mjx_bird.runtime.executables import cached_jit, compiled

#: Spec keys and their defaults (``seconds`` in s of simulated time per case).
SPEC_DEFAULTS = {
    "sample": "grid",
    "samples": None,
    "seed": 0,
    "seconds": 1.0,
    "chunk_size": 64,
    "morphology": "seagull_vehicle",
    "steps_per_degree": 1,
    "eq5": "range",
    "parameters": None,
}
SAMPLINGS = ("grid", "random")
#: Bounds of a spec: cases per sweep, seconds per case, cases per chunk.
MAX_CASES = 1_000_000
MAX_SECONDS = 600.0
MAX_CHUNK = 100_000
#: start_speed bounds, m/s (cruise is about 6-8 m/s).
MAX_START_SPEED = 30.0
#: Columns of the results table after the parameters.
MEASURES = (
    "flight_time_s",
    "diverged",
    "fail_reason",
    "mean_error_3d_m",
    "max_error_3d_m",
    "final_altitude_m",
    "min_altitude_m",
    "final_speed_m_s",
    "distance_m",
)
_GUIDANCE = tuple(f.name for f in dataclasses.fields(G.GuidanceGains))
_FOLLOWER = tuple(f.name for f in dataclasses.fields(FollowerGains))
_MODEL = ("frequency_hz",)
_OTHER = ("start_speed", "path")


def parameter_names() -> tuple[str, ...]:
    return (*_OTHER, *_MODEL, *_GUIDANCE, *_FOLLOWER)


# ---------------------------------------------------------------------------------------------
# The spec
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Spec:
    """A checked sweep spec: ``parameters`` maps a name to a list of values (grid: the axis;
    random: values to draw from) or to ``(low, high)`` (random) / ``(low, high, num)`` (grid)."""

    parameters: dict
    sample: str = "grid"
    samples: int | None = None
    seed: int = 0
    seconds: float = 1.0
    chunk_size: int = 64
    morphology: str = "seagull_vehicle"
    steps_per_degree: int = 1
    eq5: str = "range"
    folder: str = "."  # where relative path files are looked up

    def as_json(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("folder")
        return d


def _bad(source: str, what: str) -> ValueError:
    return ValueError(f"{source}: {what}")


def _number(source, where, v, lo=-math.inf, hi=math.inf, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _bad(source, f"{where} must be a number, got {json.dumps(v)}")
    if integer and int(v) != v:
        raise _bad(source, f"{where} must be an integer, got {v}")
    if not (math.isfinite(v) and lo <= v <= hi):
        raise _bad(source, f"{where} must be in [{lo:g}, {hi:g}], got {v}")
    return int(v) if integer else float(v)


def _values(source, name, raw, sample):
    """A parameter's values (list) or range ({"low", "high"[, "num"]}) -> list or tuple."""
    where = f"parameters.{name}"
    if name == "path":
        raw = [raw] if isinstance(raw, str) else raw
        if not isinstance(raw, list) or not raw or not all(isinstance(p, str) for p in raw):
            raise _bad(source, f"{where} must be a path name or a list of them")
        return list(raw)
    lo, hi = (0.0, MAX_START_SPEED) if name == "start_speed" else (-math.inf, math.inf)
    if name == "frequency_hz":
        lo, hi = 0.05, 20.0
    if isinstance(raw, list):
        if not raw:
            raise _bad(source, f"{where} is an empty list")
        return [_number(source, f"{where}[{i}]", v, lo, hi) for i, v in enumerate(raw)]
    if isinstance(raw, dict):
        keys = {"low", "high", "num"} if sample == "grid" else {"low", "high"}
        if set(raw) != keys:
            need = "low, high and num" if sample == "grid" else "low and high"
            raise _bad(source, f"{where} needs {need} for {sample} sampling, got {sorted(raw)}")
        low = _number(source, f"{where}.low", raw["low"], lo, hi)
        high = _number(source, f"{where}.high", raw["high"], lo, hi)
        if not low <= high:
            raise _bad(source, f"{where}: low ({low:g}) is above high ({high:g})")
        if sample == "grid":
            num = _number(source, f"{where}.num", raw["num"], 1, MAX_CASES, integer=True)
            return [float(v) for v in np.linspace(low, high, num)]
        return (low, high)
    raise _bad(source, f"{where} must be a list of values or {{low, high[, num]}}")


def parse_spec(obj, source: str = "spec", folder: str = ".") -> Spec:
    """A ``Spec`` from a decoded JSON object; ValueError naming the first problem."""
    if not isinstance(obj, dict):
        raise _bad(source, "the spec must be a JSON object")
    unknown = sorted(set(obj) - set(SPEC_DEFAULTS))
    if unknown:
        raise _bad(source, f"unknown key {unknown[0]!r}; keys are {', '.join(SPEC_DEFAULTS)}")
    s = {**SPEC_DEFAULTS, **obj}
    if s["sample"] not in SAMPLINGS:
        raise _bad(source, f"sample must be one of {', '.join(SAMPLINGS)}, got {s['sample']!r}")
    params = s["parameters"]
    if not isinstance(params, dict) or not params:
        raise _bad(source, "parameters must be an object naming at least one parameter")
    known = parameter_names()
    for name in params:
        if name not in known:
            raise _bad(source, f"unknown parameter {name!r}; parameters are {', '.join(known)}")
    values = {k: _values(source, k, v, s["sample"]) for k, v in params.items()}
    if s["sample"] == "random":
        samples = _number(source, "samples", s["samples"], 1, MAX_CASES, integer=True)
    elif s["samples"] is not None:
        raise _bad(source, "samples is for random sampling (a grid has every combination)")
    else:
        samples = None
        n = math.prod(len(v) for v in values.values())
        if n > MAX_CASES:
            raise _bad(source, f"the grid has {n:,} cases, more than {MAX_CASES:,}")
    if s["eq5"] not in ("range", "printed"):
        raise _bad(source, f"eq5 must be range or printed, got {s['eq5']!r}")
    from mjx_bird.presets import FLYING_PRESETS

    if s["morphology"] not in FLYING_PRESETS:
        raise _bad(
            source,
            f"morphology must be one of {', '.join(FLYING_PRESETS)}, got {s['morphology']!r}",
        )
    spec = Spec(
        parameters=values,
        sample=s["sample"],
        samples=samples,
        seed=_number(source, "seed", s["seed"], 0, 2**32 - 1, integer=True),
        seconds=_number(source, "seconds", s["seconds"], 0.01, MAX_SECONDS),
        chunk_size=_number(source, "chunk_size", s["chunk_size"], 1, MAX_CHUNK, integer=True),
        morphology=s["morphology"],
        steps_per_degree=_number(source, "steps_per_degree", s["steps_per_degree"], 1, 64, True),
        eq5=s["eq5"],
        folder=folder,
    )
    for p in spec.parameters.get("path", ["straight_climb"]):
        load_path(spec, p, source)  # a bad path file fails before anything is simulated
    return spec


def load_spec(path: str) -> Spec:
    """The spec in the JSON file ``path``; ValueError (FileNotFoundError) naming the problem."""
    # a regular file of at most 4 MiB (a spec names ranges, not cases), strict JSON: no NaN or
    # Infinity, nesting bounded, numbers within float32's range, each refusal naming the key
    obj = readers.read_json(path, "spec", limit=4 * 2**20)
    return parse_spec(obj, path, os.path.dirname(os.path.abspath(path)))


#: Estimated wall time beyond which a sweep needs ``force``, s (a day: a sweep is meant to be long,
#: a longer one is asked for explicitly).
MAX_WALL_S = 24 * 3600.0
#: Bytes a chunk holds per member and step: the mass centre (3 float32) on the device and its
#: copy on the host.
CHUNK_BYTES_PER_STEP = 2 * 3 * 4


def n_cases(spec: Spec) -> int:
    """How many cases ``spec`` has (without listing them)."""
    if spec.sample == "random":
        return int(spec.samples)
    return math.prod(len(v) for v in spec.parameters.values())


def estimate(spec: Spec, force: bool = False) -> dict:
    """Cases, steps per case (at the highest frequency the spec flies: the smallest step), the
    memory of one chunk (bytes) and a rough wall time (s, at ``flight.STEPS_PER_WALL_SECOND``
    member-steps per second); raises ValueError where a chunk needs more than
    ``flight.MAX_RECORD_BYTES`` (the bound of one ``fly``) or the sweep more than ``MAX_WALL_S``,
    unless ``force``."""
    from mjx_bird.runs import flight

    freq = spec.parameters.get("frequency_hz", [_default_frequency()])
    f_max = max(freq) if not isinstance(freq, tuple) else freq[1]
    dt = model.Physics(flap_frequency_hz=float(f_max), steps_per_degree=spec.steps_per_degree)
    steps = max(1, int(round(spec.seconds / dt.timestep)))
    cases_n = n_cases(spec)
    members = parallel.padded_size(spec.chunk_size)  # a chunk is padded to chunk_size (run_chunk)
    chunk_bytes = members * steps * CHUNK_BYTES_PER_STEP
    wall = cases_n * steps / flight.STEPS_PER_WALL_SECOND
    est = {"cases": cases_n, "steps_per_case": steps, "chunk_bytes": chunk_bytes, "wall_s": wall}
    if force:
        return est
    if chunk_bytes > flight.MAX_RECORD_BYTES:
        raise ValueError(
            f"a chunk of {members} cases x {steps:,} steps ({spec.seconds:g} s at dt = "
            f"{dt.timestep * 1e3:.3g} ms) needs {chunk_bytes / 2**30:.1f} GiB of memory (limit "
            f"{flight.MAX_RECORD_BYTES / 2**30:.0f} GiB, as fly's); lower chunk_size, seconds "
            "or steps_per_degree, or pass --force"
        )
    if wall > MAX_WALL_S:
        raise ValueError(
            f"{cases_n:,} cases x {steps:,} steps is roughly {wall / 3600:,.0f} h of computing "
            f"(limit {MAX_WALL_S / 3600:.0f} h); fewer cases or seconds, or pass --force"
        )
    return est


def load_path(spec: Spec, name: str, source: str = "spec") -> tuple[str, np.ndarray]:
    """(name, way-points) of a built-in path or a CSV file (relative to the spec's folder)."""
    from mjx_bird.physics.morphology import preset

    perch = preset(spec.morphology).perch_height
    if name in paths.BUILTIN:
        return paths.get_path(name, perch)
    file = name if os.path.isabs(name) else os.path.join(spec.folder, name)
    try:
        return name, paths.load_csv(file)
    except FileNotFoundError:
        raise _bad(
            source,
            f"path {name!r} is neither a built-in path ({', '.join(paths.BUILTIN)}) nor a CSV file",
        ) from None


# ---------------------------------------------------------------------------------------------
# Cases and chunks
# ---------------------------------------------------------------------------------------------


def cases(spec: Spec) -> list[dict]:
    """Every case's parameters (name -> value), in case order: the grid's product (the last
    parameter varying fastest) or ``samples`` seeded draws (each parameter, in spec order, drawn
    for every case: uniform in a range, uniform among listed values)."""
    names = list(spec.parameters)
    if spec.sample == "grid":
        combos = itertools.product(*(spec.parameters[n] for n in names))
        return [dict(zip(names, c)) for c in combos]
    rng = np.random.default_rng(spec.seed)
    cols = {}
    for n in names:
        v = spec.parameters[n]
        if isinstance(v, tuple):
            cols[n] = [float(x) for x in rng.uniform(v[0], v[1], spec.samples)]
        else:
            cols[n] = [v[i] for i in rng.integers(0, len(v), spec.samples)]
    return [{n: cols[n][i] for n in names} for i in range(spec.samples)]


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Cases (ids) of one batch: one model (``frequency_hz``) and one path."""

    index: int
    frequency_hz: float
    path: str
    case_ids: tuple[int, ...]

    @property
    def file(self) -> str:
        return f"chunk_{self.index:05d}.json"


def plan(spec: Spec, table: list[dict]) -> list[Chunk]:
    """Groups (model, path) in order of their first case, each cut into chunks of
    ``spec.chunk_size`` cases."""
    groups: dict = {}
    for i, c in enumerate(table):
        key = (c.get("frequency_hz", _default_frequency()), c.get("path", "straight_climb"))
        groups.setdefault(key, []).append(i)
    chunks = []
    for (f, p), ids in groups.items():
        for k in range(0, len(ids), spec.chunk_size):
            chunks.append(Chunk(len(chunks), f, p, tuple(ids[k : k + spec.chunk_size])))
    return chunks


def _default_frequency() -> float:
    return mjcf.Physics().flap_frequency_hz


def fingerprint(spec: Spec, table: list[dict]) -> str:
    """SHA-256 of the spec, its cases, the way-points of its paths and the package version."""
    from mjx_bird import __version__

    h = hashlib.sha256()
    h.update(json.dumps([spec.as_json(), table, __version__], sort_keys=True).encode())
    for p in sorted({c.get("path", "straight_climb") for c in table}):
        h.update(np.ascontiguousarray(load_path(spec, p)[1], np.float64).tobytes())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# One chunk: a sharded population rollout and its measures
# ---------------------------------------------------------------------------------------------


def _batch_fn(bird, points: np.ndarray, n_steps: int, eq5: str) -> Callable:
    """jit(vmap) of one flight under guidance + path follower with the case's gains as traced
    inputs; returns per member (fail, fail_time, mass centre of every step (n, 3), final trunk
    velocity (3,))."""

    def make():
        def one(state, gains, fgains):
            ctrl = G.controller(path_follower(points, fgains), gains, eq5)
            cstate = (G.init_guidance(), jnp.asarray(0, jnp.int32))

            def body(carry, _):
                s, cs = carry
                (q_d, qd_dot), cs = ctrl(bird, s, cs)
                s, info = sim.step(bird, s, q_d, qd_dot)
                return (s, cs), info["com"]

            (s, _), com = jax.lax.scan(body, (state, cstate), None, length=n_steps)
            return s.fail, s.fail_time, com, s.data.qvel[:3]

        return jax.vmap(one)

    key = ("sweep.batch", id(bird.mx), bird.physics, points.tobytes(), n_steps, eq5)
    return cached_jit(key, make)


def _start_states(bird, speeds: np.ndarray):
    """The perch state (at rest, ``sim.init``) of every member, with forward speed ``speeds``."""
    base = jax.tree.map(np.asarray, sim.init(bird))
    states = jax.tree.map(lambda x: np.repeat(x[None], len(speeds), 0), base)
    qvel = np.array(states.data.qvel)
    qvel[:, 0] = speeds
    return states.replace(data=states.data.replace(qvel=qvel))


def run_chunk(bird, spec: Spec, chunk: Chunk, table: list[dict]) -> list[dict]:
    """The rows of ``chunk``'s cases: one population of ``spec.chunk_size`` members (padded to
    split evenly across the devices) flown for ``spec.seconds``."""
    _, points = load_path(spec, chunk.path)
    n_steps = max(1, int(round(spec.seconds / bird.dt)))
    rows = [table[i] for i in chunk.case_ids]
    size = parallel.padded_size(spec.chunk_size)
    padded = rows + [rows[-1]] * (size - len(rows))
    speeds = np.asarray([r.get("start_speed", 0.0) for r in padded], np.float32)
    inputs = (
        _start_states(bird, speeds),
        G.batched_gains(G.GuidanceGains, padded),
        G.batched_gains(FollowerGains, padded),
    )
    fn = _batch_fn(bird, points, n_steps, spec.eq5)
    sharded = parallel.shard(inputs)
    # compiled in a thread and waited on in steps: a Ctrl-C during either ends the wait at once
    # (runtime.interrupts); the finished chunks are on disk
    exe, _ = compiled(fn, {}, *sharded)
    fail, fail_time, com, vel = parallel.gather(interrupts.wait(exe(*sharded)))
    out = []
    for k, case in enumerate(chunk.case_ids):
        out.append(
            {
                "case": case,
                **table[case],
                **measures(bird, points, fail[k], fail_time[k], com[k], vel[k]),
            }
        )
    return out


def measures(bird, points, fail, fail_time, com, vel) -> dict:
    """A flight's row (``MEASURES``). Tracking error: the mass centre's distance to the path
    with its lead-in from the release point (the vehicle flies from the perch to the path's
    first point), over every step before a failure."""
    n = len(com)
    fail = int(fail)
    last = n - 1 if fail == sim.OK else min(n - 1, int(round(float(fail_time) / bird.dt)))
    flown = np.asarray(com[: last + 1], np.float64)
    route = np.vstack([flown[:1], np.asarray(points, np.float64)])
    err = metrics.distance_to_path(flown, route)
    horiz = flown[:, :2]
    return {
        "flight_time_s": float(n * bird.dt if fail == sim.OK else float(fail_time)),
        "diverged": fail != sim.OK,
        "fail_reason": "" if fail == sim.OK else sim.FAIL_REASON.get(fail, str(fail)),
        "mean_error_3d_m": _finite(err.mean()),
        "max_error_3d_m": _finite(err.max()),
        "final_altitude_m": _finite(flown[-1, 2]),
        "min_altitude_m": _finite(flown[:, 2].min()),
        "final_speed_m_s": _finite(np.linalg.norm(vel)) if fail == sim.OK else None,
        "distance_m": _finite(np.linalg.norm(horiz[-1] - horiz[0])),
    }


def _finite(v) -> float | None:
    v = float(v)
    return v if math.isfinite(v) else None


# ---------------------------------------------------------------------------------------------
# The run: folder, resume, results
# ---------------------------------------------------------------------------------------------


def _read_chunk(folder: str, chunk: Chunk, fp: str) -> list[dict] | None:
    """The rows of a finished chunk file of this sweep (None if absent or not this sweep's)."""
    path = os.path.join(folder, chunk.file)
    if not os.path.lexists(path):
        return None
    try:  # bounded: a regular file of at most 64 MiB (io.readers)
        data = readers.read_json(path, "sweep chunk", strict=False)
    except (OSError, ValueError):
        return None
    ok = (
        isinstance(data, dict)
        and data.get("fingerprint") == fp
        and data.get("cases") == list(chunk.case_ids)
        and isinstance(data.get("rows"), list)
    )
    return data["rows"] if ok else None


def _previous_fingerprint(folder: str) -> str | None:
    path = os.path.join(folder, "sweep.json")
    with contextlib.suppress(OSError, ValueError, AttributeError):
        if os.path.lexists(path):
            return readers.read_json(path, "sweep manifest", strict=False).get("fingerprint")
    return None


def _broadcast_done(done: list[bool]) -> list[bool]:
    """Process 0's list of finished chunks, on every process (only process 0 reads files)."""
    if not parallel.is_multiprocess():
        return done
    from jax.experimental import multihost_utils

    flags = multihost_utils.broadcast_one_to_all(np.asarray(done, np.int32))
    return [bool(x) for x in np.asarray(flags)]


def run_sweep(
    spec: Spec,
    out: str,
    overwrite: bool = False,
    max_chunks: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict:
    """Fly every case of ``spec`` (resuming a sweep of the same spec in ``out``); returns the
    summary (``complete``: False if ``max_chunks`` stopped it first, after that many chunks).

    Raises ``FolderInUse`` (ValueError) for a folder of another run or another sweep without
    ``overwrite``; KeyboardInterrupt keeps every finished chunk (the same call resumes).
    """
    t_start = time.perf_counter()
    say = progress or (lambda msg: None)
    table = cases(spec)
    chunks = plan(spec, table)
    fp = fingerprint(spec, table)
    writer = parallel.process_index() == 0
    files = ["sweep.json", *(c.file for c in chunks), "results.csv", "results.json", "summary.json"]
    folder = None
    if writer:
        folder = RunFolder(out, "sweep", overwrite=overwrite)
        previous = _previous_fingerprint(out)
        if previous not in (None, fp):
            if not overwrite:
                raise FolderInUse(
                    f"--out {out} holds a sweep of another spec; choose another folder or pass "
                    "--overwrite"
                )
            for name in folder.previous:  # that sweep's chunks must not be read as this one's
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    os.unlink(os.path.join(out, name))
            folder.previous = []
        writers.write_json(
            folder.file("sweep.json"),
            {
                "command": "sweep",
                "fingerprint": fp,
                "spec": spec.as_json(),
                "n_cases": len(table),
                "n_chunks": len(chunks),
                "files": files,
            },
        )
    found = [_read_chunk(out, c, fp) if writer else None for c in chunks]
    done = _broadcast_done([r is not None for r in found])
    rows: dict[int, dict] = {}
    for c, r in zip(chunks, found):
        if r is not None:
            rows.update({row["case"]: row for row in r})
            folder.file(c.file)
    reused = sum(done)
    say(f"{len(table)} cases in {len(chunks)} chunks; {reused} already done")
    computed, birds = 0, {}
    for c, is_done in zip(chunks, done):
        if is_done:
            continue
        if max_chunks is not None and computed >= max_chunks:
            break
        t0 = time.perf_counter()
        if c.frequency_hz not in birds:
            birds.clear()  # one model at a time: chunks are grouped by model
            birds[c.frequency_hz] = _model(spec, c.frequency_hz)
        r = run_chunk(birds[c.frequency_hz], spec, c, table)
        if writer:
            writers.write_json(
                folder.file(c.file),
                {"fingerprint": fp, "chunk": c.index, "cases": list(c.case_ids), "rows": r},
                default=None,
            )
        rows.update({row["case"]: row for row in r})
        computed += 1
        dt = time.perf_counter() - t0
        say(f"chunk {c.index + 1}/{len(chunks)} ({c.path}, {len(c.case_ids)} cases): {dt:.1f} s")
    complete = len(rows) == len(table)
    summary = {
        "fingerprint": fp,
        "n_cases": len(table),
        "n_chunks": len(chunks),
        "chunks_reused": reused,
        "chunks_computed": computed,
        "complete": complete,
        "devices": parallel.n_devices(),
        "processes": parallel.process_count(),
        "wall_time_s": time.perf_counter() - t_start,
    }
    if complete and writer:
        ordered = [rows[i] for i in range(len(table))]
        writers.write_dicts(folder.file("results.csv"), ordered)
        writers.write_json(folder.file("results.json"), ordered, default=None)
        folder.finish({"spec": spec.as_json(), **summary, "versions": runinfo.versions()})
    return summary


def _model(spec: Spec, frequency_hz: float):
    from mjx_bird.physics.morphology import preset

    physics = mjcf.Physics(
        flap_frequency_hz=float(frequency_hz), steps_per_degree=int(spec.steps_per_degree)
    )
    return model.build(preset(spec.morphology), physics).bird
