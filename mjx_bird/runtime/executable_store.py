"""Compiled programs kept on disk whole, so that a later process skips tracing, lowering and
compiling them.

JAX's persistent compilation cache (``executables.use_persistent_cache``) saves XLA's compile,
but a process must still trace the Python function and lower it to HLO to find the cache's key
(about 1.5 s for a flight's chunk). This store keys a serialised executable
(``jax.experimental.serialize_executable``) by what determines the program, all known before
tracing:

- the caller's name of the function and its static settings (``name``, ``static``), whose
  ``repr`` must be stable across processes: one that shows a memory address (``0x...``: a
  function or an object without a value ``repr``) is never stored;
- the source of this package (every ``.py`` file and package data file), so any change of the
  code compiles anew;
- the arguments' tree structure, which holds every static field of the model (the MJCF text,
  ``Physics``, ``Morphology`` and MJX's static arrays), and each leaf's shape, dtype, weak type
  and sharding;
- the versions of Python, jax, jaxlib, mujoco, mujoco-mjx, flax and numpy, the devices
  (platform, kind, count), ``XLA_FLAGS`` and the JAX settings that change a program.

Only a program this process compiled is stored. One that JAX's persistent cache supplied instead
(its HLO was in that cache, our key not, e.g. after a change of this package's source) is used
but not stored: re-serialised, it lacks kernels ("NOT_FOUND: Function compare_reduce_fusion not
found" when a later process runs it; measured with jaxlib 0.10.2 on CPU).

An entry is ``<sha256 of the key>.jaxexe`` in the store's folder, written to a temporary file
and renamed into place, with a checksum of its payload. A missing, unreadable, corrupt or
mismatching entry, or any error while loading or storing, falls back to ``lower().compile()``
without a word (``stats`` counts what happened). The store is off in a multi-process job.
Entries are trusted as any file of the user's own cache folder is (loading an executable can
run code: never point the store at a folder others can write). Entries of older sources or
libraries are not removed (a few MB each); deleting the folder is always safe.

Part of the physics core's floor: it imports nothing of the package.
"""

from __future__ import annotations

import hashlib
import os
import pickle
import sys
import tempfile
from importlib import metadata

import jax

from mjx_bird.runtime import interrupts

#: Format of an entry; a different one is a mismatch (2: entries from JAX's cache never stored).
FORMAT = 2
_MAGIC = b"mjx_bird executable\n"
_PACKAGES = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "flax", "numpy")
_CONFIG = (
    "jax_enable_x64",
    "jax_default_matmul_precision",
    "jax_default_prng_impl",
    "jax_threefry_partitionable",
    "jax_numpy_rank_promotion",
)

_DIR: list[str | None] = [None]
_ENVIRONMENT: list[str] = []
#: What the store did in this process: loaded, stored, compiled (not found), failed (an entry
#: that could not be read or written), unkeyed (no stable key: compiled, not stored),
#: from_jax_cache (not found here, supplied by JAX's persistent cache: not stored).
stats = {"loaded": 0, "stored": 0, "compiled": 0, "failed": 0, "unkeyed": 0, "from_jax_cache": 0}
#: Hits of JAX's persistent compilation cache in this process (``jax.monitoring``).
_JAX_CACHE_HITS = [0]
_LISTENING = [False]


def _count_jax_cache_hits(event: str, **_) -> None:
    if event == "/jax/compilation_cache/cache_hits":
        _JAX_CACHE_HITS[0] += 1


def _listen() -> None:
    if not _LISTENING[0]:
        jax.monitoring.register_event_listener(_count_jax_cache_hits)
        _LISTENING[0] = True


def set_directory(directory: str | None) -> None:
    """Keep executables in ``directory`` (made on the first store); None turns the store off."""
    _DIR[0] = os.path.abspath(directory) if directory else None


def directory() -> str | None:
    return _DIR[0]


def package_files() -> list:
    """The package's files the key covers (paths relative to the package root, sorted): every
    source and data file of ``mjx_bird``, not only this floor's."""
    root = _package_root()
    out = []
    for base, dirs, files in os.walk(root):
        dirs[:] = sorted(d for d in dirs if d != "__pycache__")
        out.extend(
            os.path.relpath(os.path.join(base, n), root)
            for n in sorted(files)
            if not n.endswith((".pyc", ".pyo"))
        )
    return out


def _package_root() -> str:
    """The ``mjx_bird`` package's folder (this module sits in its ``runtime`` floor)."""
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _source_digest() -> str:
    root = _package_root()
    h = hashlib.sha256()
    for rel in package_files():
        h.update(rel.encode())
        with open(os.path.join(root, rel), "rb") as f:
            h.update(f.read())
    return h.hexdigest()


def _version(package: str) -> str:
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "absent"


def environment() -> str:
    """Everything outside the call that changes a compiled program (computed once)."""
    if not _ENVIRONMENT:
        devices = jax.devices()
        parts = [
            f"format={FORMAT}",
            f"python={sys.version}",
            *(f"{p}={_version(p)}" for p in _PACKAGES),
            f"source={_source_digest()}",
            f"platform={devices[0].platform}",
            f"kind={devices[0].device_kind}",
            f"devices={len(devices)}",
            f"XLA_FLAGS={os.environ.get('XLA_FLAGS', '')}",
            *(f"{c}={getattr(jax.config, c)!r}" for c in _CONFIG),
        ]
        _ENVIRONMENT.append("\n".join(parts))
    return _ENVIRONMENT[0]


def _leaf(x) -> str:
    a = jax.typeof(x)
    sharding = repr(x.sharding) if isinstance(x, jax.Array) else "host"
    return f"{a.dtype}{tuple(a.shape)}{'w' if getattr(a, 'weak_type', False) else ''} {sharding}"


class Unstable(ValueError):
    """A value whose text would differ between processes (it shows a memory address)."""


def _stable(x) -> str:
    """A text of ``x`` that is the same in every process that holds an equal value: NumPy
    arrays (also wrapped, as MJX wraps its static arrays) by dtype, shape and a digest of their
    bytes; containers and dataclasses element by element; anything else by its ``repr``, which
    must not show a memory address (``Unstable``)."""
    import dataclasses

    import numpy as np

    array = getattr(x, "array", None) if type(x).__name__.endswith("HashWrapper") else None
    if isinstance(array, np.ndarray):
        x = array
    if isinstance(x, np.ndarray):
        digest = hashlib.sha256(np.ascontiguousarray(x).tobytes()).hexdigest()[:32]
        return f"array({x.dtype}, {x.shape}, {digest})"
    if isinstance(x, (tuple, list)):
        return f"{type(x).__name__}({', '.join(map(_stable, x))})"
    if isinstance(x, dict):
        items = sorted((_stable(k), _stable(v)) for k, v in x.items())
        return "{" + ", ".join(f"{k}: {v}" for k, v in items) + "}"
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        fields = ", ".join(f"{f.name}={_stable(getattr(x, f.name))}" for f in dataclasses.fields(x))
        return f"{type(x).__qualname__}({fields})"
    text = repr(x)
    if " at 0x" in text or "object at" in text:
        raise Unstable(text[:200])
    return text


def _tree_text(tree) -> str:
    """The structure of a pytree with its static data (``_stable``), node by node."""
    node = tree.node_data()
    children = ", ".join(_tree_text(c) for c in tree.children())
    if node is None:
        return "*" if tree.num_leaves == 1 and not tree.children() else f"({children})"
    kind, aux = node
    return f"{kind.__module__}.{kind.__qualname__}[{_stable(aux)}]({children})"


def key(name: str, static, args: tuple) -> str | None:
    """The sha256 key of ``name`` called with the static settings ``static`` on ``args``; None
    where it cannot be made stable (a value whose text shows a memory address)."""
    leaves, tree = jax.tree.flatten(args)
    try:
        head = "\n".join([_stable(name), _stable(static), _tree_text(tree)])
    except Unstable:
        return None
    text = "\n".join([environment(), head, *map(_leaf, leaves)])
    return hashlib.sha256(text.encode()).hexdigest()


def path(k: str) -> str | None:
    """The entry of key ``k`` (None while the store is off)."""
    d = _DIR[0]
    return None if d is None else os.path.join(d, f"{k}.jaxexe")


def load(k: str, args: tuple):
    """The executable stored under ``k`` for arguments like ``args``, or None."""
    from jax.experimental import serialize_executable

    p = path(k)
    if p is None or not os.path.exists(p):
        return None
    try:
        with open(p, "rb") as f:
            blob = f.read()
        if not blob.startswith(_MAGIC):
            raise ValueError("not an entry")
        digest, payload = blob[len(_MAGIC) : len(_MAGIC) + 32], blob[len(_MAGIC) + 32 :]
        if hashlib.sha256(payload).digest() != digest:
            raise ValueError("checksum mismatch")
        fmt, stored_key, serialized, out_tree, device_ids = pickle.loads(payload)
        if fmt != FORMAT or stored_key != k:
            raise ValueError("another key or format")
        by_id = {d.id: d for d in jax.local_devices()}
        devices = [by_id[i] for i in device_ids]
        in_tree = jax.tree.structure((tuple(args), {}))
        exe = serialize_executable.deserialize_and_load(
            serialized, in_tree, out_tree, execution_devices=devices
        )
    except Exception:
        stats["failed"] += 1
        return None
    stats["loaded"] += 1
    return exe


def save(k: str, exe) -> bool:
    """Store the compiled ``exe`` under ``k`` (atomically); False where it cannot be."""
    from jax.experimental import serialize_executable

    p = path(k)
    if p is None:
        return False
    tmp = None
    try:
        serialized, _, out_tree = serialize_executable.serialize(exe)
        # the devices it runs on, in its order (a loaded program must be given the same)
        device_ids = [d.id for d in exe.runtime_executable().local_devices()]
        payload = (FORMAT, k, serialized, out_tree, device_ids)
        payload = pickle.dumps(payload, protocol=pickle.HIGHEST_PROTOCOL)
        os.makedirs(os.path.dirname(p), exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=os.path.dirname(p), prefix=".tmp-", suffix=".jaxexe")
        with os.fdopen(fd, "wb") as f:
            f.write(_MAGIC + hashlib.sha256(payload).digest() + payload)
        os.replace(tmp, p)
    except Exception:
        stats["failed"] += 1
        if tmp is not None and os.path.exists(tmp):
            try:
                os.unlink(tmp)
            except OSError:
                pass
        return False
    stats["stored"] += 1
    return True


def load_or_compile(jitted, name: str, static: dict, args: tuple):
    """The executable of ``jitted(*args, **static)``: from the store when it holds it, else
    ``jitted.lower(*args, **static).compile()`` (then stored). Only ``args`` are passed when it
    is called; ``static`` are ``jitted``'s static keyword arguments (hashable, stable reprs)."""
    k = None
    if _DIR[0] is not None and jax.process_count() == 1:
        try:
            k = key(name, tuple(sorted(static.items())), args)
        except Exception:
            k = None
        if k is None:
            stats["unkeyed"] += 1
        else:
            exe = load(k, args)
            if exe is not None:
                return exe
    _listen()
    hits = _JAX_CACHE_HITS[0]
    # traced here, compiled in a thread an interrupt does not wait for (interrupts.call)
    exe = interrupts.call(jitted.lower(*args, **static).compile)
    if _JAX_CACHE_HITS[0] != hits:
        stats["from_jax_cache"] += 1  # re-serialised it would lack kernels: not stored
    else:
        stats["compiled"] += 1
        if k is not None:
            save(k, exe)
    return exe
