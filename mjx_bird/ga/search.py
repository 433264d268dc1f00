"""Per-degree wingbeat search of Algorithm 5.1, with counting, checkpoints and exact resume.

For every wingbeat angle Theta (one degree after another) the optimiser runs up to G generations;
each individual's fitness is the error of the mass centre it reaches from the current vehicle
state against the desired positions (``evaluate.evaluate_population``: after one degree in the
literal algorithm, over a receding horizon of H degrees by default); the best individual of the
degree is then flown for one degree by a single recorded rollout (``evaluate.commit``), the vehicle
takes the state that rollout produced, and the next degree starts from it. The search sees only
the start state and the desired positions.

Structure (STYLE.md): a degree is one jitted call (``degree.search_degree``), its G generations a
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
360 of both per wingbeat. The memetic step (``SearchConfig.polish``) is counted apart: its
gradient steps (``polish_steps``) and the degrees they flew forward (``polish_degrees``).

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

import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.ga import checkpoint as ckpt
from mjx_bird.ga.config import SearchConfig
from mjx_bird.ga.degree import (
    DegreeResult,
    init_search,
    program_config,
    search_degree,
    stop_rule,
)
from mjx_bird.ga.evaluate import cosine_reference, horizon_weights
from mjx_bird.ga.optimizers import optimizer_params, population_based
from mjx_bird.ga.result import SearchResult, empty_result, resume_into
from mjx_bird.physics import sim
from mjx_bird.runtime import parallel
from mjx_bird.runtime.executables import compiled, strong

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
    desired, n = _checked_desired(desired, n_degrees)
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
    opt_state, sim_state, done = _start(
        res, config, params, start, k_init, k_run, checkpoint, resume, fp
    )

    stop = n if max_degrees is None else min(n, done + int(max_degrees))
    if done < stop:
        opt_state, sim_state = put((opt_state, sim_state))
        degree_c, tol, min_gen = _compile_degree(
            res, config, put, bird, params, opt_state, sim_state, desired, done, phase, k_run
        )

    for d in range(done, stop):
        t0 = time.perf_counter()
        inputs = _degree_inputs(config, desired, d, phase, k_run)
        opt_state, sim_state, out = degree_c(
            bird,
            params,
            *put((opt_state, sim_state, *inputs)),
            tol,
            min_gen,
            *put(_plan_inputs(config, d, phase)),
        )
        out = jax.device_get(out)
        dt_run = time.perf_counter() - t0
        res.run_s += dt_run
        _keep_degree(res, d, out, sim_state, opt_state, spd)
        if checkpoint:
            t0 = time.perf_counter()
            ckpt.save_checkpoint(checkpoint, fp, d + 1, opt_state, sim_state, k_run, res)
            res.checkpoint_s += time.perf_counter() - t0
        if callback is not None:
            evals = int(out.counts.generation + out.counts.population)
            info = {"fitness": float(out.fitness), "evaluations": evals, "run_s": dt_run}
            callback(d, {**info, "result": res})

    res.final_state, res.opt_state = sim_state, opt_state
    return res


def _checked_desired(desired, n_degrees: int | None) -> tuple[np.ndarray, int]:
    """``run_search``'s desired positions as float32 (n >= 1, 3), finite, and the degrees to
    search (default: one per row); ValueError naming the problem."""
    desired = np.asarray(desired, np.float32)
    if desired.ndim != 2 or desired.shape[1] != 3 or len(desired) < 1:
        raise ValueError(f"desired positions must be an (n >= 1, 3) array, got {desired.shape}")
    if not np.all(np.isfinite(desired)):
        raise ValueError("desired positions must be finite")
    n = len(desired) if n_degrees is None else int(n_degrees)
    if not 1 <= n <= len(desired):
        raise ValueError(f"n_degrees must be in [1, {len(desired)}] (rows of desired), got {n}")
    return desired, n


def _start(res, config, params, start, k_init, k_run, checkpoint, resume, fp):
    """(optimiser state, vehicle state, degrees done) a search starts from: the checkpoint's
    with ``resume`` (into ``res``), else a fresh initialisation (checkpointed if asked)."""
    if resume:
        if checkpoint is None:
            raise ValueError("resume needs a checkpoint path")
        data = ckpt.load_checkpoint(checkpoint)
        done = resume_into(res, data, checkpoint, fp)
        template = jax.eval_shape(lambda: (init_search(params, k_init, config=config), start))
        opt_state, sim_state = ckpt.restore(data, template)
        return opt_state, sim_state, done
    t0 = time.perf_counter()
    # strong types, as a checkpoint's: a resumed search runs the same compiled degree
    opt_state = strong(jax.block_until_ready(init_search(params, k_init, config=config)))
    res.compile_s += time.perf_counter() - t0  # almost all of it compilation
    if checkpoint:
        t0 = time.perf_counter()
        ckpt.save_checkpoint(checkpoint, fp, 0, opt_state, start, k_run, res)
        res.checkpoint_s += time.perf_counter() - t0
    return opt_state, start, 0


def _compile_degree(res, config, put, bird, params, opt_state, sim_state, desired, done, phase, k):
    """The compiled degree of ``config`` (its time added to ``res.compile_s``) and the stop
    rule's traced tolerance and minimum generations, placed by ``put``."""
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
        put(k),
        put(jnp.asarray(True)),
        put(jnp.asarray(config.generations, jnp.int32)),
        put(jnp.asarray(True)),
        tol,
        min_gen,
        *put(_plan_inputs(config, done, phase)),
    )
    res.compile_s += dt
    return degree_c, tol, min_gen


def _plan_inputs(config: SearchConfig, d: int, phase: int) -> tuple:
    """``search_degree``'s ``plan`` for degree ``d`` (a plan of two sets; none for one): the
    degrees left to the wingbeat boundary and whether the degree starts a wingbeat after the
    search's first degree."""
    if config.plan_sets == 1:
        return ()
    left = 360 - (phase + d) % 360
    return ((jnp.asarray(left, jnp.int32), jnp.asarray(d > 0 and left == 360)),)


def _degree_inputs(config: SearchConfig, desired, d: int, phase: int, k_run) -> tuple:
    """The traced inputs of degree ``d``'s call after the states: its horizon's desired
    positions and weights, its key, whether it evaluates the carried population first, its
    generations (the wingbeat's first degree may have its own) and whether it starts a
    wingbeat."""
    k_d = jax.random.fold_in(k_run, d)
    first = jnp.asarray(population_based(config) and (d == 0 or config.reevaluate))
    window = horizon_window(desired, d, config, phase)
    new = bool(config.wingbeat_generations) and (d == 0 or (phase + d) % 360 == 0)
    gens = jnp.asarray(config.wingbeat_generations if new else config.generations, jnp.int32)
    return (*window, k_d, first, gens, jnp.asarray(new))


def _keep_degree(res, d: int, out: DegreeResult, sim_state, opt_state, spd: int) -> None:
    """Degree ``d``'s results, counters and records into ``res``; ``sim.SimulationDiverged`` if
    every evaluation diverged or the committed flight did."""
    c = out.counts
    res.fitness[d], res.genes[d], res.com[d] = out.fitness, out.genes, out.com
    res.times[d] = float(sim_state.data.time)
    for k, v in res.records.items():
        v[d * spd : (d + 1) * spd] = out.records[k]
    res.evaluations[d] = int(c.generation)
    res.population_evaluations[d] = int(c.population)
    res.degrees[d] = int(c.degrees)
    res.generations[d] = int(c.generations)
    res.polish_steps[d] = int(c.polish)
    res.failed += int(c.failed)
    res.degrees_done = d + 1
    if not np.isfinite(out.fitness):
        raise sim.SimulationDiverged(
            f"GA degree {d}: all {int(c.generation + c.population)} evaluations diverged "
            "(fitness +inf); nothing to commit. " + _why_all_diverged(opt_state)
        )
    sim.check(sim_state, f"the committed flight of GA degree {d}")
