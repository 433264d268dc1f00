"""Checkpoints of the per-degree search: one npz after the initialisation and every degree.

It holds the optimiser and vehicle state arrays, the RNG key, the per-degree results, the
committed flight's records and the counters, and a fingerprint of what must match to resume
(settings, optimiser parameters, seed, start state, desired positions). It is written to a
temporary file in the same folder, fsynced and moved into place with ``os.replace``: a kill
leaves the previous checkpoint intact.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import zipfile
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.ga.config import SearchConfig
from mjx_bird.physics import sim

CHECKPOINT_VERSION = 2


def _hash_arrays(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def fingerprint(config: SearchConfig, params, seed: int, start: sim.State, desired) -> dict:
    """What must match for a checkpoint to be resumed: settings, seed, start state, targets."""
    p = {f.name: np.asarray(getattr(params, f.name)).tolist() for f in dataclasses.fields(params)}
    return {
        "version": CHECKPOINT_VERSION,
        "config": _settings(config),
        "params": p,
        "seed": int(seed),
        "start": _hash_arrays(start.data.qpos, start.data.qvel, start.data.time, start.theta),
        "desired": _hash_arrays(desired),
    }


def _settings(config: SearchConfig) -> dict:
    """The config's fields, without the memetic step's while it is off: a checkpoint written
    before that step existed resumes."""
    settings = dataclasses.asdict(config)
    if not config.polish:
        for k in ("polish", "polish_mode", "polish_rate"):
            settings.pop(k)
    return settings


RESULT_ARRAYS = (
    "fitness",
    "genes",
    "com",
    "times",
    "evaluations",
    "population_evaluations",
    "degrees",
    "generations",
    "polish_steps",
)


def save_checkpoint(path: str, fp: dict, degree: int, opt_state, sim_state, key, res):
    """Atomically write the search after ``degree`` degrees (temp file + fsync + os.replace):
    optimiser and committed vehicle state arrays, RNG key, per-degree results, the committed
    flight's records, counters."""
    leaves = jax.tree.leaves((opt_state, sim_state))
    arrays = {f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update({k: getattr(res, k) for k in RESULT_ARRAYS})
    arrays.update({f"record_{k}": v for k, v in res.records.items()})
    arrays.update(
        fingerprint=np.asarray(json.dumps(fp, sort_keys=True)),
        degree=np.asarray(degree, np.int64),
        key=np.asarray(key),
        desired=res.desired,
        failed=np.asarray(res.failed, np.int64),
        compile_s=np.asarray(res.compile_s),
        run_s=np.asarray(res.run_s),
        checkpoint_s=np.asarray(res.checkpoint_s),
        sessions=np.asarray(res.sessions, np.int64),
    )
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, f".{os.path.basename(path)}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checkpoint(path: str) -> dict:
    """The arrays of a checkpoint (``fingerprint`` decoded to a dict). FileNotFoundError if
    absent; ValueError if it is not a readable checkpoint of this format."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"no checkpoint at {path!r}")
    if not os.path.isfile(path):
        raise ValueError(f"{path} is not a GA checkpoint (not a regular file)")
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an .npz archive")
        with z:
            data = {k: z[k] for k in z.files}
        data["fingerprint"] = json.loads(str(data["fingerprint"]))
        degree = int(data["degree"])
        n_degrees = len(data["fitness"])
    except (
        OSError,
        ValueError,
        TypeError,
        KeyError,
        EOFError,
        RecursionError,
        zipfile.BadZipFile,
    ) as e:
        raise ValueError(
            f"{path} is not a readable GA checkpoint ({type(e).__name__}: {e})"
        ) from None
    fp = data["fingerprint"]
    if not isinstance(fp, dict):
        raise ValueError(
            f"{path}: its fingerprint is a JSON {type(fp).__name__}, not the object a GA "
            "checkpoint holds: start the run again in a new folder"
        )
    version = fp.get("version")
    if version != CHECKPOINT_VERSION:
        raise ValueError(
            f"{path} is a GA checkpoint of format {version}; this version of mjx_bird reads "
            f"format {CHECKPOINT_VERSION} only: start the run again in a new folder"
        )
    if not 0 <= degree <= n_degrees:
        raise ValueError(f"{path}: degree {degree} outside [0, {n_degrees}]")
    return data


def restore(data: dict, template) -> Any:
    leaves_t, treedef = jax.tree.flatten(template)
    n = sum(k.startswith("leaf_") for k in data)
    if n != len(leaves_t):
        raise ValueError(f"checkpoint holds {n} state arrays, this search needs {len(leaves_t)}")
    leaves = []
    for i, t in enumerate(leaves_t):
        a = data[f"leaf_{i:04d}"]
        if a.shape != t.shape or a.dtype != t.dtype:
            raise ValueError(
                f"checkpoint state array {i} is {a.dtype}{a.shape}, expected {t.dtype}{t.shape}"
            )
        leaves.append(jnp.asarray(a))
    return jax.tree.unflatten(treedef, leaves)
