"""Data parallelism: the population axis split across every device of every process.

One global ``jax.sharding.Mesh`` with one axis (``AXIS``) over ``jax.devices()``: the local CPU
devices of one process, a GPU, or every device of a multi-controller job (``jax.distributed``,
one process per host or per GPU). A batched pytree placed on it (``shard``) is split along its
leading (population) axis; ``jax.jit`` then partitions the vmapped rollout (each device steps
its share of the population) with no change to the computation. The same code runs on one
device (every function here is then the identity), on several, and on a cluster.

- **One process, several CPU devices.** XLA runs one jitted computation on one thread of the CPU
  backend (measured: a batch-100 MJX rollout gives the same env-steps/s with one core as with
  two). To use every core, the CPU backend is split into one *device* per core
  (``--xla_force_host_platform_device_count``, ``use_all_cores``). The flag must be set before
  JAX creates its CPU backend (before the first array is made), so ``use_all_cores`` is called
  first thing by the command line and the experiment scripts; a library user calls it before
  anything else, or sets ``XLA_FLAGS`` themselves.
- **Several processes** (``initialize_distributed``, before anything else too): every process
  runs the same program on its own data; ``jax.devices()`` lists the devices of all of them.
  Inputs must then be *global* arrays: ``shard`` and ``replicate`` build them from data every
  process holds in full (the same values everywhere, e.g. made from the same seed),
  ``shard_local`` from each process's own rows (``local_rows``); ``gather`` brings a result to
  every process as NumPy. On CPU the processes' collectives go through Gloo over TCP
  (``jax_cpu_collectives_implementation``, JAX 0.10's default, set explicitly here).

Part of the physics core's floor: it imports nothing of the package.
"""

from __future__ import annotations

import os
import warnings
from collections.abc import Sequence

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

_FLAG = "--xla_force_host_platform_device_count"
AXIS = "batch"

#: Environment variables read by ``initialize_distributed`` where an argument is not given.
#: ``JAX_COORDINATOR_ADDRESS`` (and ``JAX_COORDINATOR_BIND_ADDRESS``, ``JAX_LOCAL_DEVICE_IDS``)
#: are read by ``jax.distributed`` itself; JAX takes the process count and id only from a
#: cluster's environment (SLURM, Open MPI, Kubernetes, Cloud TPU), so these two are ours.
ENV_NUM_PROCESSES = "JAX_NUM_PROCESSES"
ENV_PROCESS_ID = "JAX_PROCESS_ID"
#: The variables by which ``jax.distributed`` detects a SLURM job step (srun).
SLURM_ENV = ("SLURM_JOB_ID", "SLURM_STEP_NODELIST", "SLURM_NTASKS", "SLURM_PROCID", "SLURM_LOCALID")


def backend_started() -> bool:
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
    if backend_started():
        if n > 1 and jax.local_device_count() < n and not quiet:
            warnings.warn(
                f"JAX's backend already started with {jax.local_device_count()} device(s); "
                f"call mjx_bird.runtime.parallel.use_all_cores() before any JAX computation",
                stacklevel=2,
            )
        return n
    os.environ["XLA_FLAGS"] = f"{flags} {_FLAG}={n}".strip()
    return n


def xla_flags_problem() -> str | None:
    """Why XLA's CPU backend does not start with this process's ``XLA_FLAGS`` (XLA's own first
    error line, its log prefix dropped), or None where it starts. XLA stops a process at a flag
    it refuses, so the backend is started in a forked child (about a second); nothing is
    checked once this process's backend has started."""
    if backend_started() or not hasattr(os, "fork"):
        return None
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: start the backend, its messages into the pipe
        try:
            os.close(r)
            os.dup2(w, 1)
            os.dup2(w, 2)
            jax.devices("cpu")
            os._exit(0)
        except BaseException:
            os._exit(3)
    os.close(w)
    out, size = [], 0
    while True:
        b = os.read(r, 65536)
        if not b:
            break
        if size < 2**20:
            out.append(b)
            size += len(b)
    os.close(r)
    _, status = os.waitpid(pid, 0)
    if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0:
        return None
    return _xla_reason(b"".join(out).decode("utf-8", "replace"))


def _xla_reason(text: str) -> str:
    import re

    msgs = []
    for line in text.splitlines():
        m = re.match(r"[EF]\d{4} [\d:.]+\s+\d+ \S+\] (.*)", line)
        if m:
            msgs.append(m.group(1).strip())
    for msg in msgs:
        if "did not start with a" in msg:
            return "flags must start with '--' (XLA took them for the name of a file of flags)"
    for pattern in ("Unknown flag", "Couldn't interpret value"):
        for msg in msgs:
            if pattern in msg:
                return msg
    return msgs[0] if msgs else (text.strip().splitlines() or ["it stopped"])[0][:300]


# ---------------------------------------------------------------------------------------------
# Several processes
# ---------------------------------------------------------------------------------------------


def cluster_detected() -> str | None:
    """The cluster ``jax.distributed`` detects from the environment ("slurm", "ompi",
    "k8s", "gcetpu", ...; its automatic methods, not the opt-in mpi4py), or None."""
    try:
        from jax._src.clusters import ClusterEnv

        for env in ClusterEnv._cluster_types:
            if not env.opt_in_only_method and env.is_env_present():
                return env.name or env.__name__
        return None
    except ImportError:  # pragma: no cover - private API moved: SLURM by its variables
        return "slurm" if all(v in os.environ for v in SLURM_ENV) else None


def _env_int(name: str) -> int | None:
    text = os.environ.get(name)
    if text is None or not text.strip():
        return None
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"{name} must be an integer, got {text!r}") from None


def initialize_distributed(
    coordinator_address: str | None = None,
    num_processes: int | None = None,
    process_id: int | None = None,
    local_device_ids: int | Sequence[int] | None = None,
    *,
    bind_address: str | None = None,
    timeout_s: int = 300,
    cpu_collectives: str = "gloo",
) -> bool:
    """Join a multi-controller job (``jax.distributed.initialize``); True if this process is one
    of several, False if there is nothing to join (a single process: nothing is done).

    Each argument not given is read from the environment: ``JAX_COORDINATOR_ADDRESS`` (host:port
    of process 0's coordinator), ``JAX_NUM_PROCESSES``, ``JAX_PROCESS_ID``; otherwise JAX
    detects a cluster (a SLURM step, Open MPI, Kubernetes, Cloud TPU) and takes all of them from
    it. Without an address, a process count or a cluster, this is a single process.
    ``bind_address``: where process 0's coordinator listens (default: every interface, on the
    address's port; ``JAX_COORDINATOR_BIND_ADDRESS``). ``local_device_ids``: the GPUs this
    process uses (default: all it sees; one per process under SLURM or Open MPI).
    ``cpu_collectives``: how CPU processes exchange data ("gloo" over TCP, or "mpi"; a
    ``JAX_CPU_COLLECTIVES_IMPLEMENTATION`` setting stands). ``timeout_s``: how long to wait for
    the other processes to join (RuntimeError after it).

    Must be called before JAX creates a backend (before the first array is made): ValueError
    otherwise. A second call in the same process returns True and does nothing.
    """
    from jax._src import distributed

    if distributed.global_state.client is not None:
        return True
    address = coordinator_address or os.environ.get("JAX_COORDINATOR_ADDRESS")
    n = num_processes if num_processes is not None else _env_int(ENV_NUM_PROCESSES)
    pid = process_id if process_id is not None else _env_int(ENV_PROCESS_ID)
    if n is not None and n < 1:
        raise ValueError(f"the number of processes must be >= 1, got {n}")
    if n is not None and pid is not None and not 0 <= pid < n:
        raise ValueError(f"the process id must be in [0, {n - 1}], got {pid}")
    cluster = cluster_detected()
    if cluster is None and (n == 1 or (address is None and n is None)):
        return False
    if address is None and cluster is None:
        raise ValueError(
            f"{n} processes need a coordinator address (host:port of process 0; "
            "coordinator_address= or JAX_COORDINATOR_ADDRESS)"
        )
    if backend_started():
        raise ValueError(
            "JAX's backend already started: call mjx_bird.runtime.parallel.initialize_distributed() "
            "before any JAX computation"
        )
    if "JAX_CPU_COLLECTIVES_IMPLEMENTATION" not in os.environ:
        jax.config.update("jax_cpu_collectives_implementation", cpu_collectives)
    if "JAX_ENABLE_PREEMPTION_SERVICE" not in os.environ:
        # JAX's preemption notifier takes over SIGTERM (and then ignores it outside a
        # preemption sync point); the command line turns SIGTERM into Ctrl-C itself.
        jax.config.update("jax_enable_preemption_service", False)
    jax.distributed.initialize(
        coordinator_address=address,
        num_processes=n,
        process_id=pid,
        local_device_ids=local_device_ids,
        initialization_timeout=int(timeout_s),
        coordinator_bind_address=bind_address,
    )
    return True


def process_index() -> int:
    return jax.process_index()


def process_count() -> int:
    return jax.process_count()


def is_multiprocess() -> bool:
    return jax.process_count() > 1


# ---------------------------------------------------------------------------------------------
# The global mesh and placement
# ---------------------------------------------------------------------------------------------


def devices() -> list:
    """Every device a population is split across: all processes' (``jax.devices()``)."""
    return jax.devices()


def n_devices() -> int:
    return len(devices())


def mesh() -> Mesh:
    """The global mesh: one axis ``AXIS`` over ``devices()``, in JAX's order (grouped by
    process, so that each process's devices hold one contiguous block of the population)."""
    return Mesh(np.array(devices()), (AXIS,))


def batch_sharding() -> NamedSharding:
    return NamedSharding(mesh(), PartitionSpec(AXIS))


def replicated_sharding() -> NamedSharding:
    return NamedSharding(mesh(), PartitionSpec())


def _leading(tree) -> int | None:
    sizes = {np.shape(x)[0] for x in jax.tree.leaves(tree) if np.ndim(x) > 0}
    return sizes.pop() if len(sizes) == 1 else None


def can_shard(batch: int) -> bool:
    """True if there are several devices and ``batch`` splits evenly across them."""
    n = n_devices()
    return n > 1 and batch % n == 0


def padded_size(batch: int) -> int:
    """The smallest size >= ``batch`` that splits evenly across the devices."""
    n = n_devices()
    return -(-int(batch) // n) * n


def _global(x, sharding: NamedSharding):
    """``x`` (every process holds all of it) as a global array of ``sharding``: each process
    places only the blocks its own devices hold, from its own copy (no transfer, no check that
    the copies agree: they must, by construction)."""
    if isinstance(x, jax.Array) and not x.is_fully_addressable:
        return jax.device_put(x, sharding)  # already global: a reshard on the same devices
    host = np.asarray(x)
    return jax.make_array_from_callback(host.shape, sharding, lambda index: host[index])


def shard(tree):
    """Place a batched pytree (common leading axis, the whole batch on every process) split
    across the devices; the identity with one device or a batch that does not split evenly
    (then it stays where it is: with several processes, each computes the whole batch)."""
    b = _leading(tree)
    if b is None or not can_shard(b):
        return tree
    s = batch_sharding()
    if not is_multiprocess():
        return jax.device_put(tree, s)
    return jax.tree.map(lambda x: _global(x, s), tree)


def local_rows(batch: int) -> slice:
    """The rows of a ``batch`` split across the devices that this process's devices hold."""
    if not can_shard(batch):
        return slice(0, batch)
    per = batch // n_devices()
    ids = [i for i, d in enumerate(devices()) if d.process_index == jax.process_index()]
    lo, hi = min(ids), max(ids) + 1
    if hi - lo != len(ids):  # pragma: no cover - jax.devices() is grouped by process
        raise RuntimeError("this process's devices are not contiguous in jax.devices()")
    return slice(lo * per, hi * per)


def shard_local(tree, batch: int):
    """A global batch of size ``batch`` from each process's own rows (``local_rows(batch)``,
    leading axis; ``jax.make_array_from_process_local_data``). With one process: ``shard``."""
    if not is_multiprocess():
        return shard(tree)
    if not can_shard(batch):
        raise ValueError(
            f"a batch of {batch} does not split evenly across {n_devices()} devices; "
            f"pad it to {padded_size(batch)}"
        )
    s = batch_sharding()
    return jax.tree.map(
        lambda x: jax.make_array_from_process_local_data(
            s, np.asarray(x), (batch, *np.shape(x)[1:])
        ),
        tree,
    )


def replicate(tree):
    """Place a pytree on every device (for the unbatched inputs of a sharded computation)."""
    if n_devices() == 1:
        return tree
    s = replicated_sharding()
    if not is_multiprocess():
        return jax.device_put(tree, s)
    return jax.tree.map(lambda x: _global(x, s), tree)


def constrain(tree):
    """Inside jit: ask for the batch axis of ``tree`` to be split across the devices."""
    b = _leading(tree)
    if b is None or not can_shard(b):
        return tree
    return jax.lax.with_sharding_constraint(tree, batch_sharding())


def constrain_replicated(tree):
    """Inside jit: ask for ``tree`` on every device (an output each process must be able to
    read; the identity with one device)."""
    if n_devices() == 1:
        return tree
    return jax.lax.with_sharding_constraint(tree, replicated_sharding())


def gather(tree):
    """NumPy copies of a pytree on every process: a global array's blocks from every process
    (``multihost_utils.process_allgather``), any other array as it is."""
    from jax.experimental import multihost_utils

    def one(x):
        if isinstance(x, jax.Array) and not x.is_fully_addressable:
            if x.is_fully_replicated:
                return np.asarray(x.addressable_data(0))
            return np.asarray(multihost_utils.process_allgather(x, tiled=True))
        return np.asarray(x)

    return jax.tree.map(one, tree)
