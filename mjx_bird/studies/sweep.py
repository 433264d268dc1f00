"""Parameter sweeps (``mjx-bird sweep``): many flights, each one member of a sharded population.

A spec (JSON; ``mjx_bird.studies.sweep_spec``: its keys and parameters, the cases, the chunks,
the fingerprint) names the parameters to vary and how: a full grid, or a seeded random sample.
Every *case* is one flight from the perch under the cosine generator, the guidance law and the
path follower (as ``mjx-bird track`` flies), for ``seconds`` of simulated time; its row of the
results table holds its parameters and its measures (``MEASURES``).

Batches: cases that share a model and a path form a group; a group is cut into chunks of
``chunk_size`` cases, each chunk one population split across every device (``parallel.shard``)
and one call of a function compiled once per group (the last chunk is padded with copies of its
last case, whose rows are dropped).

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
import math
import os
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.io import readers, runinfo, writers
from mjx_bird.io.runfolder import FolderInUse, RunFolder
from mjx_bird.physics import mjcf, model, sim
from mjx_bird.runs import metrics
from mjx_bird.runtime import interrupts, parallel
from mjx_bird.runtime.executables import cached_jit, compiled
from mjx_bird.studies.sweep_spec import (  # noqa: F401  (the spec's names, read as ``sweep.*``)
    CHUNK_BYTES_PER_STEP,
    MAX_WALL_S,
    Chunk,
    Spec,
    cases,
    estimate,
    fingerprint,
    load_path,
    load_spec,
    n_cases,
    parse_spec,
    plan,
)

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
    """The perch state (at rest, ``sim.init``) of every member, with forward speed ``speeds``
    (on the unsteady model, its state made about that motion: ``sim.init``)."""
    if bird.physics.aero != "paper":
        qvel = np.zeros(bird.mx.nv)
        one = {}
        for v in map(float, speeds):
            if v not in one:
                qvel[0] = v
                one[v] = jax.tree.map(np.asarray, sim.init(bird, qvel=qvel))
        return jax.tree.map(lambda *x: np.stack(x), *(one[float(v)] for v in speeds))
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
    folder = _open_folder(spec, out, overwrite, fp, table, chunks) if writer else None
    found = [_read_chunk(out, c, fp) if writer else None for c in chunks]
    done = _broadcast_done([r is not None for r in found])
    rows: dict[int, dict] = {}
    for c, r in zip(chunks, found):
        if r is not None:
            rows.update({row["case"]: row for row in r})
            folder.file(c.file)
    reused = sum(done)
    say(f"{len(table)} cases in {len(chunks)} chunks; {reused} already done")
    computed = _compute(spec, table, chunks, done, rows, folder, fp, max_chunks, say)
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


def _open_folder(spec: Spec, out: str, overwrite: bool, fp: str, table, chunks) -> RunFolder:
    """The run folder of the sweep (process 0): another spec's sweep there is refused, or with
    ``overwrite`` its files removed; ``sweep.json`` (the manifest) written first."""
    files = ["sweep.json", *(c.file for c in chunks), "results.csv", "results.json", "summary.json"]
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
    return folder


def _compute(spec, table, chunks, done, rows: dict, folder, fp: str, max_chunks, say) -> int:
    """Fly the chunks not ``done`` (at most ``max_chunks``), one model at a time, each written
    as it finishes (with a ``folder``: process 0) and its rows put in ``rows``; returns how
    many were computed."""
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
        if folder is not None:
            writers.write_json(
                folder.file(c.file),
                {"fingerprint": fp, "chunk": c.index, "cases": list(c.case_ids), "rows": r},
                default=None,
            )
        rows.update({row["case"]: row for row in r})
        computed += 1
        dt = time.perf_counter() - t0
        say(f"chunk {c.index + 1}/{len(chunks)} ({c.path}, {len(c.case_ids)} cases): {dt:.1f} s")
    return computed


def _model(spec: Spec, frequency_hz: float):
    from mjx_bird.physics.morphology import preset

    physics = mjcf.Physics(
        flap_frequency_hz=float(frequency_hz),
        steps_per_degree=int(spec.steps_per_degree),
        aero=spec.aero,
    )
    return model.build(preset(spec.morphology), physics).bird
