"""Baselines on the gradient method's problem: a whole-wingbeat CMA-ES through the same loss,
the per-degree search of Algorithm 5.1 (``mjx_bird.ga.run_search``), and ``compare``, which runs
every method on one start state and desired positions.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.grad.loss import Problem, decode, reference, start_state, wingbeat_loss
from mjx_bird.grad.optimize import OptimizeConfig, Result, Trace, optimize
from mjx_bird.physics import sim
from mjx_bird.physics.constants import NGENE
from mjx_bird.runtime.executables import jit_compile


@dataclasses.dataclass(frozen=True)
class CMAConfig:
    """evosax CMA-ES over the same z (W x 18) and the same loss, a whole wingbeat per
    individual: population P, generations G, std_init in z (1 ~ 0.25 of a joint's range at the
    centre, the per-degree CMA-ES's 0.25 of the unit box), mean at z = 0 (the centre)."""

    population_size: int = 16
    generations: int = 30
    std_init: float = 1.0
    seed: int = 0


def cma_es_wingbeat(
    bird,
    state: sim.State,
    desired,
    config: CMAConfig = CMAConfig(),
    callback: Callable | None = None,
) -> Result:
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
    step, c_gen = jit_compile(gen, key, es, bird, state, desired)
    fwd, c_fwd = jit_compile(
        lambda z, bird, state, desired: wingbeat_loss(z, bird, state, desired),
        jnp.zeros((nbeat, NGENE)),
        bird,
        state,
        desired,
    )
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
        method=trace.method,
        search="whole-wingbeat",
        settings=dataclasses.asdict(config),
        genes=np.asarray(decode(bird, z)),
        com=np.asarray(aux["com"]),
        evaluations=evals,
        run_s=run_s,
        compile_s=c_gen + c_fwd,
        trace=trace,
    )


def per_degree_search(
    bird,
    state: sim.State,
    desired,
    optimizer: str = "paper_ga",
    population: int = 16,
    generations: int = 5,
    seed: int = 0,
    callback: Callable | None = None,
) -> Result:
    """The per-degree search of Algorithm 5.1 (``mjx_bird.ga.run_search``) on the same desired
    positions: each degree searched separately from the committed state (fitness = error after
    that degree), so its genes change every degree. Evaluations: the GA's own count."""
    from mjx_bird.ga import SearchConfig, optimizer_params, run_search

    # Algorithm 5.1's one-degree fitness, with one elite for the paper's GA.
    config = SearchConfig.literal(
        population,
        generations,
        optimizer=optimizer,
        elitism=1 if optimizer == "paper_ga" else 0,
    )
    params = optimizer_params(config, bird)
    last: dict = {}

    def keep(d, info):
        last["result"] = info["result"]
        if callback is not None:
            callback(d, info)

    note = ""
    try:
        res = run_search(bird, state, np.asarray(desired), config, params, seed=seed, callback=keep)
    except sim.SimulationDiverged as e:
        # The search raises when every individual of a degree diverged; keep what it did.
        if "result" not in last:
            raise
        res, note = last["result"], str(e)
    # A diverged degree is counted in degrees_done but has nothing valid to commit.
    n_ok = res.degrees_done - (1 if note else 0)
    com = res.com[:n_ok]
    err = np.linalg.norm(com - np.asarray(desired)[: len(com)], axis=1)
    cum = np.cumsum(
        res.evaluations[: res.degrees_done] + res.population_evaluations[: res.degrees_done]
    )
    trace = Trace(f"{optimizer} (per degree)")
    # A per-degree search has no whole-wingbeat iterate before it ends: one point.
    trace.add(int(cum[-1]), float(np.mean(err**2)), res.run_s)
    return Result(
        method=f"{optimizer} (per degree)",
        search="per-degree",
        settings={**dataclasses.asdict(config), "seed": seed},
        genes=res.genes[:n_ok],
        com=com,
        evaluations=res.ga_evaluations,
        run_s=res.run_s,
        compile_s=res.compile_s,
        trace=trace,
        note=note,
    )


def compare(
    bird,
    problem: Problem,
    opt_config: OptimizeConfig,
    cma: CMAConfig | None,
    ga_settings: Sequence[tuple[int, int]] = ((16, 5),),
    per_degree: Sequence[str] = ("paper_ga", "cma_es"),
    seed: int = 0,
    log: Callable[[str], None] = print,
    on_result: Callable[[list, np.ndarray], None] | None = None,
) -> dict:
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
        done(
            cma_es_wingbeat(
                bird, state, desired, cma, callback=lambda k, i: every(k, i, "generation")
            )
        )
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
    return {
        "desired": desired,
        "reference_run_s": ref_run_s,
        "reference_compile_s": ref_compile_s,
        "results": results,
    }
