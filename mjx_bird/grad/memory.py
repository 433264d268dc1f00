"""Memory of the backward pass of the wingbeat loss, with and without rematerialisation:
residuals found by tracing, and the peak RSS and XLA temporaries of one value-and-gradient
measured in fresh subprocesses.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
from collections.abc import Sequence

import jax
import jax.numpy as jnp

from mjx_bird.grad.loss import REMAT_MODES, Problem, reference, start_state, wingbeat_loss
from mjx_bird.physics import sim
from mjx_bird.physics.constants import NGENE
from mjx_bird.runtime.executables import jit_compile


def residual_bytes(
    bird, state: sim.State, desired, remat: str = "none", segment_degrees: int = 30
) -> int:
    """Bytes the reverse pass of ``wingbeat_loss`` keeps from its forward pass (the VJP's
    residuals, found by tracing only: ``jax.eval_shape`` of ``jax.vjp``). Deterministic."""
    desired = jnp.asarray(desired, jnp.float32)
    nbeat = max(1, math.ceil(desired.shape[0] / 360))

    def residuals(z, bird, state, desired):
        def f(z):
            return wingbeat_loss(z, bird, state, desired, remat, segment_degrees)[0]

        return jax.vjp(f, z)[1]

    shapes = jax.eval_shape(residuals, jnp.zeros((nbeat, NGENE)), bird, state, desired)
    return int(sum(math.prod(x.shape) * x.dtype.itemsize for x in jax.tree.leaves(shapes)))


def _peak_rss_bytes() -> int:
    """Peak resident set size of this process (VmHWM, bytes; ru_maxrss where /proc is absent)."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def _reset_peak_rss() -> bool:
    """Reset VmHWM to the current RSS (Linux >= 4.0: write 5 to /proc/self/clear_refs)."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def measure_memory(
    wingbeats: int, remat: str, segment_degrees: int = 30, aero: str = "paper"
) -> dict:
    """In this process: compile value-and-gradient of the loss over ``wingbeats`` wingbeats
    (on the aerodynamic model ``aero``), then measure the peak RSS of one evaluation (VmHWM reset
    after compilation) and XLA's compiled memory analysis. Meant to run in a fresh subprocess
    (``memory_report``)."""
    from mjx_bird.physics import model

    bird = model.build(physics=model.Physics(aero=aero)).bird
    problem = Problem(wingbeats=wingbeats)
    state = start_state(bird, problem)
    desired, _, _ = reference(bird, state, problem)
    desired = jnp.asarray(desired)
    z = jnp.zeros((wingbeats, NGENE))

    def vg(z, bird, state, desired):
        return jax.value_and_grad(wingbeat_loss, has_aux=True)(
            z, bird, state, desired, remat, segment_degrees
        )

    exe, compile_s = jit_compile(vg, z, bird, state, desired)
    ma = exe.memory_analysis()
    rss_before = _peak_rss_bytes()
    reset = _reset_peak_rss()
    base = _peak_rss_bytes()
    t0 = time.perf_counter()
    (loss, _), g = jax.block_until_ready(exe(z, bird, state, desired))
    run_s = time.perf_counter() - t0
    peak = _peak_rss_bytes()
    return {
        "wingbeats": wingbeats,
        "remat": remat,
        "segment_degrees": segment_degrees,
        "residual_bytes": residual_bytes(bird, state, desired, remat, segment_degrees),
        "xla_temp_bytes": int(getattr(ma, "temp_size_in_bytes", -1)),
        "peak_rss_process_bytes": int(max(rss_before, peak)),
        "peak_rss_run_bytes": int(peak) if reset else None,
        "rss_increase_run_bytes": int(peak - base) if reset else None,
        "compile_s": compile_s,
        "run_s": run_s,
        "loss_m2": float(loss),
        "grad_norm": float(jnp.linalg.norm(g)),
    }


def memory_report(
    wingbeats: Sequence[int] = (1, 2),
    modes: Sequence[str] = REMAT_MODES,
    segment_degrees: int = 30,
    timeout_s: float = 1800.0,
    aero: str = "paper",
) -> list[dict]:
    """``measure_memory`` for every (wingbeats, mode) on the aerodynamic model ``aero``, each in
    its own Python subprocess so that the peak RSS of one does not hide another's."""
    rows = []
    for w in wingbeats:
        for m in modes:
            code = (
                "import json; from mjx_bird.grad import memory; "
                f"print('RESULT' + json.dumps(memory.measure_memory({w}, {m!r}, "
                f"{segment_degrees}, {aero!r})))"
            )
            p = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout_s
            )
            line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
            if p.returncode or not line:
                raise RuntimeError(
                    f"memory measurement ({w} wingbeats, {m}) failed: "
                    f"{p.stderr.strip().splitlines()[-1:]}"
                )
            rows.append(json.loads(line[0][len("RESULT") :]))
    return rows
