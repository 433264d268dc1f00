"""One degree of the per-degree wingbeat search (``mjx_bird.ga.search``), jitted: the
initialisation (Algorithm 5.1 line 1, ``init_search``), one generation (lines 8-15: ask,
evaluate, tell; ``generation``), the degree's generations in a ``lax.while_loop`` and the
committed rollout of its best individual (``search_degree``), with the best so far (``Best``)
and the counters (``Counters``) carried in the jitted code.
"""

from __future__ import annotations

import dataclasses
from functools import partial

import jax
import jax.numpy as jnp

from mjx_bird.ga.config import SearchConfig
from mjx_bird.ga.evaluate import Evaluation, commit, evaluate_population
from mjx_bird.ga.optimizers import (
    decode,
    encode,
    genome_bounds,
    initial_solutions,
    make_optimizer,
    population_based,
)
from mjx_bird.ga.polish import polish, write_back
from mjx_bird.physics import pytree, sim
from mjx_bird.runtime import parallel

# ---------------------------------------------------------------------------------------------
# Jitted pieces: initialisation, one generation, one degree
# ---------------------------------------------------------------------------------------------


@pytree.dataclass
class Best:
    """Best individual seen in the current degree: fitness (m^2) and genes (rad). Its mass
    centre comes from the committed rollout, so the search carries no positions."""

    fitness: jax.Array
    genes: jax.Array


def empty_best(config: SearchConfig, sim_state: sim.State) -> Best:
    """No candidate yet (fitness +inf, in the state's float type: x64 or not)."""
    return Best(
        fitness=jnp.asarray(jnp.inf, sim_state.data.qpos.dtype),
        genes=jnp.full((config.genome_size,), jnp.nan, jnp.result_type(float)),
    )


def _update_best(best: Best, ev: Evaluation, genes: jax.Array) -> Best:
    i = jnp.argmin(ev.fitness)
    cand = Best(ev.fitness[i], genes[i])
    better = cand.fitness < best.fitness
    return jax.tree.map(lambda a, b: jnp.where(better, a, b).astype(b.dtype), cand, best)


@pytree.dataclass
class Counters:
    """Counts kept in the jitted code where they happen (int32 per degree call).

    generation: evaluations in generations (the paper's P x G per degree); population: of the
    initial population (degree 0) or the re-evaluated carried one (``reevaluate``); failed:
    evaluations that diverged (fitness +inf), of either kind; degrees: degrees simulated by all
    of them (H each); generations: generations run (fewer than G after an early stop);
    polish: gradient steps of the memetic step (``SearchConfig.polish``; one forward rollout of
    H degrees and its reverse pass each, and one more forward rollout per degree).
    """

    generation: jax.Array
    population: jax.Array
    failed: jax.Array
    degrees: jax.Array
    generations: jax.Array
    polish: jax.Array

    @staticmethod
    def zero() -> "Counters":
        z = jnp.zeros((), jnp.int32)
        return Counters(z, z, z, z, z, z)

    def add(self, ev: Evaluation, of_population: jax.Array) -> "Counters":
        n = jnp.sum(ev.count)
        return Counters(
            self.generation + jnp.where(of_population, 0, n),
            self.population + jnp.where(of_population, n, 0),
            self.failed + jnp.sum(jnp.where(jnp.isinf(ev.fitness), ev.count, 0)),
            self.degrees + jnp.sum(ev.degrees),
            self.generations + jnp.where(of_population, 0, 1),
            self.polish,
        )


@partial(jax.jit, static_argnames=("config",))
def init_search(params, key, *, config: SearchConfig):
    """Algorithm 5.1 line 1: the optimiser state with a random population (uniform in the joint
    limits; fitness +inf until the first degree evaluates it, lines 2-5). Distribution-based
    optimisers: their mean at the centre of the limits."""
    algo = make_optimizer(config)
    if not population_based(config):
        return algo.init(key, jnp.full((config.genome_size,), 0.5), params)
    k_pop, k_init = jax.random.split(key)
    solutions = initial_solutions(config, algo, k_pop, params)
    return algo.init(k_init, solutions, jnp.full((config.population_size,), jnp.inf), params)


def _evaluate(bird, config, solutions, sim_state, desired, weights, switch=None):
    genes = decode(config, bird, solutions)
    if config.split():  # the population split across the CPU devices (parallel.py)
        genes = parallel.constrain(genes)
    return genes, evaluate_population(
        bird, sim_state, genes, desired, weights, switch, config.terminal
    )


def plan_population(config: SearchConfig, opt_state, shift: jax.Array, tie: jax.Array):
    """A plan of two sets at the start of a degree (``SearchConfig.plan``): at a wingbeat
    boundary (``shift``) every individual's second set becomes its first; while the horizon
    ends inside the wingbeat (``tie``) the second set is a copy of the first."""
    n = config.n_genes
    pop = opt_state.population
    first = jnp.where(shift, pop[:, n:], pop[:, :n])
    second = jnp.where(tie, first, pop[:, n:])
    return opt_state.replace(population=jnp.concatenate([first, second], axis=-1))


def _step(
    bird, config, params, carry, sim_state, desired, weights, key, of_population, switch=None
):
    """Ask a new population (or, if ``of_population``, take the carried one), evaluate it on the
    degree, tell the optimiser (or store the carried population's fitness), update the best."""
    opt_state, best, counts = carry
    algo = make_optimizer(config)
    k_ask, k_tell = jax.random.split(key)
    asked, asked_state = algo.ask(k_ask, opt_state, params)
    pop_based = population_based(config)
    solutions = jnp.where(of_population, opt_state.population, asked) if pop_based else asked
    genes, ev = _evaluate(bird, config, solutions, sim_state, desired, weights, switch)
    told, _ = algo.tell(k_tell, solutions, ev.fitness, asked_state, params)
    if pop_based:
        stored = opt_state.replace(fitness=jnp.where(jnp.isnan(ev.fitness), jnp.inf, ev.fitness))
        opt_state = jax.tree.map(lambda a, b: jnp.where(of_population, a, b), stored, told)
    else:
        opt_state = told
    return opt_state, _update_best(best, ev, genes), counts.add(ev, of_population)


def _generation(bird, params, opt_state, best, counts, sim_state, desired, weights, key, *, config):
    carry = (opt_state, best, counts)
    return _step(bird, config, params, carry, sim_state, desired, weights, key, False)


#: Algorithm 5.1 lines 8-15, one generation: ask (rank, crossover, mutation), evaluate, tell.
#: ``generation(bird, params, opt_state, best, counters, sim_state, desired, weights, key,
#: config=...)`` -> (opt_state, best, counters).
generation = jax.jit(_generation, static_argnames=("config",))


@pytree.dataclass
class DegreeResult:
    """What one degree produced: best fitness (m^2) and genes (rad), the committed vehicle's mass
    centre (m) after the degree, the degree's counters and the records of the committed degree
    (``sim.rollout``'s, ``steps_per_degree`` steps)."""

    fitness: jax.Array
    genes: jax.Array
    com: jax.Array
    counts: Counters
    records: dict


@partial(jax.jit, static_argnames=("config",))
def search_degree(
    bird,
    params,
    opt_state,
    sim_state,
    desired,
    weights,
    key,
    evaluate_first,
    generations,
    new_wingbeat,
    good_enough=None,
    min_generations=None,
    plan=None,
    *,
    config,
):
    """One wingbeat degree (Algorithm 5.1 lines 7-16): up to ``generations`` generations.

    ``desired`` (H, 3) m: the desired mass centre after each degree of the horizon, ``weights``
    (H,) their weights in the fitness (``evaluate.horizon_weights``), ``key`` the degree's key.
    ``evaluate_first`` (traced bool; population-based optimisers): first evaluate the carried
    population on this degree (lines 2-5 on degree 0; every degree with ``reevaluate``).
    ``generations`` (traced int): G, or ``config.wingbeat_generations`` at the first degree of
    a wingbeat; ``new_wingbeat`` (traced bool): that degree, where the self-adaptive steps of
    ``paper_ga`` are set back to ``mutation_scale`` so the population can move to the new
    stroke. The generations run in a ``lax.while_loop`` (a ``lax.cond`` inside a ``lax.scan``
    made XLA copy the carry every generation and halved the literal GA's rate) that also stops,
    after ``min_generations``, once the best fitness is below ``good_enough`` (both traced;
    by default ``stop_rule(config)``). The best individual is then
    flown one degree by a recorded single-vehicle rollout, and that flight is committed.
    With ``config.polish`` the best then takes that many gradient steps (``_polish``).
    ``plan`` (a plan of two sets only): (degrees to the wingbeat boundary, 1..360; whether this
    degree starts a wingbeat after the first), traced (``plan_population``); the committed
    degree flies the first set, and ``DegreeResult.genes`` is that set.
    Returns (opt_state, committed vehicle state, DegreeResult).
    """
    switch = None
    if config.plan_sets > 1:
        left, shift = plan
        tie = left >= config.horizon_degrees
        opt_state = plan_population(config, opt_state, shift, tie)
        switch = left * bird.physics.steps_per_degree
    if config.algorithm == "paper_ga" and config.step == "self_adaptive":
        step = jnp.where(new_wingbeat, params.mutation_scale, opt_state.step)
        opt_state = opt_state.replace(step=step.astype(opt_state.step.dtype))
    carry = (opt_state, empty_best(config, sim_state), Counters.zero())

    rule = stop_rule(config)
    good_enough = jnp.asarray(rule[0] if good_enough is None else good_enough, jnp.float32)
    min_generations = jnp.asarray(rule[1] if min_generations is None else min_generations)
    # Generation 0 evaluates the carried population (population-based optimisers, if asked
    # for); it is the loop's first pass rather than a ``lax.cond`` of its own, so the degree
    # holds one copy of the batched population step, not two (half its compile time).
    first = jnp.int32(0) if population_based(config) else jnp.int32(1)
    g0 = jnp.where(evaluate_first, first, jnp.int32(1))

    def more(loop):
        g, (_, best, _) = loop
        return (g <= generations) & ((g <= min_generations) | ~(best.fitness < good_enough))

    def body(loop):
        g, c = loop
        k = jax.random.fold_in(key, g)
        c = _step(bird, config, params, c, sim_state, desired, weights, k, g == 0, switch)
        return g + 1, c

    _, (opt_state, best, counts) = jax.lax.while_loop(more, body, (g0, carry))
    if config.polish:
        opt_state, best, counts = _polish(
            bird, config, opt_state, best, counts, sim_state, desired, weights, switch
        )
    flown = best.genes[: config.n_genes]
    state, records = commit(bird, sim_state, flown)
    com = sim.mass_centre_of(bird, state.data)
    return opt_state, state, DegreeResult(best.fitness, flown, com, counts, records)


def _polish(bird, config, opt_state, best, counts, sim_state, desired, weights, switch):
    """The memetic step (``polish.polish``) on the degree's best; with ``lamarckian`` the
    polished genes, where better, replace the population's worst member."""
    lo, hi = genome_bounds(config, bird)
    genes, fitness = polish(
        bird, config, sim_state, best.genes, best.fitness, desired, weights, switch, lo, hi
    )
    if config.polish_mode == "lamarckian":
        better = fitness < best.fitness
        written = write_back(opt_state, encode(config, bird, genes), fitness)
        opt_state = jax.tree.map(lambda a, b: jnp.where(better, a, b), written, opt_state)
    counts = dataclasses.replace(counts, polish=counts.polish + config.polish)
    return opt_state, Best(fitness, genes.astype(best.genes.dtype)), counts


def stop_rule(config: SearchConfig) -> tuple[float, int]:
    """(fitness below which a degree may stop, generations it runs first) of ``config``: the
    fitness is the mean over x, y, z of the squared error, so RMS 3D error < tolerance <=>
    fitness < tolerance^2 / 3; no tolerance: -1, never."""
    tol = config.tolerance**2 / 3.0 if config.tolerance > 0 else -1.0
    return tol, int(config.min_generations)


def program_config(config: SearchConfig) -> SearchConfig:
    """``config`` with the fields that ``search_degree`` takes at run time cleared: searches
    that differ only in their tolerance share one compiled degree."""
    return dataclasses.replace(config, tolerance=0.0, min_generations=0)
