"""Data parallelism over the CPU cores: the population axis split across XLA host devices.

XLA runs one jitted computation on one thread of the CPU backend (measured: a batch-100 MJX
rollout gives the same env-steps/s with one core as with two). To use every core, the CPU backend
is split into one *device* per core (``--xla_force_host_platform_device_count``) and the batch
axis of a population is sharded across them; ``jax.jit`` then partitions the vmapped rollout
(each device steps its share of the population) with no change to the computation.

The flag must be set before JAX creates its CPU backend (before the first array is made), so
``use_all_cores`` is called first thing by the command line and the experiment scripts; a library
user calls it before anything else, or sets ``XLA_FLAGS`` themselves. Without it there is one
device and every function here is the identity.
"""

from __future__ import annotations

import os
import warnings

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

_FLAG = "--xla_force_host_platform_device_count"
AXIS = "batch"


def _backend_started() -> bool:
    try:
        from jax._src import xla_bridge

        return bool(xla_bridge._backends)
    except Exception:  # pragma: no cover - private API moved: assume started, do nothing
        return True


def use_all_cores(n: int | None = None, quiet: bool = False) -> int:
    """Ask for ``n`` (default: the machine's cores) CPU devices; returns the count requested.

    Sets ``XLA_FLAGS`` if JAX's backend has not started and the flag is not already set (then
    the user's setting stands). Once the backend is up it does nothing and warns (unless
    ``quiet``: the command line called in-process by a test or a notebook).
    """
    n = int(n or os.cpu_count() or 1)
    if n < 1:
        raise ValueError(f"the number of CPU devices must be >= 1, got {n}")
    flags = os.environ.get("XLA_FLAGS", "")
    if _FLAG in flags:
        return n
    if _backend_started():
        if n > 1 and jax.local_device_count() < n and not quiet:
            warnings.warn(
                f"JAX's backend already started with {jax.local_device_count()} device(s); "
                f"call mjx_bird.parallel.use_all_cores() before any JAX computation",
                stacklevel=2,
            )
        return n
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={n}".strip()
    return n


def devices() -> list:
    """The local devices a population is split across."""
    return jax.local_devices()


def n_devices() -> int:
    return len(devices())


def mesh() -> Mesh:
    return Mesh(np.array(devices()), (AXIS,))


def _leading(tree) -> int | None:
    sizes = {np.shape(x)[0] for x in jax.tree.leaves(tree) if np.ndim(x) > 0}
    return sizes.pop() if len(sizes) == 1 else None


def can_shard(batch: int) -> bool:
    """True if there are several devices and ``batch`` splits evenly across them."""
    n = n_devices()
    return n > 1 and batch % n == 0


def shard(tree):
    """Place a batched pytree (common leading axis) split across the devices; the identity with
    one device or a batch that does not split evenly (then everything stays on device 0)."""
    b = _leading(tree)
    if b is None or not can_shard(b):
        return tree
    return jax.device_put(tree, NamedSharding(mesh(), PartitionSpec(AXIS)))


def replicate(tree):
    """Place a pytree on every device (for the unbatched inputs of a sharded computation)."""
    if n_devices() == 1:
        return tree
    return jax.device_put(tree, NamedSharding(mesh(), PartitionSpec()))


def constrain(tree):
    """Inside jit: ask for the batch axis of ``tree`` to be split across the devices."""
    b = _leading(tree)
    if b is None or not can_shard(b):
        return tree
    return jax.lax.with_sharding_constraint(tree, NamedSharding(mesh(), PartitionSpec(AXIS)))
