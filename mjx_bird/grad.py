"""Gradient-based wingbeat optimisation through MJX (issue 7), and gradient tuning of the guidance.

Differentiable version of the GA's objective (Sec. 5.3.1: reach the desired positions of the
cosine reference). For a horizon of W wingbeats (360 W degrees) the decision variables are the
18 wingbeat parameters of each wingbeat (``GENE_JOINTS``: u_down, u_up of joints 1-6 and 13-15,
joints 7-12 mirroring 1-6, the GA's gene layout ``ga.genes_to_amplitudes``), held for the whole
wingbeat, and the loss is

    L(z) = mean over degrees d of |c_d(z) - c*_d|^2            (m^2)

with c_d the mass centre after degree d and c*_d the cosine reference's (``ga.cosine_reference``).
(The GA's per-degree fitness is the mean over x, y, z, i.e. |.|^2 / 3: same minimiser.) L is
differentiated by ``jax.grad`` through the MJX dynamics, the aerodynamics (Eqs. 6-12), the PD law
(Eqs. 26-27) and the wingbeat generator (Eqs. 4-5). The genes stay inside the joint limits
(Table 2) by a smooth reparameterisation, ``u = u_min + (u_max - u_min) sigmoid(z)``, so an
unconstrained optimiser (optax) can search z.

Memory: a reverse-mode ``lax.scan`` keeps each step's residuals. ``checkpoint="step"`` wraps the
step in ``jax.checkpoint`` (only the carried state is stored, the step is recomputed in the
backward pass); ``"nested"`` additionally checkpoints segments of ``segment_degrees`` degrees (the
backward pass stores one state per segment plus one segment's states: O(sqrt N)).

Guidance tuning (``tune_guidance``): the same machinery differentiates a short closed-loop flight
under ``cosine.guidance`` and ``tracking.path_follower`` with respect to a few gains, loss = mean
squared distance of the mass centre to the path, with truncated back-propagation (the state is
``stop_gradient``-ed between windows) and gradient clipping.

Library functions are pure and unjitted except the drivers (``optimize``, ``tune_guidance``,
``memory_report``), which jit once at their outer edge. CLI: ``add_arguments`` / ``main`` for
``mjx-bird optimize``.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import functools
import json
import math
import os
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np
import optax

from mjx_bird import sim
from mjx_bird.constants import NGENE
from mjx_bird.cosine.generator import CosineParams, amplitudes, joint_targets

CHECKPOINT_MODES = ("none", "step", "nested")
OPTIMIZERS = ("adam", "adamw", "sgd", "lbfgs")

# ---------------------------------------------------------------------------------------------
# Genes, reparameterisation
# ---------------------------------------------------------------------------------------------


def gene_bounds(bird) -> tuple[jax.Array, jax.Array]:
    """(lower, upper) (18,) rad: each gene's joint limits (the GA's ``ga.gene_bounds``)."""
    from mjx_bird.ga import gene_bounds as ga_bounds

    return ga_bounds(bird)


def genes_to_amplitudes(genes: jax.Array) -> tuple[jax.Array, jax.Array]:
    """18 genes -> (u_up (15,), u_down (15,)) rad, joints 7-12 mirroring 1-6 (the GA's map)."""
    from mjx_bird.ga import genes_to_amplitudes as ga_map

    return ga_map(genes)


def amplitudes_to_genes(u_up: jax.Array, u_down: jax.Array) -> jax.Array:
    from mjx_bird.ga import amplitudes_to_genes as ga_inv

    return ga_inv(u_up, u_down)


def decode(bird, z: jax.Array) -> jax.Array:
    """Unconstrained z (..., 18) -> genes (rad) inside the limits: lo + (hi - lo) sigmoid(z).

    Computed as a convex combination so that float32 rounding cannot leave [lo, hi] even when
    sigmoid(z) rounds to 0 or 1.
    """
    lo, hi = gene_bounds(bird)
    s = jax.nn.sigmoid(z)
    return jnp.clip((1.0 - s) * lo + s * hi, lo, hi)


def encode(bird, genes: jax.Array, eps: float = 1e-4) -> jax.Array:
    """Inverse of ``decode`` (genes at a limit map to logit(eps) or logit(1 - eps))."""
    lo, hi = gene_bounds(bird)
    s = jnp.clip((genes - lo) / (hi - lo), eps, 1.0 - eps)
    return jnp.log(s) - jnp.log1p(-s)


def cosine_genes(bird, params: CosineParams) -> jax.Array:
    """The 18 genes of the cosine generator's Eqs. (2)-(3) (offsets ignored; a right-wing Delta)."""
    u_up, u_down = amplitudes(bird, params.delta)
    return amplitudes_to_genes(u_up, u_down)


# ---------------------------------------------------------------------------------------------
# Differentiable rollout and loss
# ---------------------------------------------------------------------------------------------


def _checkpointed(fn: Callable, on: bool) -> Callable:
    return jax.checkpoint(fn) if on else fn


def gene_rollout(
    bird,
    state: sim.State,
    genes: jax.Array,
    n_degrees: int,
    checkpoint: str = "none",
    segment_degrees: int = 30,
):
    """Fly ``n_degrees`` (static) degrees under per-wingbeat genes (W, 18) rad (Eqs. 4-5).

    Wingbeat w = degree // 360 uses genes[w] (the last row beyond the table). Returns
    (final state, com (n_degrees, 3) m): the mass centre after each degree.
    ``checkpoint`` is one of ``CHECKPOINT_MODES`` (see the module docstring).
    """
    if checkpoint not in CHECKPOINT_MODES:
        raise ValueError(f"checkpoint must be one of {CHECKPOINT_MODES}, got {checkpoint!r}")
    genes = jnp.atleast_2d(genes)
    spd = bird.physics.steps_per_degree
    n_steps = n_degrees * spd
    steps_per_beat = 360 * spd
    nbeat = genes.shape[0]

    def step(carry, _):
        s, k = carry
        g = genes[jnp.minimum(k // steps_per_beat, nbeat - 1)]
        u_up, u_down = genes_to_amplitudes(g)
        q_d, qd_dot = joint_targets(bird, s.theta, u_up, u_down)
        s1, info = sim.step(bird, s, q_d, qd_dot)
        # info["com"] is the mass centre of the state this step starts from.
        return (s1, k + 1), info["com"]

    step = _checkpointed(step, checkpoint in ("step", "nested"))
    carry0 = (state, jnp.zeros((), jnp.int32))
    if checkpoint == "nested":
        seg = segment_degrees * spd
        if n_steps % seg:
            raise ValueError(
                f"segment_degrees={segment_degrees} must divide the horizon of {n_degrees} degrees"
            )

        @jax.checkpoint
        def segment(carry, _):
            return jax.lax.scan(step, carry, None, length=seg)

        (final, _), coms = jax.lax.scan(segment, carry0, None, length=n_steps // seg)
        coms = coms.reshape(n_steps, 3)
    else:
        (final, _), coms = jax.lax.scan(step, carry0, None, length=n_steps)
    # The mass centre after degree d is the one at the start of step (d + 1) spd; the last one
    # needs the final state's kinematics.
    after = jnp.concatenate([coms[spd::spd], sim.mass_centre_of(bird, final.data)[None]], axis=0)
    return final, after


def position_loss(com: jax.Array, desired: jax.Array) -> jax.Array:
    """mean_d |com_d - desired_d|^2 (m^2)."""
    return jnp.mean(jnp.sum(jnp.square(com - desired), axis=-1))


def wingbeat_loss(
    z: jax.Array,
    bird,
    state: sim.State,
    desired: jax.Array,
    checkpoint: str = "none",
    segment_degrees: int = 30,
):
    """L(z) of the module docstring and aux (com (n, 3), final fail code).

    z (W, 18) unconstrained, desired (n, 3) m with n = 360 W (or fewer degrees). A diverged
    rollout gives NaN (the optimiser skips that step, ``optax.apply_if_finite``).
    """
    n = desired.shape[0]
    final, com = gene_rollout(bird, state, decode(bird, z), n, checkpoint, segment_degrees)
    loss = position_loss(com, desired)
    loss = jnp.where(final.fail == sim.OK, loss, jnp.nan)
    return loss, {"com": com, "fail": final.fail}


# ---------------------------------------------------------------------------------------------
# The problem: start state, cosine reference
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Problem:
    """Start state (forward speed ``start_speed`` m/s at the perch pose) and the cosine
    reference (``delta`` both wings, ``delta_tail``) over ``wingbeats`` wingbeats (the GA's
    ``mjx-bird ga`` defaults)."""

    wingbeats: int = 1
    start_speed: float = 7.0  # m/s
    delta: float = 0.3
    delta_tail: float = 0.0

    @property
    def n_degrees(self) -> int:
        return 360 * self.wingbeats

    def validate(self) -> None:
        if int(self.wingbeats) != self.wingbeats or not 1 <= self.wingbeats <= 20:
            raise ValueError(f"wingbeats must be an integer in [1, 20], got {self.wingbeats}")
        if not 0.0 <= self.start_speed <= 30.0:
            raise ValueError(f"start speed must be in [0, 30] m/s, got {self.start_speed}")
        if not 0.0 <= self.delta <= 1.0 or not 0.0 <= self.delta_tail <= 1.0:
            raise ValueError(f"delta and delta_tail must be in [0, 1], got {self.delta}, "
                             f"{self.delta_tail}")

    def cosine_params(self) -> CosineParams:
        return CosineParams.make(self.delta, delta_tail=self.delta_tail)


def start_state(bird, problem: Problem) -> sim.State:
    """The perch pose moving forward at ``problem.start_speed`` (the GA's start state)."""
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = problem.start_speed
    return sim.init(bird, qvel=qvel)


def reference(bird, state: sim.State, problem: Problem, n_degrees: int | None = None):
    """The cosine reference (``ga.cosine_reference``, jitted): desired positions (n, 3) m.

    Returns (positions as NumPy, run seconds, compile seconds)."""
    from mjx_bird.ga import search

    n = problem.n_degrees if n_degrees is None else n_degrees
    params = problem.cosine_params()
    fn, compile_s = search.compiled(search.reference, {"n_degrees": n}, bird, state, params)
    t0 = time.perf_counter()
    ref = jax.block_until_ready(fn(bird, state, params))
    run_s = time.perf_counter() - t0
    sim.check(ref.final, "the cosine reference")
    return np.asarray(ref.positions), run_s, compile_s


# ---------------------------------------------------------------------------------------------
# Gradient descent with optax
# ---------------------------------------------------------------------------------------------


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
    checkpoint: str = "none"
    segment_degrees: int = 30
    init_std: float = 0.0
    seed: int = 0

    def validate(self) -> None:
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(f"optimizer must be one of {', '.join(OPTIMIZERS)}, "
                             f"got {self.optimizer!r}")
        if self.checkpoint not in CHECKPOINT_MODES:
            raise ValueError(f"checkpoint must be one of {', '.join(CHECKPOINT_MODES)}, "
                             f"got {self.checkpoint!r}")
        if int(self.steps) != self.steps or self.steps < 1:
            raise ValueError(f"steps must be an integer >= 1, got {self.steps}")
        if not (self.learning_rate > 0 and math.isfinite(self.learning_rate)):
            raise ValueError(f"learning rate must be > 0, got {self.learning_rate}")
        if not self.clip_norm > 0:
            raise ValueError(f"clip norm must be > 0, got {self.clip_norm}")
        if not self.init_std >= 0:
            raise ValueError(f"init std must be >= 0, got {self.init_std}")
        if int(self.segment_degrees) != self.segment_degrees or self.segment_degrees < 1:
            raise ValueError(f"segment degrees must be an integer >= 1, got "
                             f"{self.segment_degrees}")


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
        return {"degrees_done": n, "rms_error_m": float(np.sqrt(np.mean(e**2))),
                "final_error_m": float(e[-1]) if done else float("nan"),
                "max_error_m": float(e.max()), "loss_m2": float(np.mean(e**2))}


def _jit_compile(fn, *args):
    t0 = time.perf_counter()
    exe = jax.jit(fn).lower(*args).compile()
    return exe, time.perf_counter() - t0


_EXECUTABLES: dict = {}


def compiled(fn, static: dict, *args) -> tuple[Callable, float]:
    """(executable, compile seconds) of the jitted ``fn`` for these arguments' shapes and the
    ``static`` keyword arguments, compiled once per process (0 s when reused)."""
    leaves, treedef = jax.tree.flatten(args)
    avals = tuple((np.shape(x), jnp.result_type(x)) for x in leaves)
    key = (fn, tuple(sorted(static.items())), treedef, avals)
    if key not in _EXECUTABLES:
        t0 = time.perf_counter()
        _EXECUTABLES[key] = (fn.lower(*args, **static).compile(), time.perf_counter() - t0)
        return _EXECUTABLES[key]
    return _EXECUTABLES[key][0], 0.0


@functools.partial(jax.jit, static_argnames=("checkpoint", "segment_degrees"))
def loss_and_grad(z, bird, state, desired, checkpoint: str = "step", segment_degrees: int = 30):
    """jit of value-and-gradient of ``wingbeat_loss``: ((loss, aux), dL/dz)."""
    return jax.value_and_grad(wingbeat_loss, has_aux=True)(
        z, bird, state, desired, checkpoint, segment_degrees)


def optimize(bird, state: sim.State, desired, config: OptimizeConfig = OptimizeConfig(),
             z0=None, callback: Callable | None = None) -> Result:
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
    static = {"checkpoint": config.checkpoint, "segment_degrees": config.segment_degrees}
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
        ck, seg = config.checkpoint, config.segment_degrees

        def lbfgs_update(z, opt_state, bird, state, desired):
            def f(z):
                return wingbeat_loss(z, bird, state, desired, ck, seg)[0] / scale

            value, g = optax.value_and_grad_from_state(f)(z, state=opt_state)
            upd, opt_state = opt.update(g, opt_state, z, value=value, grad=g, value_fn=f)
            info = optax.tree.get(opt_state, "info")
            return optax.apply_updates(z, upd), opt_state, info.num_linesearch_steps

        t1 = time.perf_counter()
        lb_step = jax.jit(lbfgs_update).lower(z0, opt_state, bird, state, desired).compile()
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
            callback(k, {"loss": value, "grad_norm": float(jnp.linalg.norm(g)),
                         "evaluations": evals})
    return Result(
        method=trace.method, search="whole-wingbeat",
        settings={**dataclasses.asdict(config), "loss_scale_m2": l0},
        genes=np.asarray(decode(bird, best[1])), com=np.asarray(best[2]), evaluations=evals,
        run_s=run_s, compile_s=compile_s, trace=trace,
    )


# ---------------------------------------------------------------------------------------------
# Baselines: whole-wingbeat CMA-ES through the same loss; the per-degree GA of mjx_bird.ga
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class CMAConfig:
    """evosax CMA-ES over the same z (W x 18) and the same loss, a whole wingbeat per
    individual: population P, generations G, std_init in z (1 ~ 0.25 of a joint's range at the
    centre, the per-degree CMA-ES's 0.25 of the unit box), mean at z = 0 (the centre)."""

    population_size: int = 16
    generations: int = 30
    std_init: float = 1.0
    seed: int = 0


def cma_es_wingbeat(bird, state: sim.State, desired, config: CMAConfig = CMAConfig(),
                    callback: Callable | None = None) -> Result:
    """Whole-wingbeat CMA-ES: each generation one vmap of P rollouts of n degrees (P n
    evaluations). Returns the best individual seen."""
    from evosax.algorithms import CMA_ES

    desired = jnp.asarray(desired, jnp.float32)
    n = int(desired.shape[0])
    nbeat = max(1, math.ceil(n / 360))
    dim = nbeat * NGENE
    algo = CMA_ES(config.population_size, jnp.zeros(dim))
    params = algo.default_params.replace(std_init=jnp.asarray(config.std_init, jnp.float32))

    def fitness(x, bird, state, desired):
        loss, _ = wingbeat_loss(x.reshape(nbeat, NGENE), bird, state, desired)
        return jnp.where(jnp.isfinite(loss), loss, jnp.inf)

    def gen(key, es, bird, state, desired):
        k1, k2 = jax.random.split(key)
        x, es = algo.ask(k1, es, params)
        f = jax.vmap(fitness, in_axes=(0, None, None, None))(x, bird, state, desired)
        es, _ = algo.tell(k2, x, f, es, params)
        i = jnp.argmin(f)
        return es, f[i], x[i]

    key = jax.random.PRNGKey(config.seed)
    es = algo.init(jax.random.fold_in(key, 0), jnp.zeros(dim), params)
    step, c_gen = _jit_compile(gen, key, es, bird, state, desired)
    fwd, c_fwd = _jit_compile(
        lambda z, bird, state, desired: wingbeat_loss(z, bird, state, desired), jnp.zeros(
            (nbeat, NGENE)), bird, state, desired)
    trace = Trace("CMA-ES (whole wingbeat)")
    best, run_s, evals = (math.inf, jnp.zeros(dim)), 0.0, 0
    for g in range(config.generations):
        t1 = time.perf_counter()
        es, f, x = step(jax.random.fold_in(key, g + 1), es, bird, state, desired)
        f = float(f)
        run_s += time.perf_counter() - t1
        evals += config.population_size * n
        if f < best[0]:
            best = (f, x)
        trace.add(evals, f, run_s)
        if callback is not None:
            callback(g, {"loss": f, "evaluations": evals})
    z = best[1].reshape(nbeat, NGENE)
    _, aux = fwd(z, bird, state, desired)  # re-run of the best, already counted
    return Result(
        method=trace.method, search="whole-wingbeat", settings=dataclasses.asdict(config),
        genes=np.asarray(decode(bird, z)), com=np.asarray(aux["com"]), evaluations=evals,
        run_s=run_s, compile_s=c_gen + c_fwd, trace=trace,
    )


def per_degree_search(bird, state: sim.State, desired, optimizer: str = "paper_ga",
                      population: int = 16, generations: int = 5, seed: int = 0,
                      callback: Callable | None = None) -> Result:
    """The per-degree search of Algorithm 5.1 (``mjx_bird.ga.run_search``) on the same desired
    positions: each degree searched separately from the committed state (fitness = error after
    that degree), so its genes change every degree. Evaluations: the GA's own count."""
    from mjx_bird.ga import SearchConfig, optimizer_params, run_search

    config = SearchConfig(population_size=population, generations=generations,
                          optimizer=optimizer, elitism=1 if optimizer == "paper_ga" else 0)
    params = optimizer_params(config, bird)
    last: dict = {}

    def keep(d, info):
        last["result"] = info["result"]
        if callback is not None:
            callback(d, info)

    note = ""
    try:
        res = run_search(bird, state, np.asarray(desired), config, params, seed=seed,
                         callback=keep)
    except sim.SimulationDiverged as e:
        # The search raises when every individual of a degree diverged; keep what it did.
        if "result" not in last:
            raise
        res, note = last["result"], str(e)
    # A diverged degree is counted in degrees_done but has nothing valid to commit.
    n_ok = res.degrees_done - (1 if note else 0)
    com = res.com[:n_ok]
    err = np.linalg.norm(com - np.asarray(desired)[: len(com)], axis=1)
    cum = np.cumsum(res.evaluations[: res.degrees_done] + res.population_evaluations[
        : res.degrees_done])
    trace = Trace(f"{optimizer} (per degree)")
    # A per-degree search has no whole-wingbeat iterate before it ends: one point.
    trace.add(int(cum[-1]), float(np.mean(err**2)), res.run_s)
    return Result(
        method=f"{optimizer} (per degree)", search="per-degree",
        settings={**dataclasses.asdict(config), "seed": seed},
        genes=res.genes[:n_ok], com=com, evaluations=res.ga_evaluations,
        run_s=res.run_s, compile_s=res.compile_s, trace=trace, note=note,
    )


# ---------------------------------------------------------------------------------------------
# Memory of the backward pass
# ---------------------------------------------------------------------------------------------


def residual_bytes(bird, state: sim.State, desired, checkpoint: str = "none",
                   segment_degrees: int = 30) -> int:
    """Bytes the reverse pass of ``wingbeat_loss`` keeps from its forward pass (the VJP's
    residuals, found by tracing only: ``jax.eval_shape`` of ``jax.vjp``). Deterministic."""
    desired = jnp.asarray(desired, jnp.float32)
    nbeat = max(1, math.ceil(desired.shape[0] / 360))

    def residuals(z, bird, state, desired):
        def f(z):
            return wingbeat_loss(z, bird, state, desired, checkpoint, segment_degrees)[0]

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


def measure_memory(wingbeats: int, checkpoint: str, segment_degrees: int = 30) -> dict:
    """In this process: compile value-and-gradient of the loss over ``wingbeats`` wingbeats,
    then measure the peak RSS of one evaluation (VmHWM reset after compilation) and XLA's
    compiled memory analysis. Meant to run in a fresh subprocess (``memory_report``)."""
    from mjx_bird import model

    bird = model.build().bird
    problem = Problem(wingbeats=wingbeats)
    state = start_state(bird, problem)
    desired, _, _ = reference(bird, state, problem)
    desired = jnp.asarray(desired)
    z = jnp.zeros((wingbeats, NGENE))

    def vg(z, bird, state, desired):
        return jax.value_and_grad(wingbeat_loss, has_aux=True)(
            z, bird, state, desired, checkpoint, segment_degrees)

    exe, compile_s = _jit_compile(vg, z, bird, state, desired)
    ma = exe.memory_analysis()
    rss_before = _peak_rss_bytes()
    reset = _reset_peak_rss()
    base = _peak_rss_bytes()
    t0 = time.perf_counter()
    (loss, _), g = jax.block_until_ready(exe(z, bird, state, desired))
    run_s = time.perf_counter() - t0
    peak = _peak_rss_bytes()
    return {
        "wingbeats": wingbeats, "checkpoint": checkpoint, "segment_degrees": segment_degrees,
        "residual_bytes": residual_bytes(bird, state, desired, checkpoint, segment_degrees),
        "xla_temp_bytes": int(getattr(ma, "temp_size_in_bytes", -1)),
        "peak_rss_process_bytes": int(max(rss_before, peak)),
        "peak_rss_run_bytes": int(peak) if reset else None,
        "rss_increase_run_bytes": int(peak - base) if reset else None,
        "compile_s": compile_s, "run_s": run_s, "loss_m2": float(loss),
        "grad_norm": float(jnp.linalg.norm(g)),
    }


def memory_report(wingbeats: Sequence[int] = (1, 2), modes: Sequence[str] = CHECKPOINT_MODES,
                  segment_degrees: int = 30, timeout_s: float = 1800.0) -> list[dict]:
    """``measure_memory`` for every (wingbeats, mode), each in its own Python subprocess so that
    the peak RSS of one does not hide another's."""
    rows = []
    for w in wingbeats:
        for m in modes:
            code = ("import json, sys; from mjx_bird import grad; "
                    f"print('RESULT' + json.dumps(grad.measure_memory({w}, {m!r}, "
                    f"{segment_degrees})))")
            p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                               timeout=timeout_s)
            line = [x for x in p.stdout.splitlines() if x.startswith("RESULT")]
            if p.returncode or not line:
                raise RuntimeError(f"memory measurement ({w} wingbeats, {m}) failed: "
                                   f"{p.stderr.strip().splitlines()[-1:]}")
            rows.append(json.loads(line[0][len("RESULT"):]))
    return rows


# ---------------------------------------------------------------------------------------------
# Tuning the guidance law by gradients
# ---------------------------------------------------------------------------------------------

#: Gains tuned by default: heading -> bank, roll, sideslip (cosine.guidance) and the pure-pursuit
#: look-ahead (tracking.FollowerGains). All positive, tuned in log space: g = g0 exp(w).
TUNE_GAINS = ("k_psi", "k_phi", "k_beta", "lookahead")
_FOLLOWER_FIELDS = ("lookahead", "z_lead")


@dataclasses.dataclass(frozen=True)
class TuneConfig:
    """Settings of ``tune_guidance`` (static). Flight: ``settle_s`` s of the free flight
    (``flight.fly``'s law) from the perch gives the cruise start state; then ``seconds`` s on
    ``tuning_path`` (``lead_m`` straight, a quarter turn, 60 m straight); back-propagation
    through the whole flight (``window_s`` None) or truncated to windows of ``window_s`` s (the
    state is ``stop_gradient``-ed at each window start), each step checkpointed. Adam on
    w = log(g / g0).

    Measured (6 s flight, default gains): the full-horizon gradient matched central
    differences within 4 %; the gradient truncated at 2 s windows was 10-4000 times smaller
    and of the wrong sign for k_psi (heading acts on position over more than 2 s), hence the
    default None."""

    gains: tuple[str, ...] = TUNE_GAINS
    settle_s: float = 20.0
    seconds: float = 20.0
    window_s: float | None = None
    steps: int = 30
    learning_rate: float = 0.03
    clip_norm: float = 1.0
    max_log_change: float = 1.0  # |w| <= 1: each gain within [g0 / e, g0 e]
    lead_m: float = 40.0
    turn_radius_m: float = 40.0
    turn_sign: float = -1.0  # -1 right turn, +1 left
    climb_m: float = 1.0

    def validate(self) -> None:
        from mjx_bird.cosine.guidance import GuidanceGains

        names = {f.name for f in dataclasses.fields(GuidanceGains)} | set(_FOLLOWER_FIELDS)
        bad = [g for g in self.gains if g not in names]
        if bad or not self.gains:
            raise ValueError(f"unknown gain(s) {bad}; choose from {sorted(names)}")
        if not self.seconds > 0 or not self.settle_s >= 0:
            raise ValueError("seconds must be > 0 and settle_s >= 0")
        if self.window_s is not None and not 0 < self.window_s <= self.seconds:
            raise ValueError(f"window_s must be in (0, seconds = {self.seconds}], "
                             f"got {self.window_s}")
        if self.turn_radius_m < 25.0:
            raise ValueError("turn radius must be >= 25 m (paths.MIN_TURN_RADIUS_M)")


def tuning_path(com, heading: float, radius: float = 40.0, sign: float = -1.0,
                climb: float = 1.0, lead: float = 5.0) -> np.ndarray:
    """A short path from the mass centre ``com`` along ``heading`` (rad): ``lead`` m straight,
    a quarter turn of ``radius`` m (sign -1 right, +1 left) in 39 segments, 60 m straight in 30,
    climbing ``climb`` m over the whole length."""
    c, s = math.cos(heading), math.sin(heading)
    fwd, left = np.array([c, s]), np.array([-s, c])
    p0 = np.asarray(com[:2], float)
    a = np.linspace(0.0, math.pi / 2, 40)
    straight = p0 + np.outer(np.linspace(0.0, lead, 4), fwd)
    centre = straight[-1] + sign * radius * left
    arc = centre[None] + radius * (np.outer(np.sin(a), fwd) - sign * np.outer(np.cos(a), left))
    d_out = sign * left
    out = arc[-1] + np.outer(np.linspace(0.0, 60.0, 31)[1:], d_out)
    xy = np.concatenate([straight, arc[1:], out])
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    z = float(com[2]) + climb * seg / seg[-1]
    return np.column_stack([xy, z])


def path_distance_sq(p: jax.Array, points: jax.Array) -> jax.Array:
    """Squared distance (m^2) from p (3,) to the polyline (min over its segments; the min is
    differentiable almost everywhere, with the nearest segment's gradient)."""
    a, b = points[:-1], points[1:]
    ab = b - a
    t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.sum(ab * ab, -1), 0.0, 1.0)
    d2 = jnp.sum(jnp.square(p - (a + t[:, None] * ab)), -1)
    return jnp.min(d2)


def _apply_gains(w, names, gains, fgains):
    g, f = {}, {}
    for i, n in enumerate(names):
        (f if n in _FOLLOWER_FIELDS else g)[n] = getattr(
            fgains if n in _FOLLOWER_FIELDS else gains, n) * jnp.exp(w[i])
    return gains.replace(**g), fgains.replace(**f)


def guidance_loss(w, bird, state, cstate, points, gains, fgains, names: tuple[str, ...],
                  n_steps: int, n_windows: int):
    """Mean over the flight's steps of the squared distance (m^2) of the mass centre to the
    path, flying ``n_steps`` (static) steps of the closed loop (guidance + path follower) with
    the gains ``names`` scaled by exp(w). Back-propagation is truncated at ``n_windows`` (static)
    equal windows. A failed flight gives NaN. Returns (loss, final fail code)."""
    from mjx_bird import tracking
    from mjx_bird.cosine import guidance as G

    g, f = _apply_gains(w, names, gains, fgains)
    ctrl = G.controller(tracking.path_follower(points, f), g)
    pts = jnp.asarray(points, jnp.float32)

    @jax.checkpoint
    def step(carry, _):
        s, cs = carry
        (q_d, qd_dot), cs = ctrl(bird, s, cs)
        s1, info = sim.step(bird, s, q_d, qd_dot)
        return (s1, cs), path_distance_sq(info["com"], pts)

    def window(carry, _):
        carry = jax.lax.stop_gradient(carry)  # truncated back-propagation
        return jax.lax.scan(step, carry, None, length=n_steps // n_windows)

    (s, _), d2 = jax.lax.scan(window, (state, cstate), None, length=n_windows)
    loss = jnp.mean(d2)
    return jnp.where(s.fail == sim.OK, loss, jnp.nan), s.fail


def cruise_state(bird, settle_s: float = 20.0, gains=None, progress: bool = False):
    """The free flight (``flight.fly``'s law, from the perch) after ``settle_s`` s: (sim state,
    guidance state)."""
    from mjx_bird import flight
    from mjx_bird.cosine import guidance as G

    gains = gains or G.GuidanceGains()
    ctrl = G.controller(flight.hold_reference(bird.morph.perch_height, 0.0), gains)
    state, (gstate, _), _ = flight.simulate(
        bird, sim.init(bird), ctrl, (G.init_guidance(), jnp.zeros(())), settle_s,
        controller_key=("grad.cruise", gains), progress=progress, desc="cruise")
    return state, gstate


def tune_guidance(bird, config: TuneConfig = TuneConfig(), gains=None, fgains=None,
                  callback: Callable | None = None, fd_check: bool = True) -> dict:
    """Tune ``config.gains`` by Adam on the truncated-BPTT gradient of ``guidance_loss``.

    Returns a dict: tuned gains (GuidanceGains, FollowerGains), history (loss m^2, gradient
    w.r.t. w per iteration), the gradient check (truncated gradient vs central differences of
    the full loss at w = 0, eps = 0.05), wall times, the path and the start state's figures.
    """
    from mjx_bird import tracking
    from mjx_bird.cosine import guidance as G
    from mjx_bird.frames import euler_rpy

    config.validate()
    gains = gains or G.GuidanceGains()
    fgains = fgains or tracking.FollowerGains()
    names = tuple(config.gains)
    t0 = time.perf_counter()
    state, gstate = cruise_state(bird, config.settle_s, gains)
    settle_wall = time.perf_counter() - t0
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    vel = np.asarray(state.data.qvel[:3])
    heading = math.atan2(vel[1], vel[0])
    points = tuning_path(com, heading, config.turn_radius_m, config.turn_sign, config.climb_m,
                         config.lead_m)
    cstate = (gstate, jnp.asarray(0, jnp.int32))
    n_steps = int(round(config.seconds / bird.dt))
    n_win = 1 if config.window_s is None else max(1, int(round(config.seconds / config.window_s)))
    n_steps -= n_steps % n_win
    pts = jnp.asarray(points, jnp.float32)

    def loss_fn(w, bird, state, cstate, pts):
        return guidance_loss(w, bird, state, cstate, pts, gains, fgains, names, n_steps, n_win)

    def loss_full(w, bird, state, cstate, pts):
        return guidance_loss(w, bird, state, cstate, pts, gains, fgains, names, n_steps, 1)[0]

    opt = optax.apply_if_finite(optax.chain(optax.clip_by_global_norm(config.clip_norm),
                                            optax.adam(config.learning_rate)), 5)
    w0 = jnp.zeros(len(names))
    opt_state = opt.init(w0)

    def update(w, opt_state, bird, state, cstate, pts):
        (loss, fail), g = jax.value_and_grad(loss_fn, has_aux=True)(w, bird, state, cstate, pts)
        upd, opt_state = opt.update(g, opt_state, w)
        w_new = jnp.clip(optax.apply_updates(w, upd), -config.max_log_change,
                         config.max_log_change)
        return w_new, opt_state, loss, g

    step, c_step = _jit_compile(update, w0, opt_state, bird, state, cstate, pts)
    fwd, c_fwd = _jit_compile(loss_full, w0, bird, state, cstate, pts)
    hist = {"loss_m2": [], "grad": [], "w": [], "wall_s": []}
    w, best = w0, (math.inf, w0)
    t_run = 0.0
    for k in range(config.steps):
        t1 = time.perf_counter()
        w_new, opt_state, loss, g = step(w, opt_state, bird, state, cstate, pts)
        loss = float(loss)
        t_run += time.perf_counter() - t1
        hist["loss_m2"].append(loss)
        hist["grad"].append(np.asarray(g).tolist())
        hist["w"].append(np.asarray(w).tolist())
        hist["wall_s"].append(t_run)
        if math.isfinite(loss) and loss < best[0]:
            best = (loss, w)
        if callback is not None:
            callback(k, {"loss": loss, "grad": np.asarray(g), "w": np.asarray(w)})
        w = w_new
    final_loss = float(fwd(w, bird, state, cstate, pts))
    if math.isfinite(final_loss) and final_loss < best[0]:
        best = (final_loss, w)
    check = None
    if fd_check:
        eps = 0.05
        fd = []
        for i in range(len(names)):
            e = jnp.zeros(len(names)).at[i].set(eps)
            fd.append((float(fwd(e, bird, state, cstate, pts))
                       - float(fwd(-e, bird, state, cstate, pts))) / (2 * eps))
        check = {"eps": eps, "windows": n_win,
                 "gradient_used": hist["grad"][0] if hist["grad"] else None,
                 "central_difference_full_loss": fd,
                 "note": "d loss / d log(gain) at the untuned gains; with windows > 1 the "
                         "gradient used is truncated (drops each window's dependence on the "
                         "earlier ones)"}
    g_t, f_t = _apply_gains(best[1], names, gains, fgains)
    # Python floats: the flight drivers key their compiled chunks on the (hashable) gains.
    g_t = g_t.replace(**{k: float(v) for k, v in g_t.__dict__.items()})
    f_t = f_t.replace(**{k: float(v) for k, v in f_t.__dict__.items()})
    rpy = np.degrees(np.asarray(euler_rpy(state.data.qpos[3:7])))
    return {
        "gains": g_t, "follower": f_t, "names": list(names),
        "before": {n: float(getattr(fgains if n in _FOLLOWER_FIELDS else gains, n))
                   for n in names},
        "after": {n: float(getattr(f_t if n in _FOLLOWER_FIELDS else g_t, n)) for n in names},
        "loss_before_m2": hist["loss_m2"][0] if hist["loss_m2"] else None,
        "loss_after_m2": float(best[0]), "final_iterate_loss_m2": final_loss,
        "history": hist, "gradient_check": check, "points": points,
        "start": {"com_m": com.tolist(), "velocity_m_s": vel.tolist(),
                  "roll_pitch_yaw_deg": rpy.tolist(), "time_s": float(state.data.time)},
        "config": dataclasses.asdict(config), "n_steps": n_steps, "n_windows": n_win,
        "compile_s": c_step + c_fwd, "run_s": t_run, "settle_wall_s": settle_wall,
    }


def tracking_before_after(bird, tuned: dict, names: Sequence[str] | None = None,
                          generalisation: str = "s_curve", progress: bool = False) -> list[dict]:
    """``tracking.track`` with the default and the tuned gains on the paper's three paths and
    one path not used for tuning (``paths.generalisation_paths``): one row per (path, gains)."""
    from mjx_bird import paths, tracking

    names = list(names or ("straight_climb", "turn_right", "turn_left"))
    jobs = [(n, paths.get_path(n, bird.morph.perch_height)[1], "paper") for n in names]
    if generalisation:
        jobs.append((generalisation, paths.generalisation_paths(bird.morph.perch_height)[
            generalisation], "generalisation"))
    rows = []
    for name, pts, kind in jobs:
        for label, g, f in (("default", None, None), ("tuned", tuned["gains"], tuned["follower"])):
            row = {"path": name, "kind": kind, "gains": label}
            try:
                _, m, s = tracking.track(bird, pts, gains=g, fgains=f, progress=progress,
                                         name=name)
                row.update({k: s[k] for k in ("mean_error_3d_m", "max_error_3d_m", "n_reached",
                                              "all_reached_in_order", "stabilisation_time_s",
                                              "wall_time_s")}, n_points=len(pts), crashed=False)
            except sim.SimulationDiverged as e:
                row.update(crashed=True, reason=str(e), n_points=len(pts))
            rows.append(row)
    return rows


# ---------------------------------------------------------------------------------------------
# Comparison and outputs
# ---------------------------------------------------------------------------------------------


def compare(bird, problem: Problem, opt_config: OptimizeConfig, cma: CMAConfig | None,
            ga_settings: Sequence[tuple[int, int]] = ((16, 5),),
            per_degree: Sequence[str] = ("paper_ga", "cma_es"), seed: int = 0,
            log: Callable[[str], None] = print,
            on_result: Callable[[list, np.ndarray], None] | None = None) -> dict:
    """Every method on the same start state and desired positions: the gradient method, the
    whole-wingbeat CMA-ES (if ``cma``) and each per-degree optimiser at each (P, G) of
    ``ga_settings``. ``on_result(results so far, desired)`` after each method. Returns
    {"desired", "reference_run_s", "reference_compile_s", "results": [Result, ...]}."""
    problem.validate()
    state = start_state(bird, problem)
    desired, ref_run_s, ref_compile_s = reference(bird, state, problem)
    results: list[Result] = []

    def done(r):
        results.append(r)
        if on_result is not None:
            on_result(results, desired)

    def every(k0, info, name, n=10):
        if k0 % n == 0:
            log(f"  {name} {k0}: loss {info['loss']:.4g} m^2, {info['evaluations']:,} evaluations")

    log(f"gradient method ({opt_config.optimizer}, {opt_config.steps} steps)")
    done(optimize(bird, state, desired, opt_config, callback=lambda k, i: every(k, i, "step")))
    if cma is not None:
        log(f"CMA-ES whole wingbeat (P={cma.population_size}, G={cma.generations})")
        done(cma_es_wingbeat(bird, state, desired, cma,
                             callback=lambda k, i: every(k, i, "generation")))
    for name in per_degree:
        for pop, gens in ga_settings:
            log(f"{name} per degree (P={pop}, G={gens})")

            def cb(d, info, name=name):
                if d % 60 == 0:
                    log(f"  {name} degree {d}: best {info['fitness']:.3g} m^2")

            r = per_degree_search(bird, state, desired, name, pop, gens, seed, callback=cb)
            if r.note:
                log(f"  {r.note}")
            done(r)
    return {"desired": desired, "reference_run_s": ref_run_s,
            "reference_compile_s": ref_compile_s, "results": results}


def describe(r: Result) -> str:
    """The settings of a result in a few words (table and plot labels)."""
    s = r.settings
    if r.method.startswith("gradient"):
        return (f"{s['optimizer']} lr={s['learning_rate']:g} steps={s['steps']} "
                f"clip={s['clip_norm']:g} checkpoint={s['checkpoint']}")
    if r.search == "whole-wingbeat":
        return f"P={s['population_size']} G={s['generations']} std={s['std_init']:g}"
    return f"P={s['population_size']} G={s['generations']} seed={s['seed']}"


def table_rows(results: Sequence[Result], desired) -> list[dict]:
    rows = []
    for r in results:
        rows.append({"method": r.method, "search": r.search, "settings": describe(r),
                     "evaluations": r.evaluations, "run_s": r.run_s, "compile_s": r.compile_s,
                     **{k: v for k, v in r.errors(desired).items() if k != "loss_m2"},
                     "evaluations_per_s": r.evaluations / max(r.run_s, 1e-12),
                     "note": r.note[:120]})
    return rows


def _fmt_cell(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def write_table(out: str, rows: list[dict], name: str = "comparison") -> tuple[str, str]:
    """``name``.csv and ``name``.md in out."""
    os.makedirs(out, exist_ok=True)
    cols = list(rows[0])
    p_csv = os.path.join(out, f"{name}.csv")
    with open(p_csv, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    p_md = os.path.join(out, f"{name}.md")
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_fmt_cell(r[c]) for c in cols) + " |" for r in rows]
    with open(p_md, "w") as f:
        f.write("\n".join(lines) + "\n")
    return p_csv, p_md


def plot_error_vs_evaluations(out: str, results: Sequence[Result], title: str = "") -> str:
    """RMS position error (m, sqrt of the loss) against evaluations, log-log."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8.5, 7.0))
    for r in results:
        x = np.asarray(r.trace.evaluations, float)
        y = np.sqrt(np.maximum(np.asarray(r.trace.best, float), 1e-30))
        label = f"{r.method}, {describe(r)}"
        if len(x) > 1:
            ax.loglog(x, y, "-", label=label)
        elif r.note:
            ax.loglog(x, y, "x", ms=9, mew=2,
                      label=f"{label}: diverged after {len(r.com)} deg (RMS over those)")
        else:
            ax.loglog(x, y, "o", ms=8, label=label)
    ax.set(xlabel="evaluations (vehicle advanced one degree)",
           ylabel="RMS position error over the wingbeat (m), best so far", title=title)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    path = os.path.join(out, "error_vs_evaluations.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_traces(out: str, results: Sequence[Result], desired) -> None:
    with open(os.path.join(out, "traces.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "iteration", "evaluations", "loss_m2", "best_loss_m2", "run_s"])
        for r in results:
            t = r.trace
            for i in range(len(t.loss)):
                w.writerow([r.method, i, t.evaluations[i], t.loss[i], t.best[i], t.wall_s[i]])
    with open(os.path.join(out, "trajectories.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["degree", "desired_x_m", "desired_y_m", "desired_z_m"]
                   + [f"{r.method}:{a}" for r in results for a in ("x_m", "y_m", "z_m")])
        for d in range(len(desired)):
            w.writerow([d, *map(float, desired[d])]
                       + [float(v) for r in results
                          for v in (r.com[d] if d < len(r.com) else (math.nan,) * 3)])


def _versions() -> dict:
    from importlib import metadata

    out = {}
    for pkg in ("jax", "jaxlib", "mujoco", "mujoco-mjx", "optax", "evosax", "numpy"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    out["cpus"] = os.cpu_count()
    out["devices"] = [str(d) for d in jax.devices()]
    return out


# ---------------------------------------------------------------------------------------------
# mjx-bird optimize
# ---------------------------------------------------------------------------------------------


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Options of ``mjx-bird optimize``."""
    a = parser.add_argument
    a("--wingbeats", type=int, default=1, help="horizon in wingbeats, 360 degrees each (default 1)")
    a("--steps", type=int, default=50, help="gradient steps (default 50)")
    a("--optimizer", default="adam", help=f"one of {', '.join(OPTIMIZERS)} (default adam)")
    a("--lr", type=float, default=0.3, help="learning rate in z units (default 0.3; lbfgs: 1)")
    a("--clip-norm", type=float, default=1.0,
      help="clip_by_global_norm of the gradient of the normalised loss (default 1)")
    a("--checkpoint", default="step", help=f"one of {', '.join(CHECKPOINT_MODES)} (default step)")
    a("--segment-degrees", type=int, default=30, help="segment length of --checkpoint nested")
    a("--init-std", type=float, default=0.0,
      help="z0 ~ N(0, std) (default 0: genes at the centre of their ranges)")
    a("--seed", type=int, default=0, help="seed of z0 and of the GA / CMA-ES baselines")
    a("--out", default=os.path.join("runs", "optimize"), help="output folder")
    a("--start-speed", type=float, default=7.0, help="start state forward speed, m/s (default 7)")
    a("--delta", type=float, default=0.3, help="cosine reference Delta (default 0.3)")
    a("--compare", action="store_true",
      help="also run the baselines: whole-wingbeat CMA-ES and the per-degree GA / CMA-ES")
    a("--cma-population", type=int, default=16, help="whole-wingbeat CMA-ES P (default 16)")
    a("--cma-generations", type=int, default=30, help="whole-wingbeat CMA-ES G (default 30)")
    a("--ga-settings", default="16x5",
      help="per-degree searches, comma-separated PxG (population x generations; default 16x5)")
    a("--per-degree", default="paper_ga,cma_es",
      help="per-degree optimisers of mjx_bird.ga, comma-separated ('' for none)")
    a("--memory", action="store_true",
      help="measure backward-pass memory with and without checkpointing (subprocesses)")
    a("--memory-wingbeats", default="1,2", help="horizons of --memory (default 1,2)")
    a("--tune-guidance", action="store_true",
      help="tune guidance gains by gradients, then track the paper's paths before/after (slow)")
    a("--tune-gains", default=",".join(TUNE_GAINS), help="gains to tune, comma-separated")
    a("--tune-steps", type=int, default=30, help="Adam steps of --tune-guidance (default 30)")
    a("--tune-seconds", type=float, default=20.0, help="tuning flight, s (default 20)")
    a("--tune-window", type=float, default=0.0,
      help="truncated back-propagation window, s (default 0 = the whole flight)")
    a("--tune-lr", type=float, default=0.03, help="Adam rate on log-gains (default 0.03)")
    a("--no-tracking", action="store_true", help="--tune-guidance without the tracking flights")
    a("--skip-optimize", action="store_true", help="skip the wingbeat optimisation")
    return parser


def _error(msg: str) -> int:
    print(f"mjx-bird optimize: error: {msg}", file=sys.stderr)
    return 2


def _log(msg: str) -> None:
    print(msg, flush=True)


def main(args) -> int:
    """``mjx-bird optimize``: 0 ok, 1 diverged, 2 bad settings."""
    try:
        problem = Problem(wingbeats=args.wingbeats, start_speed=args.start_speed,
                          delta=args.delta)
        problem.validate()
        opt_config = OptimizeConfig(
            steps=args.steps, optimizer=args.optimizer, learning_rate=args.lr,
            clip_norm=args.clip_norm, checkpoint=args.checkpoint,
            segment_degrees=args.segment_degrees, init_std=args.init_std, seed=args.seed)
        opt_config.validate()
        if opt_config.checkpoint == "nested" and problem.n_degrees % args.segment_degrees:
            raise ValueError(f"--segment-degrees must divide {problem.n_degrees}")
        cma = CMAConfig(args.cma_population, args.cma_generations, seed=args.seed)
        if cma.population_size < 2 or cma.generations < 1:
            raise ValueError("--cma-population must be >= 2 and --cma-generations >= 1")
        per_degree = [s for s in args.per_degree.split(",") if s]
        from mjx_bird.ga import OPTIMIZERS as GA_OPT

        bad = [s for s in per_degree if s not in GA_OPT]
        if bad:
            raise ValueError(f"--per-degree: unknown {bad}; choose from {', '.join(GA_OPT)}")
        try:
            ga_settings = [tuple(int(v) for v in x.lower().split("x"))
                           for x in args.ga_settings.split(",") if x]
        except ValueError:
            raise ValueError(f"--ga-settings must look like 16x5,32x10; got "
                             f"{args.ga_settings!r}") from None
        if any(len(t) != 2 or t[0] < 2 or t[1] < 1 for t in ga_settings):
            raise ValueError("--ga-settings: each PxG needs P >= 2 and G >= 1")
        mem_w = [int(x) for x in args.memory_wingbeats.split(",") if x]
        tune = TuneConfig(gains=tuple(x for x in args.tune_gains.split(",") if x),
                          steps=args.tune_steps, seconds=args.tune_seconds,
                          window_s=args.tune_window or None, learning_rate=args.tune_lr)
        tune.validate()
    except ValueError as e:
        return _error(str(e))

    from mjx_bird import model

    out = args.out
    os.makedirs(out, exist_ok=True)
    bird = model.build().bird
    summary = {"command": "optimize", "settings": vars(args).copy(), "versions": _versions(),
               "evaluation": "one evaluation = one vehicle advanced one degree; a gradient step "
                             "= forward + backward rollout = 2 x 360 per wingbeat",
               "loss": "mean over degrees of |com - desired|^2 (m^2); the GA's per-degree "
                       "fitness is that / 3 (mean over x, y, z)"}
    summary_path = os.path.join(out, "summary.json")

    def save():
        with open(summary_path, "w") as f:
            json.dump(summary, f, indent=1, default=float)

    try:
        if not args.skip_optimize:
            title = (f"{problem.wingbeats} wingbeat(s), cosine reference Delta={problem.delta}, "
                     f"start {problem.start_speed:g} m/s")

            def write(results, desired):
                rows = table_rows(results, desired)
                write_table(out, rows)
                write_traces(out, results, desired)
                summary["comparison"] = rows
                summary["plot"] = plot_error_vs_evaluations(out, results, title)
                ref_genes = np.asarray(cosine_genes(bird, problem.cosine_params()))
                whole = [r for r in results if r.search == "whole-wingbeat"]
                summary["genes_rad"] = {r.method: np.asarray(r.genes).tolist() for r in whole}
                summary["reference_genes_rad"] = ref_genes.tolist()
                summary["max_gene_distance_to_reference_rad"] = {
                    r.method: float(np.max(np.abs(np.asarray(r.genes) - ref_genes)))
                    for r in whole}
                save()
                return rows

            if args.compare:
                cmp = compare(bird, problem, opt_config, cma, ga_settings, per_degree,
                              args.seed, _log, on_result=write)
                results, desired = cmp["results"], cmp["desired"]
                summary["cosine_reference"] = {"run_s": cmp["reference_run_s"],
                                               "compile_s": cmp["reference_compile_s"],
                                               "evaluations": len(desired)}
            else:
                state = start_state(bird, problem)
                desired, _, _ = reference(bird, state, problem)
                results = [optimize(bird, state, desired, opt_config,
                                    callback=lambda k, i: k % 10 or _log(
                                        f"  step {k}: loss {i['loss']:.4g} m^2"))]
            rows = write(results, desired)
            for r in rows:
                _log(f"{r['method']:28s} {r['settings']:40s} {r['evaluations']:>9,} evals "
                     f"{r['run_s']:8.1f} s  rms {r['rms_error_m']:.4g} m  "
                     f"final {r['final_error_m']:.4g} m")
        if args.memory:
            _log("memory: value-and-gradient per horizon and checkpoint mode (subprocesses)")
            mem = memory_report(mem_w, CHECKPOINT_MODES, args.segment_degrees)
            summary["memory"] = mem
            write_table(out, mem, "memory")
            save()
            for m in mem:
                _log(f"  {m['wingbeats']} wingbeat(s) {m['checkpoint']:6s}: residuals "
                     f"{m['residual_bytes'] / 2**20:.2f} MiB, XLA temp "
                     f"{m['xla_temp_bytes'] / 2**20:.2f} MiB, run RSS increase "
                     f"{(m['rss_increase_run_bytes'] or 0) / 2**20:.1f} MiB")
        if args.tune_guidance:
            _log("guidance tuning")
            tuned = tune_guidance(bird, tune, callback=lambda k, i: _log(
                f"  step {k}: loss {i['loss']:.4g} m^2, grad {np.round(i['grad'], 4)}"))
            summary["guidance"] = {k: v for k, v in tuned.items()
                                   if k not in ("gains", "follower", "points")}
            summary["guidance"]["tuned_gains"] = {
                k: float(v) for k, v in tuned["gains"].__dict__.items()}
            summary["guidance"]["tuned_follower"] = {
                k: float(v) for k, v in tuned["follower"].__dict__.items()}
            from mjx_bird import paths as P

            P.save_csv(os.path.join(out, "tuning_path.csv"), tuned["points"])
            save()
            _log(f"  {tuned['before']} -> {tuned['after']}; loss {tuned['loss_before_m2']:.4g}"
                 f" -> {tuned['loss_after_m2']:.4g} m^2")
            if not args.no_tracking:
                rows = tracking_before_after(bird, tuned)
                summary["guidance"]["tracking"] = rows
                write_table(out, rows, "tracking_before_after")
                save()
                for r in rows:
                    _log(f"  {r['path']:16s} {r['gains']:8s} "
                         + ("crashed" if r["crashed"] else
                            f"mean {r['mean_error_3d_m']:.3f} m, max {r['max_error_3d_m']:.3f}"
                            f" m, reached {r['n_reached']}/{r['n_points']}"))
    except sim.SimulationDiverged as e:
        print(f"mjx-bird optimize: {e}", file=sys.stderr)
        return 1
    _log(f"wrote {out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(prog="mjx-bird optimize",
                                                 description=__doc__.split("\n")[0]))


if __name__ == "__main__":
    sys.exit(main(_parser().parse_args()))
