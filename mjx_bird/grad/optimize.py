"""Gradient descent on the wingbeat loss with optax: settings, the loop, its result.

``optimize`` jits once at its outer edge (``executables.compiled`` of ``loss_and_grad``, shared
by every caller with the same shapes); the optax update runs outside it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_bird.grad.loss import REMAT_MODES, decode, wingbeat_loss
from mjx_bird.physics import sim
from mjx_bird.physics.constants import NGENE
from mjx_bird.runtime.executables import compiled

OPTIMIZERS = ("adam", "adamw", "sgd", "lbfgs")


@dataclasses.dataclass(frozen=True)
class OptimizeConfig:
    """Settings of the gradient method (static).

    learning_rate is in z units (the logit of each gene's position in its range); the loss is
    divided by its value at the start, so ``clip_norm`` (global norm of dL/dz, applied before the
    optimiser) is relative too. ``init_std``: z0 ~ N(0, init_std) (0 = every gene at the centre
    of its range, where the evosax CMA-ES of ``mjx_bird.ga`` starts).
    """

    steps: int = 50
    optimizer: str = "adam"
    learning_rate: float = 0.3  # measured on 1 wingbeat: 0.3 beat 0.1 and 1.0 after 100 steps
    clip_norm: float = 1.0
    weight_decay: float = 1e-4  # adamw only
    remat: str = "step"  # rematerialise each step in the backward pass (REMAT_MODES)
    segment_degrees: int = 30
    init_std: float = 0.0
    seed: int = 0

    def validate(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(
                f"optimizer must be one of {', '.join(OPTIMIZERS)}, got {self.optimizer!r}"
            )
        if self.remat not in REMAT_MODES:
            raise ValueError(f"remat must be one of {', '.join(REMAT_MODES)}, got {self.remat!r}")
        if int(self.steps) != self.steps or self.steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {self.steps}")
        if not (self.learning_rate > 0 and math.isfinite(self.learning_rate)):
            raise ValueError(f"learning rate must be > 0, got {self.learning_rate}")
        if not self.clip_norm > 0:
            raise ValueError(f"clip norm must be > 0, got {self.clip_norm}")
        if not self.init_std >= 0:
            raise ValueError(f"init std must be >= 0, got {self.init_std}")
        if int(self.segment_degrees) != self.segment_degrees or self.segment_degrees < 1:
            raise ValueError(f"segment degrees must be an integer >= 1, got {self.segment_degrees}")


def make_optimizer(config: OptimizeConfig) -> optax.GradientTransformation:
    """optax chain: clip_by_global_norm then the named optimiser (NaN steps skipped, except for
    L-BFGS whose line search needs the objective)."""
    lr = config.learning_rate
    clip = optax.clip_by_global_norm(config.clip_norm)
    if config.optimizer == "lbfgs":
        return optax.chain(clip, optax.lbfgs(learning_rate=None if lr == 1.0 else lr))
    opt = {
        "adam": lambda: optax.adam(lr),
        "adamw": lambda: optax.adamw(lr, weight_decay=config.weight_decay),
        "sgd": lambda: optax.sgd(lr),
    }[config.optimizer]()
    return optax.apply_if_finite(optax.chain(clip, opt), max_consecutive_errors=5)


@dataclasses.dataclass
class Trace:
    """One optimiser's history: per iteration the cumulative evaluations (one = one vehicle
    advanced one degree), the loss (m^2) at the iterate before the update, the best loss so far
    and the wall time since the start (s, compilation excluded)."""

    method: str
    evaluations: list = dataclasses.field(default_factory=list)
    loss: list = dataclasses.field(default_factory=list)
    best: list = dataclasses.field(default_factory=list)
    wall_s: list = dataclasses.field(default_factory=list)

    def add(self, evals: int, loss: float, wall: float) -> None:
        b = min([x for x in self.best[-1:] + [loss] if math.isfinite(x)], default=math.inf)
        self.evaluations.append(int(evals))
        self.loss.append(float(loss))
        self.best.append(float(b))
        self.wall_s.append(float(wall))


@dataclasses.dataclass
class Result:
    """What a method produced on the problem: genes (W, 18) rad, mass centre after every degree
    (n, 3) m, evaluations, run and compile seconds, the trace."""

    method: str
    search: str  # "whole-wingbeat" or "per-degree"
    settings: dict
    genes: np.ndarray
    com: np.ndarray
    evaluations: int
    run_s: float
    compile_s: float
    trace: Trace
    note: str = ""  # e.g. where a search diverged

    def errors(self, desired: np.ndarray) -> dict:
        """Position errors (m) over the degrees done; final_error_m is NaN if the method did
        not finish the horizon."""
        n = len(self.com)
        e = np.linalg.norm(self.com - np.asarray(desired)[:n], axis=1)
        done = n == len(desired)
        return {
            "degrees_done": n,
            "rms_error_m": float(np.sqrt(np.mean(e**2))),
            "final_error_m": float(e[-1]) if done else float("nan"),
            "max_error_m": float(e.max()),
            "loss_m2": float(np.mean(e**2)),
        }


@functools.partial(jax.jit, static_argnames=("remat", "segment_degrees"))
def loss_and_grad(z, bird, state, desired, remat: str = "none", segment_degrees: int = 30):
    """jit of value-and-gradient of ``wingbeat_loss``: ((loss, aux), dL/dz)."""
    return jax.value_and_grad(wingbeat_loss, has_aux=True)(
        z, bird, state, desired, remat, segment_degrees
    )


def optimize(
    bird,
    state: sim.State,
    desired,
    config: OptimizeConfig = OptimizeConfig(),
    z0=None,
    callback: Callable | None = None,
) -> Result:
    """Gradient descent on ``wingbeat_loss`` over len(desired) degrees (a whole number of
    wingbeats or fewer), from z0 (default from ``config``); returns the best iterate.

    One compiled value-and-gradient (``loss_and_grad``, shared by every caller with the same
    shapes); the optax update of the 18 W parameters runs outside it. The loss is divided by its
    value at z0 (so ``clip_norm`` is relative). Evaluations: each value-and-gradient is 2 n
    (forward and backward rollouts of n degrees), including the one at z0 that sets the scale
    and the one that scores the last iterate; L-BFGS (one jitted update with its zoom line
    search) adds 2 n per line-search step.
    """
    config.validate()
    desired = jnp.asarray(desired, jnp.float32)
    n = int(desired.shape[0])
    nbeat = max(1, math.ceil(n / 360))
    if z0 is None:
        key = jax.random.PRNGKey(config.seed)
        z0 = config.init_std * jax.random.normal(key, (nbeat, NGENE))
    z0 = jnp.asarray(z0, jnp.float32).reshape(nbeat, NGENE)
    static = {"remat": config.remat, "segment_degrees": config.segment_degrees}
    vg, compile_s = compiled(loss_and_grad, static, z0, bird, state, desired)
    trace = Trace(f"gradient ({config.optimizer})")
    t0 = time.perf_counter()
    (l0, aux0), g0 = vg(z0, bird, state, desired)
    l0 = float(l0)
    if not math.isfinite(l0):
        raise sim.SimulationDiverged("the start genes diverge; cannot normalise the loss")
    scale = max(l0, 1e-30)
    opt = make_optimizer(config)
    opt_state = opt.init(z0)
    run_s = time.perf_counter() - t0
    evals = 2 * n
    trace.add(evals, l0, run_s)
    best = (l0, z0, aux0["com"])
    lbfgs = config.optimizer == "lbfgs"
    if lbfgs:
        t1 = time.perf_counter()
        lb_step = _lbfgs_step(config, opt, scale, z0, opt_state, bird, state, desired)
        compile_s += time.perf_counter() - t1
    z, g = z0, g0
    for k in range(config.steps):
        t1 = time.perf_counter()
        if lbfgs:
            z, opt_state, ls = lb_step(z, opt_state, bird, state, desired)
            evals += 2 * n * int(ls)
        else:
            upd, opt_state = opt.update(g / scale, opt_state, z)
            z = optax.apply_updates(z, upd)
        (value, aux), g = vg(z, bird, state, desired)
        value = float(value)
        run_s += time.perf_counter() - t1
        evals += 2 * n
        if math.isfinite(value) and value < best[0]:
            best = (value, z, aux["com"])
        trace.add(evals, value, run_s)
        if callback is not None:
            callback(
                k, {"loss": value, "grad_norm": float(jnp.linalg.norm(g)), "evaluations": evals}
            )
    return Result(
        method=trace.method,
        search="whole-wingbeat",
        settings={**dataclasses.asdict(config), "loss_scale_m2": l0},
        genes=np.asarray(decode(bird, best[1])),
        com=np.asarray(best[2]),
        evaluations=evals,
        run_s=run_s,
        compile_s=compile_s,
        trace=trace,
    )


def _lbfgs_step(config: OptimizeConfig, opt, scale: float, z0, opt_state, bird, state, desired):
    """The compiled L-BFGS update of ``optimize`` (its zoom line search inside): (z, opt_state,
    bird, state, desired) -> (z, opt_state, line-search steps), on the loss over ``scale``."""
    ck, seg = config.remat, config.segment_degrees

    def lbfgs_update(z, opt_state, bird, state, desired):
        def f(z):
            return wingbeat_loss(z, bird, state, desired, ck, seg)[0] / scale

        value, g = optax.value_and_grad_from_state(f)(z, state=opt_state)
        upd, opt_state = opt.update(g, opt_state, z, value=value, grad=g, value_fn=f)
        info = optax.tree.get(opt_state, "info")
        return optax.apply_updates(z, upd), opt_state, info.num_linesearch_steps

    return jax.jit(lbfgs_update).lower(z0, opt_state, bird, state, desired).compile()


def describe(r: Result) -> str:
    """The settings of a result in a few words (table and plot labels)."""
    s = r.settings
    if r.method.startswith("gradient"):
        return (
            f"{s['optimizer']} lr={s['learning_rate']:g} steps={s['steps']} "
            f"clip={s['clip_norm']:g} remat={s['remat']}"
        )
    if r.search == "whole-wingbeat":
        return f"P={s['population_size']} G={s['generations']} std={s['std_init']:g}"
    return f"P={s['population_size']} G={s['generations']} seed={s['seed']}"


def table_rows(results: Sequence[Result], desired) -> list[dict]:
    rows = []
    for r in results:
        rows.append(
            {
                "method": r.method,
                "search": r.search,
                "settings": describe(r),
                "evaluations": r.evaluations,
                "run_s": r.run_s,
                "compile_s": r.compile_s,
                **{k: v for k, v in r.errors(desired).items() if k != "loss_m2"},
                "evaluations_per_s": r.evaluations / max(r.run_s, 1e-12),
                "note": r.note[:120],
            }
        )
    return rows
