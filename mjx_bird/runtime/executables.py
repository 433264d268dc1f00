"""Compiled functions, made once per process and shared by every caller.

The library never jits itself (``sim``, ``aero`` and the controllers are pure functions); the
drivers above it compile their outer function here, so that a search, its resumption and a
second run in the same process share one compilation, and compile time is measured in one way:

- ``compiled(fn, static, *args)``: ahead-of-time executable of the jitted ``fn`` for these
  arguments' shapes and the ``static`` keyword arguments, cached; with the persistent cache on,
  also kept on disk whole (``executable_store``), so that a later process loads it without
  tracing or lowering ``fn``;
- ``jit_compile(fn, *args)``: the same for a closure (not cached: the closure is new each call);
- ``cached_jit(key, make)``: a ``jax.jit`` function made by ``make()`` once per hashable ``key``
  (compiled on its first call, as a ``jax.jit`` function is);
- ``identity(config)``: the value that names a frozen config (a controller, its gains, its
  reference) to these caches, read off its fields, or None where something in it has no name;
- ``use_persistent_cache(directory)``: JAX's persistent compilation cache in ``directory``, so
  that a later process compiling the same programs loads them from disk (the command line turns
  it on by default: ``default_cache_dir``).

Part of the physics core's floor: it imports only ``executable_store`` and ``interrupts``.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Callable, Hashable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.runtime import executable_store, interrupts

_EXECUTABLES: dict = {}
_JITTED: dict = {}


def compiled(fn, static: dict, *args, name: str | None = None) -> tuple[Callable, float]:
    """(executable, compile seconds) of the jitted ``fn`` for these arguments' shapes and the
    ``static`` keyword arguments; compiled once per process (0 s when reused), or loaded from
    the executable store (``use_persistent_cache``).

    ``name`` identifies ``fn`` to the store across processes (with ``static`` and the
    arguments' structure it must determine the program); by default ``fn``'s module and
    qualified name, and a closure (whose captured values nothing names) is not stored.
    """
    leaves, treedef = jax.tree.flatten(args)
    avals = tuple((np.shape(x), jnp.result_type(x), _weak(x)) for x in leaves)
    key = (fn, tuple(sorted(static.items())), treedef, avals)
    if key in _EXECUTABLES:
        return _EXECUTABLES[key], 0.0
    t0 = time.perf_counter()
    name = name or _name_of(fn)
    if name is None:
        # traced here, compiled in a thread an interrupt does not wait for (interrupts.call)
        exe = interrupts.call(fn.lower(*args, **static).compile)
    else:
        exe = executable_store.load_or_compile(fn, name, static, args)
    _EXECUTABLES[key] = exe
    return exe, time.perf_counter() - t0


def _weak(x) -> bool:
    """Whether ``x`` is weakly typed (a Python scalar, or an array made from one): a program
    compiled for one kind is not called with the other."""
    if isinstance(x, (bool, int, float, complex)):
        return True
    return bool(getattr(x, "weak_type", False))


def strong(tree):
    """``tree`` with every weakly typed array leaf made strongly typed (same dtype and values).
    A state made fresh (Python scalars give weak types) and the same state read back from a
    checkpoint (strong types) then key one program, not two (``compiled``)."""

    def leaf(x):
        return jnp.asarray(x, dtype=x.dtype) if isinstance(x, jax.Array) and _weak(x) else x

    return jax.tree.map(leaf, tree)


def _name_of(fn) -> str | None:
    f = getattr(fn, "__wrapped__", fn)
    module, qualname = getattr(f, "__module__", None), getattr(f, "__qualname__", None)
    if not module or not qualname or "<" in qualname:
        return None
    return f"{module}.{qualname}"


def jit_compile(fn: Callable, *args) -> tuple[Callable, float]:
    """(executable, compile seconds) of ``jax.jit(fn)`` for these arguments, compiled now."""
    t0 = time.perf_counter()
    exe = interrupts.call(jax.jit(fn).lower(*args).compile)
    return exe, time.perf_counter() - t0


def clear() -> None:
    """Forget every cached executable and jitted function (and JAX's own caches), so that
    their compiled code can be freed: a process that compiles hundreds of MJX programs (a test
    session) otherwise keeps them all mapped and can exceed the kernel's memory-map limit."""
    _EXECUTABLES.clear()
    _JITTED.clear()
    jax.clear_caches()


def identity(config):
    """A hashable value, the same in every process, that names ``config`` to the compile caches
    (``cached_jit``'s key, ``compiled``'s ``name``), or None where part of it has no such name.

    Read off the value, never assembled by its caller: a frozen dataclass is named by its type
    and its fields (those made from the others, ``init=False``, left out), a tuple, list or dict
    by its items, a NumPy array by its dtype, shape and bytes, a number, string or None by its
    type and value; an object with a ``cache_identity()`` method by what that returns. Anything
    else (a function, a closure, a JAX array) has none: two closures that capture different
    values look alike.
    """
    if hasattr(config, "cache_identity"):
        return config.cache_identity()
    if config is None or isinstance(config, (bool, int, float, complex, str, bytes, np.generic)):
        return (type(config).__name__, config)
    if isinstance(config, np.ndarray):
        return ("ndarray", config.dtype.str, config.shape, config.tobytes())
    if isinstance(config, (tuple, list)):
        items = tuple(identity(x) for x in config)
        return None if any(x is None for x in items) else (type(config).__name__, items)
    if isinstance(config, dict):
        items = tuple((k, identity(v)) for k, v in sorted(config.items()))
        return None if any(v is None for _, v in items) else ("dict", items)
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        if not config.__dataclass_params__.frozen:
            return None
        items = tuple(
            (f.name, identity(getattr(config, f.name)))
            for f in dataclasses.fields(config)
            if f.init
        )
        if any(v is None for _, v in items):
            return None
        return (f"{type(config).__module__}.{type(config).__qualname__}", items)
    return None


def cached_jit(key: Hashable, make: Callable[[], Callable]) -> Callable:
    """``jax.jit(make())``, made once per ``key``."""
    if key not in _JITTED:
        _JITTED[key] = jax.jit(make())
    return _JITTED[key]


#: Environment variable naming the command line's compilation cache folder ("off": none).
CACHE_ENV = "MJX_BIRD_CACHE"
#: Programs that compile faster than this (s) are not written to the persistent cache (0: every
#: program is, so that which programs a run caches does not depend on the machine's load).
CACHE_MIN_COMPILE_S = 0.0
#: Sub-folder of the cache folder holding whole executables (``executable_store``).
STORE_SUBDIR = "executables"


def default_cache_dir() -> str | None:
    """The persistent cache folder: ``$MJX_BIRD_CACHE`` (``off`` or empty: no cache), else
    ``$XDG_CACHE_HOME/mjx_bird/xla`` (``~/.cache/mjx_bird/xla``)."""
    env = os.environ.get(CACHE_ENV)
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else env
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return os.path.join(base, "mjx_bird", "xla")


def cache_problem(directory: str) -> str | None:
    """Why ``directory`` cannot hold the persistent cache (made if missing), or None."""
    try:
        if os.path.lexists(directory) and not os.path.isdir(directory):
            return "not a folder"
        os.makedirs(directory, exist_ok=True)
        if not os.access(directory, os.W_OK | os.X_OK):
            return "not writable"
    except OSError as e:
        return e.strerror or str(e)
    return None


def use_persistent_cache(directory: str | None) -> str | None:
    """Turn on JAX's persistent compilation cache in ``directory`` (made if missing); None, or
    a folder that cannot be made or written, leaves it off. Returns the folder used, or None.
    Whole executables go to its ``STORE_SUBDIR`` (``executable_store``).

    The cache keys every program on its HLO, the compile options, the backend and the JAX
    version, so a changed program or library compiles anew; a cached program is the same
    executable (a run loaded from the cache repeats a compiled one bit for bit: tests/test_cli.py).
    """
    executable_store.set_directory(None)
    if not directory or cache_problem(directory) is not None:
        return None
    jax.config.update("jax_compilation_cache_dir", os.path.abspath(directory))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    executable_store.set_directory(os.path.join(directory, STORE_SUBDIR))
    return directory
