"""A trained policy on disk: ``policy.npz`` (the flat float32 weights) and ``policy.json`` beside
it (the architecture, the observation and action spec, the aerodynamic model, the training
command and seed). Both written atomically; read back with every problem as one ValueError
line."""

from __future__ import annotations

import json
import os
import zipfile

import numpy as np

from mjx_bird.io import writers
from mjx_bird.io.readers import read_json

#: The format ``policy.json`` says it is.
POLICY_FORMAT = "mjx_bird.policy/1"
#: The largest policy file read, bytes (a few thousand float32 weights are ~10 kB).
MAX_POLICY_BYTES = 16 * 2**20


def json_path(npz_path: str) -> str:
    """``policy.json`` beside ``npz_path`` (its name with .json for .npz)."""
    root, _ = os.path.splitext(npz_path)
    return root + ".json"


def write_policy(path: str, weights, meta: dict) -> tuple[str, str]:
    """Write ``weights`` to ``path`` (.npz) and ``meta`` (with the format) to its .json."""
    w = np.asarray(weights, np.float32).reshape(-1)
    writers.write_npz(path, {"weights": w})
    meta = {"format": POLICY_FORMAT, **meta, "n_weights": int(w.size)}
    writers.write_json(json_path(path), meta)
    return path, json_path(path)


def read_policy(path: str) -> tuple[np.ndarray, dict]:
    """(weights float32 (n,), meta) of a policy file; ValueError (one line) naming the problem:
    missing, not a policy archive, weights not finite, no or a different .json beside it."""
    if not os.path.exists(path):
        raise ValueError(f"policy file {path} does not exist")
    if not os.path.isfile(path):
        raise ValueError(f"policy file {path} is not a regular file")
    if os.path.getsize(path) > MAX_POLICY_BYTES:
        raise ValueError(f"policy file {path} is over {MAX_POLICY_BYTES // 2**20} MiB")
    try:
        with np.load(path, allow_pickle=False) as z:
            if "weights" not in z.files:
                raise ValueError("no 'weights' array")
            w = np.asarray(z["weights"])
    except (OSError, ValueError, TypeError, EOFError, AttributeError, zipfile.BadZipFile) as e:
        raise ValueError(f"{path} is not a policy file ({' '.join(str(e).split())})") from None
    if w.ndim != 1 or w.dtype.kind != "f":
        raise ValueError(f"{path}: weights must be a 1-D float array, got {w.dtype}{w.shape}")
    if not np.all(np.isfinite(w)):
        raise ValueError(f"{path}: weights are not all finite")
    meta_path = json_path(path)
    if not os.path.isfile(meta_path):
        raise ValueError(f"{path}: its description {meta_path} is missing")
    try:
        meta = read_json(meta_path, "policy description")
    except (OSError, ValueError) as e:
        raise ValueError(" ".join(str(e).split())) from None
    if not isinstance(meta, dict) or meta.get("format") != POLICY_FORMAT:
        raise ValueError(f"{meta_path} is not a policy description of format {POLICY_FORMAT}")
    if meta.get("n_weights") != int(w.size):
        raise ValueError(
            f"{path} holds {w.size} weights, its description says {meta.get('n_weights')!r}"
        )
    return w.astype(np.float32), meta


def dumps(meta: dict) -> str:
    return json.dumps(meta, sort_keys=True)
