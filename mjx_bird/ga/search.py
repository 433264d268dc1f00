"""Per-degree wingbeat search of Algorithm 5.1, with counting, checkpoints and exact resume.

For every wingbeat angle Theta (one degree after another) the optimiser runs up to G generations;
each individual's fitness is the error of the mass centre it reaches from the current vehicle
state against the desired positions (``evaluate.evaluate_population``: after one degree in the
literal algorithm, over a receding horizon of H degrees by default); the best individual of the
degree is then flown for one degree by a single recorded rollout (``evaluate.commit``), the vehicle
takes the state that rollout produced, and the next degree starts from it. The search sees only
the start state and the desired positions.

Structure (STYLE.md): a degree is one jitted call (``search_degree``), its G generations a
``lax.scan`` of ``generation`` (itself one jitted call when used alone), the population one vmap
over MJX states. Fixed sizes sit in the static ``SearchConfig``; what the optimiser tunes (rates,
bounds) in its traced ``Params``. ``SearchConfig()`` is the search that traces a flight;
``SearchConfig.literal(P, G)`` is Algorithm 5.1 as printed (horizon 1, the paper's fixed
mutation step, no elite), the degenerate case whose fitness cannot tell genes apart.

Which population the search keeps: as in Algorithm 5.1 the population is initialised (line 1,
uniform in the joint limits) and evaluated once (lines 2-5, on degree 0) and then evolves across
all degrees. With ``reevaluate`` (default) the carried population is re-scored on every degree
before its first generation (P more evaluations per degree), so that selection ranks by this
degree's fitness rather than the previous one's. With ``tolerance`` > 0 a degree stops its
generations once the best RMS error over the horizon is below it (adaptive stopping).

Counting (``SearchResult``): an *evaluation* is one individual's fitness on one degree, counted
where it happens (``Evaluation.count`` summed by ``Counters``): every generation (P; the paper's
100 x 1000 x 360 = 3.6e7 counts these), the initial population (P once, ``init_evaluations``,
not in the paper's figure) and with ``reevaluate`` the carried population (P per later degree).
``ga_evaluations`` is their total. *Simulated degrees* count what the evaluations cost: H per
evaluation, plus the one committed degree (``simulated_degrees``). The cosine generator costs
360 of both per wingbeat.

Optimisers: ``paper_ga`` (``algorithm.PaperGA``, in radians inside the joint limits) or any
algorithm of evosax's registry by name (``evosax.algorithms.algorithms``, population- and
distribution-based alike), searching the unit box mapped to the joint limits (``decode``).

Randomness: key(seed) -> fold_in(., 0) for the initial population, fold_in(., 1) -> fold_in(.,
degree) for each degree -> fold_in(., generation). A degree's randomness depends only on the
seed and its number, so a resumed run repeats an uninterrupted one bit for bit.

Checkpoints (``checkpoint=PATH``): after the initialisation and after every degree, an npz with
the optimiser and vehicle state arrays, the RNG key, the per-degree results, the committed
flight's records and the counters, written to a temporary file and moved into place with
``os.replace`` (a kill leaves the previous checkpoint intact).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_bird.ga import checkpoint as ckpt
from mjx_bird.ga.config import SearchConfig
from mjx_bird.ga.evaluate import (
    Evaluation,
    commit,
    cosine_reference,
    evaluate_population,
    horizon_weights,
)
from mjx_bird.ga.optimizers import (
    initial_solutions,
    decode,
    make_optimizer,
    optimizer_params,
    population_based,
)
from mjx_bird.ga.result import SearchResult, empty_result, resume_into
from mjx_bird.physics import sim
from mjx_bird.runtime import parallel
from mjx_bird.runtime.executables import compiled

# ---------------------------------------------------------------------------------------------
# Jitted pieces: initialisation, one generation, one degree
# ---------------------------------------------------------------------------------------------


@struct.dataclass
class Best:
    """Best individual seen in the current degree: fitness (m^2) and genes (rad). Its mass
    centre comes from the committed rollout, so the search carries no positions."""

    fitness: jax.Array
    genes: jax.Array


def empty_best(config: SearchConfig, sim_state: sim.State) -> Best:
    """No candidate yet (fitness +inf, in the state's float type: x64 or not)."""
    return Best(
        fitness=jnp.asarray(jnp.inf, sim_state.data.qpos.dtype),
        genes=jnp.full((config.n_genes,), jnp.nan, jnp.result_type(float)),
    )


def _update_best(best: Best, ev: Evaluation, genes: jax.Array) -> Best:
    i = jnp.argmin(ev.fitness)
    cand = Best(ev.fitness[i], genes[i])
    better = cand.fitness < best.fitness
    return jax.tree.map(lambda a, b: jnp.where(better, a, b).astype(b.dtype), cand, best)


@struct.dataclass
class Counters:
    """Counts kept in the jitted code where they happen (int32 per degree call).

    generation: evaluations in generations (the paper's P x G per degree); population: of the
    initial population (degree 0) or the re-evaluated carried one (``reevaluate``); failed:
    evaluations that diverged (fitness +inf), of either kind; degrees: degrees simulated by all
    of them (H each); generations: generations run (fewer than G after an early stop).
    """

    generation: jax.Array
    population: jax.Array
    failed: jax.Array
    degrees: jax.Array
    generations: jax.Array

    @staticmethod
    def zero() -> "Counters":
        z = jnp.zeros((), jnp.int32)
        return Counters(z, z, z, z, z)

    def add(self, ev: Evaluation, of_population: jax.Array) -> "Counters":
        n = jnp.sum(ev.count)
        return Counters(
            self.generation + jnp.where(of_population, 0, n),
            self.population + jnp.where(of_population, n, 0),
            self.failed + jnp.sum(jnp.where(jnp.isinf(ev.fitness), ev.count, 0)),
            self.degrees + jnp.sum(ev.degrees),
            self.generations + jnp.where(of_population, 0, 1),
        )


@partial(jax.jit, static_argnames=("config",))
def init_search(params, key, *, config: SearchConfig):
    """Algorithm 5.1 line 1: the optimiser state with a random population (uniform in the joint
    limits; fitness +inf until the first degree evaluates it, lines 2-5). Distribution-based
    optimisers: their mean at the centre of the limits."""
    algo = make_optimizer(config)
    if not population_based(config):
        return algo.init(key, jnp.full((config.n_genes,), 0.5), params)
    k_pop, k_init = jax.random.split(key)
    solutions = initial_solutions(config, algo, k_pop, params)
    return algo.init(k_init, solutions, jnp.full((config.population_size,), jnp.inf), params)


def _evaluate(bird, config, solutions, sim_state, desired, weights):
    genes = decode(config, bird, solutions)
    if config.split():  # the population split across the CPU devices (parallel.py)
        genes = parallel.constrain(genes)
    return genes, evaluate_population(bird, sim_state, genes, desired, weights)


def _step(bird, config, params, carry, sim_state, desired, weights, key, of_population):
    """Ask a new population (or, if ``of_population``, take the carried one), evaluate it on the
    degree, tell the optimiser (or store the carried population's fitness), update the best."""
    opt_state, best, counts = carry
    algo = make_optimizer(config)
    k_ask, k_tell = jax.random.split(key)
    asked, asked_state = algo.ask(k_ask, opt_state, params)
    pop_based = population_based(config)
    solutions = jnp.where(of_population, opt_state.population, asked) if pop_based else asked
    genes, ev = _evaluate(bird, config, solutions, sim_state, desired, weights)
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


@struct.dataclass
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
    Returns (opt_state, committed vehicle state, DegreeResult).
    """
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
        c = _step(bird, config, params, c, sim_state, desired, weights, k, g == 0)
        return g + 1, c

    _, (opt_state, best, counts) = jax.lax.while_loop(more, body, (g0, carry))
    state, records = commit(bird, sim_state, best.genes)
    com = sim.mass_centre_of(bird, state.data)
    return opt_state, state, DegreeResult(best.fitness, best.genes, com, counts, records)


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


#: The cosine reference flight (``evaluate.cosine_reference``), jitted once for ``compiled``.
reference = jax.jit(cosine_reference, static_argnames=("n_degrees",))


# ---------------------------------------------------------------------------------------------
# Driver: degrees, counters, checkpoints
# ---------------------------------------------------------------------------------------------


def _why_all_diverged(opt_state) -> str:
    """The likely cause when a whole degree diverged, for the error message."""
    bad = not all(
        np.all(np.isfinite(np.asarray(x)))
        for x in jax.tree.leaves(opt_state)
        if jnp.issubdtype(jnp.result_type(x), jnp.floating)
    )
    std = getattr(opt_state, "std", None)
    std = float(np.min(np.asarray(std))) if std is not None else None
    if bad or (std is not None and not std > 1e-30):
        # Seen with CMA-ES on the one-degree fitness, whose differences sit at float32 rounding:
        # the step size collapses (to 5e-38 at degree 49 of P = 32, G = 10), the next update
        # divides by it and every asked solution is NaN.
        return (
            f"The optimiser's state is not usable (non-finite: {bad}, smallest std: {std}): its "
            "step size collapsed on a flat fitness and it asked for NaN solutions. Try "
            "--horizon > 1 (a fitness that depends more on the genes) or the paper_ga optimiser."
        )
    return "Check the start state and the joint limits."


def wingbeat_phase(state: sim.State) -> int:
    """The whole degrees of the wingbeat a state is in (0..359): floor of Theta in degrees
    (Theta accumulates float32 rounding, 0.04 deg over 30 s of flight, hence the margin)."""
    return int(np.floor(np.degrees(float(state.theta)) + 1e-3)) % 360


def horizon_window(desired: np.ndarray, degree: int, config: SearchConfig, phase: int = 0):
    """Desired positions (H, 3) and weights (H,) of the horizon that starts at ``degree``
    (``phase``: the wingbeat degree of the search's start). Degrees past the end of
    ``desired`` repeat its last row with weight 0; with ``config.wingbeat_horizon`` so do the
    degrees past the end of the current wingbeat (but at least ``config.min_horizon_degrees``
    are scored): the genes are the wingbeat's, and a plan that held them into the next wingbeat
    would be scored on a stroke they will not fly."""
    h, m = config.horizon_degrees, len(desired)
    idx = np.minimum(degree + np.arange(h), m - 1)
    valid = max(0, min(h, m - degree))
    if config.wingbeat_horizon:
        left = 360 - (phase + degree) % 360
        valid = min(valid, max(left, config.min_horizon_degrees))
    return jnp.asarray(desired[idx]), horizon_weights(h, config.score, valid)


def run_search(
    bird,
    start: sim.State,
    desired,
    config: SearchConfig | None = None,
    params=None,
    seed: int = 0,
    checkpoint: str | None = None,
    resume: bool = False,
    max_degrees: int | None = None,
    callback: Callable[[int, dict], None] | None = None,
    n_degrees: int | None = None,
) -> SearchResult:
    """Algorithm 5.1 over ``n_degrees`` degrees (default: one per row of ``desired``) from
    ``start``. ``desired`` ((m >= n_degrees, 3) m): the mass centre wanted after each degree,
    e.g. ``cosine_reference(...).positions``, a recorded flight's (``ga.reference``) or
    waypoints; rows past n_degrees feed only the last degrees' horizons.

    ``config``: the search (default ``SearchConfig()``); ``params``: the optimiser's (default
    ``optimizer_params(config, bird)``). ``checkpoint``: npz
    path written after the initialisation and every degree; ``resume``: continue from it (it
    must have been written with the same settings, seed, start and targets; FileNotFoundError
    if absent). ``max_degrees``: stop after that many degrees in this call (the checkpoint lets a
    later call finish). ``callback(degree, info)`` after each degree. Raises
    ``sim.SimulationDiverged`` if every individual of a degree diverged.
    """
    config = SearchConfig() if config is None else config
    config.validate()
    if params is None:
        params = optimizer_params(config, bird)
    desired = np.asarray(desired, np.float32)
    if desired.ndim != 2 or desired.shape[1] != 3 or len(desired) < 1:
        raise ValueError(f"desired positions must be an (n >= 1, 3) array, got {desired.shape}")
    if not np.all(np.isfinite(desired)):
        raise ValueError("desired positions must be finite")
    n = len(desired) if n_degrees is None else int(n_degrees)
    if not 1 <= n <= len(desired):
        raise ValueError(f"n_degrees must be in [1, {len(desired)}] (rows of desired), got {n}")
    fp = ckpt.fingerprint(config, params, seed, start, desired)
    # Several CPU devices and a population that splits evenly: every input lives on all of them
    # and each generation's evaluation is split across them (``_evaluate``).
    put = parallel.replicate if config.split() else (lambda x: x)
    bird, params = put(bird), put(params)
    root = jax.random.PRNGKey(seed)
    k_init, k_run = jax.random.fold_in(root, 0), jax.random.fold_in(root, 1)
    spd = bird.physics.steps_per_degree
    phase = wingbeat_phase(start)
    res = empty_result(config, seed, desired, n, spd, start)
    if resume:
        if checkpoint is None:
            raise ValueError("resume needs a checkpoint path")
        data = ckpt.load_checkpoint(checkpoint)
        done = resume_into(res, data, checkpoint, fp)
        template = jax.eval_shape(lambda: (init_search(params, k_init, config=config), start))
        opt_state, sim_state = ckpt.restore(data, template)
    else:
        t0 = time.perf_counter()
        opt_state = jax.block_until_ready(init_search(params, k_init, config=config))
        res.compile_s += time.perf_counter() - t0  # almost all of it compilation
        sim_state, done = start, 0
        if checkpoint:
            t0 = time.perf_counter()
            ckpt.save_checkpoint(checkpoint, fp, 0, opt_state, sim_state, k_run, res)
            res.checkpoint_s += time.perf_counter() - t0

    stop = n if max_degrees is None else min(n, done + int(max_degrees))
    if done < stop:
        opt_state, sim_state = put((opt_state, sim_state))
        tol, min_gen = stop_rule(config)
        tol, min_gen = put((jnp.asarray(tol, jnp.float32), jnp.asarray(min_gen, jnp.int32)))
        degree_c, dt = compiled(
            search_degree,
            {"config": program_config(config)},
            bird,
            params,
            opt_state,
            sim_state,
            *put(horizon_window(desired, done, config, phase)),
            put(k_run),
            put(jnp.asarray(True)),
            put(jnp.asarray(config.generations, jnp.int32)),
            put(jnp.asarray(True)),
            tol,
            min_gen,
        )
        res.compile_s += dt

    pop_based = population_based(config)
    for d in range(done, stop):
        t0 = time.perf_counter()
        k_d = jax.random.fold_in(k_run, d)
        first = jnp.asarray(pop_based and (d == 0 or config.reevaluate))
        window = horizon_window(desired, d, config, phase)
        new = bool(config.wingbeat_generations) and (d == 0 or (phase + d) % 360 == 0)
        gens = jnp.asarray(config.wingbeat_generations if new else config.generations, jnp.int32)
        opt_state, sim_state, out = degree_c(
            bird,
            params,
            *put((opt_state, sim_state, *window, k_d, first, gens, jnp.asarray(new))),
            tol,
            min_gen,
        )
        out = jax.device_get(out)
        c = out.counts
        dt_run = time.perf_counter() - t0
        res.run_s += dt_run
        res.fitness[d], res.genes[d], res.com[d] = out.fitness, out.genes, out.com
        res.times[d] = float(sim_state.data.time)
        for k, v in res.records.items():
            v[d * spd : (d + 1) * spd] = out.records[k]
        res.evaluations[d] = int(c.generation)
        res.population_evaluations[d] = int(c.population)
        res.degrees[d] = int(c.degrees)
        res.generations[d] = int(c.generations)
        res.failed += int(c.failed)
        res.degrees_done = d + 1
        if not np.isfinite(out.fitness):
            raise sim.SimulationDiverged(
                f"GA degree {d}: all {int(c.generation + c.population)} evaluations diverged "
                "(fitness +inf); nothing to commit. " + _why_all_diverged(opt_state)
            )
        sim.check(sim_state, f"the committed flight of GA degree {d}")
        if checkpoint:
            t0 = time.perf_counter()
            ckpt.save_checkpoint(checkpoint, fp, d + 1, opt_state, sim_state, k_run, res)
            res.checkpoint_s += time.perf_counter() - t0
        if callback is not None:
            evals = int(c.generation + c.population)
            callback(
                d,
                {
                    "fitness": float(out.fitness),
                    "evaluations": evals,
                    "run_s": dt_run,
                    "result": res,
                },
            )

    res.final_state, res.opt_state = sim_state, opt_state
    return res
