"""Compiled functions, made once per process and shared by every caller.

The library never jits itself (``sim``, ``aero`` and the controllers are pure functions); the
drivers above it compile their outer function here, so that a search, its resumption and a
second run in the same process share one compilation, and compile time is measured in one way:

- ``compiled(fn, static, *args)``: ahead-of-time executable of the jitted ``fn`` for these
  arguments' shapes and the ``static`` keyword arguments, cached;
- ``jit_compile(fn, *args)``: the same for a closure (not cached: the closure is new each call);
- ``cached_jit(key, make)``: a ``jax.jit`` function made by ``make()`` once per hashable ``key``
  (compiled on its first call, as a ``jax.jit`` function is).

Part of the physics core's floor: it imports nothing of the package.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Hashable

import jax
import jax.numpy as jnp
import numpy as np

_EXECUTABLES: dict = {}
_JITTED: dict = {}


def compiled(fn, static: dict, *args) -> tuple[Callable, float]:
    """(executable, compile seconds) of the jitted ``fn`` for these arguments' shapes and the
    ``static`` keyword arguments; compiled once per process (0 s when reused)."""
    leaves, treedef = jax.tree.flatten(args)
    avals = tuple((np.shape(x), jnp.result_type(x)) for x in leaves)
    key = (fn, tuple(sorted(static.items())), treedef, avals)
    if key in _EXECUTABLES:
        return _EXECUTABLES[key], 0.0
    t0 = time.perf_counter()
    exe = fn.lower(*args, **static).compile()
    _EXECUTABLES[key] = exe
    return exe, time.perf_counter() - t0


def jit_compile(fn: Callable, *args) -> tuple[Callable, float]:
    """(executable, compile seconds) of ``jax.jit(fn)`` for these arguments, compiled now."""
    t0 = time.perf_counter()
    exe = jax.jit(fn).lower(*args).compile()
    return exe, time.perf_counter() - t0


def clear() -> None:
    """Forget every cached executable and jitted function (and JAX's own caches), so that
    their compiled code can be freed: a process that compiles hundreds of MJX programs (a test
    session) otherwise keeps them all mapped and can exceed the kernel's memory-map limit."""
    _EXECUTABLES.clear()
    _JITTED.clear()
    jax.clear_caches()


def cached_jit(key: Hashable, make: Callable[[], Callable]) -> Callable:
    """``jax.jit(make())``, made once per ``key``."""
    if key not in _JITTED:
        _JITTED[key] = jax.jit(make())
    return _JITTED[key]
