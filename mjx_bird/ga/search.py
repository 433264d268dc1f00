"""Per-degree wingbeat search of Algorithm 5.1, with counting, checkpoints and exact resume.

For every wingbeat angle Theta (one degree after another) the optimiser runs G generations; each
individual's fitness is the error of the mass centre it reaches after that degree from the current
vehicle state (``evaluate.evaluate_population``); the best individual seen in the degree is then
committed (the vehicle takes its state after that degree) and the next degree starts from it.

Structure (STYLE.md): a degree is one jitted call (``search_degree``), its G generations a
``lax.scan`` of ``generation`` (itself one jitted call when used alone), the population one vmap
over MJX states. Fixed sizes sit in the static ``SearchConfig``; what the optimiser tunes (rates,
bounds) in its traced ``Params``.

Which population the search keeps: as in Algorithm 5.1 the population is initialised and
evaluated once (lines 1-5, on degree 0) and then evolves across all degrees; the fitness the first
generation of a degree ranks by is therefore the previous degree's. ``reevaluate=True`` instead
re-evaluates the carried population on every degree before its first generation (P more
evaluations per degree; DE, which compares trials with their parents' fitness, needs it).

Counting (``SearchResult``): an *evaluation* is one individual's fitness on one degree, counted
where it happens (``Evaluation.count`` summed by ``Counters``): every generation (P; the paper's
100 x 1000 x 360 = 3.6e7 counts these), the initial population (P once, ``init_evaluations``,
not in the paper's figure) and with ``reevaluate`` the carried population (P per later degree).
``ga_evaluations`` is their total.

Randomness: key(seed) -> fold_in(., 0) for the initial population, fold_in(., 1) -> fold_in(.,
degree) for each degree -> fold_in(., generation). A degree's randomness depends only on the
seed and its number, so a resumed run repeats an uninterrupted one bit for bit.

Checkpoints (``checkpoint=PATH``): after the initialisation and after every degree, an npz with
the optimiser and vehicle state arrays, the RNG key, the per-degree results and the counters,
written to a temporary file and moved into place with ``os.replace`` (a kill leaves the previous
checkpoint intact).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax
from evosax.algorithms import CMA_ES, DifferentialEvolution, SimpleGA
from flax import struct

from mjx_bird import parallel, sim
from mjx_bird.constants import NGENE
from mjx_bird.ga.algorithm import PaperGA, check_params, gene_bounds
from mjx_bird.ga.evaluate import Evaluation, cosine_reference, evaluate_population

#: Optimisers selectable by name. ``paper_ga`` searches in radians inside the joint limits; the
#: evosax ones search the unit box, mapped to the limits after clipping (``decode``).
OPTIMIZERS = ("paper_ga", "simple_ga", "cma_es", "de")
_POPULATION_BASED = ("paper_ga", "simple_ga", "de")
_MIN_POPULATION = {"paper_ga": 2, "simple_ga": 2, "cma_es": 2, "de": 4}

# Unit-box settings for the evosax optimisers (their own defaults assume a scale of ~1).
SIMPLE_GA_STD = 0.1  # Gaussian mutation std in the unit box: 0.1 of each joint's range
CMA_ES_STD_INIT = 0.25  # initial step in the unit box, the mean starting at its centre

CHECKPOINT_VERSION = 1


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """Static settings of the search (sizes and switches; hashable, a jit static argument).

    population_size P, generations G per degree, optimiser name (``OPTIMIZERS``), elitism (best
    individuals kept unchanged, ``paper_ga`` only), horizon_degrees (1 = Algorithm 5.1, see
    ``evaluate``), reevaluate (see module docstring), shard: split each generation's population
    across the CPU devices (``parallel``; identical results; used only when there are several
    devices and P splits evenly). Off by default: a generation of Algorithm 5.1 evaluates one
    degree, one physics step per individual, too little work to pay for the devices'
    synchronisation (measured P = 100, G = 20: 33.6k evaluations/s on one device, 12.5k on two).
    """

    population_size: int = 32
    generations: int = 10
    optimizer: str = "paper_ga"
    elitism: int = 1
    horizon_degrees: int = 1
    reevaluate: bool = False
    shard: bool = False

    def split(self) -> bool:
        """True if the population is split across devices (``shard`` and it splits evenly)."""
        return self.shard and parallel.can_shard(self.population_size)

    def validate(self) -> None:
        """Raise ValueError naming the allowed range of the first bad setting."""
        if self.optimizer not in OPTIMIZERS:
            raise ValueError(
                f"optimizer must be one of {', '.join(OPTIMIZERS)}; got {self.optimizer!r}"
            )
        p_min = _MIN_POPULATION[self.optimizer]
        if int(self.population_size) != self.population_size or self.population_size < p_min:
            raise ValueError(
                f"population size must be an integer >= {p_min} for {self.optimizer}, "
                f"got {self.population_size}"
            )
        if int(self.generations) != self.generations or self.generations < 1:
            raise ValueError(f"generations must be an integer >= 1, got {self.generations}")
        if not 0 <= self.elitism < self.population_size:
            raise ValueError(
                f"elitism must be in [0, population size - 1 = {self.population_size - 1}], "
                f"got {self.elitism}"
            )
        if (
            int(self.horizon_degrees) != self.horizon_degrees
            or not 1 <= self.horizon_degrees <= 360
        ):
            raise ValueError(
                f"horizon_degrees must be an integer in [1, 360], got {self.horizon_degrees}"
            )


# ---------------------------------------------------------------------------------------------
# Optimisers by name
# ---------------------------------------------------------------------------------------------


def make_optimizer(config: SearchConfig, bounds: tuple | None = None):
    """The evosax algorithm named by ``config.optimizer`` (18 genes, P individuals).

    ``bounds`` (lower, upper) only feed ``PaperGA.default_params``.
    """
    n, sol = config.population_size, jnp.zeros(NGENE)
    if config.optimizer == "paper_ga":
        lo, hi = (None, None) if bounds is None else bounds
        return PaperGA(n, sol, lower=lo, upper=hi, elitism=config.elitism)
    if config.optimizer == "simple_ga":
        return SimpleGA(n, sol, std_schedule=optax.constant_schedule(SIMPLE_GA_STD))
    if config.optimizer == "cma_es":
        return CMA_ES(n, sol)
    if config.optimizer == "de":
        return DifferentialEvolution(n, sol)
    raise ValueError(f"optimizer must be one of {', '.join(OPTIMIZERS)}; got {config.optimizer!r}")


def optimizer_params(config: SearchConfig, bird, **overrides):
    """The optimiser's default Params (for ``paper_ga`` with the joint-limit bounds), with
    ``overrides`` (fields of that optimiser's Params, e.g. ``crossover_rate``) replaced.

    Raises ValueError for an unknown field or a rate outside [0, 1].
    """
    config.validate()
    lo, hi = gene_bounds(bird)
    algo = make_optimizer(config, (np.asarray(lo), np.asarray(hi)))
    params = algo.default_params
    if config.optimizer == "cma_es":
        params = params.replace(std_init=jnp.asarray(CMA_ES_STD_INIT))
    names = {f.name for f in dataclasses.fields(params)}
    unknown = sorted(set(overrides) - names)
    if unknown:
        raise ValueError(
            f"{config.optimizer} has no parameter {', '.join(unknown)}; "
            f"its parameters are {', '.join(sorted(names))}"
        )
    for k, v in overrides.items():
        if k.endswith("_rate") and not 0.0 <= float(v) <= 1.0:
            raise ValueError(f"{k} must be in [0, 1], got {v}")
    params = params.replace(**overrides)
    if config.optimizer == "paper_ga":
        check_params(params)
    return params


def decode(config: SearchConfig, bird, solutions: jax.Array) -> jax.Array:
    """Optimiser solutions -> genes (rad) inside the joint limits.

    ``paper_ga`` already works in radians within the limits (a clip guards only rounding);
    the evosax optimisers work in the unit box, clipped to it, then scaled to the limits.
    """
    lo, hi = gene_bounds(bird)
    if config.optimizer == "paper_ga":
        return jnp.clip(solutions, lo, hi)
    return jnp.clip(lo + jnp.clip(solutions, 0.0, 1.0) * (hi - lo), lo, hi)


def _initial_solutions(config: SearchConfig, algo, key, params):
    if config.optimizer == "paper_ga":
        return algo.sample_population(key, params)
    return jax.random.uniform(key, (config.population_size, NGENE))


def population_based(config: SearchConfig) -> bool:
    """Whether the optimiser carries an evaluated population (all but CMA-ES)."""
    return config.optimizer in _POPULATION_BASED


# ---------------------------------------------------------------------------------------------
# Jitted pieces: initialisation, one generation, one degree
# ---------------------------------------------------------------------------------------------


@struct.dataclass
class Best:
    """Best individual seen in the current degree: fitness (m^2), genes (18,) rad, the vehicle
    after its first degree, the mass centre (3,) m its fitness scored."""

    fitness: jax.Array
    genes: jax.Array
    state: sim.State
    com: jax.Array


def empty_best(sim_state: sim.State) -> Best:
    """No candidate yet (fitness +inf); positions in the state's float type (x64 or not)."""
    dtype = sim_state.data.qpos.dtype
    return Best(
        fitness=jnp.asarray(jnp.inf, dtype),
        genes=jnp.full((NGENE,), jnp.nan, jnp.result_type(float)),
        state=sim_state,
        com=jnp.full((3,), jnp.nan, dtype),
    )


def _pick(states: sim.State, i, like: sim.State) -> sim.State:
    """Member i of a batch of states, as ``like`` with that member's integration state (qpos,
    qvel, time, Theta, failure). The other Data fields are derived quantities that every step
    recomputes from these before use; not gathering them (~150 arrays per generation) saves
    ~10 % of a generation. They keep the values of ``like``."""
    d = like.data.replace(
        qpos=states.data.qpos[i], qvel=states.data.qvel[i], time=states.data.time[i]
    )
    return like.replace(
        data=d, theta=states.theta[i], fail=states.fail[i], fail_time=states.fail_time[i]
    )


def _update_best(best: Best, ev: Evaluation, genes: jax.Array) -> Best:
    i = jnp.argmin(ev.fitness)
    cand = Best(ev.fitness[i], genes[i], _pick(ev.state, i, best.state), ev.com[i])
    better = cand.fitness < best.fitness
    return jax.tree.map(lambda a, b: jnp.where(better, a, b).astype(b.dtype), cand, best)


@struct.dataclass
class Counters:
    """Evaluations counted in the jitted code where they happen (int32 per degree call).

    generation: in generations (the paper's P x G per degree); population: of the initial
    population (degree 0) or the re-evaluated carried one (``reevaluate``); failed: evaluations
    that diverged (fitness +inf), of either kind.
    """

    generation: jax.Array
    population: jax.Array
    failed: jax.Array

    @staticmethod
    def zero() -> "Counters":
        z = jnp.zeros((), jnp.int32)
        return Counters(z, z, z)

    def add(self, ev: Evaluation, of_population: jax.Array) -> "Counters":
        n = jnp.sum(ev.count)
        return Counters(
            self.generation + jnp.where(of_population, 0, n),
            self.population + jnp.where(of_population, n, 0),
            self.failed + jnp.sum(jnp.where(jnp.isinf(ev.fitness), ev.count, 0)),
        )


@partial(jax.jit, static_argnames=("config",))
def init_search(params, key, *, config: SearchConfig):
    """Algorithm 5.1 line 1: the optimiser state with a random population (uniform in the joint
    limits; fitness +inf until the first degree evaluates it, lines 2-5). CMA-ES: its mean at
    the centre of the limits."""
    algo = make_optimizer(config)
    if not population_based(config):
        return algo.init(key, jnp.full((NGENE,), 0.5), params)
    k_pop, k_init = jax.random.split(key)
    solutions = _initial_solutions(config, algo, k_pop, params)
    return algo.init(k_init, solutions, jnp.full((config.population_size,), jnp.inf), params)


def _evaluate(bird, config, solutions, sim_state, desired):
    genes = decode(config, bird, solutions)
    if config.split():  # the population split across the CPU devices (parallel.py)
        genes = parallel.constrain(genes)
    ev = evaluate_population(bird, sim_state, genes, desired, config.horizon_degrees)
    return genes, ev


def _step(bird, config, params, carry, sim_state, desired, key, of_population):
    """Ask a new population (or, if ``of_population``, take the carried one), evaluate it on the
    degree, tell the optimiser (or store the carried population's fitness), update the best."""
    opt_state, best, counts = carry
    algo = make_optimizer(config)
    k_ask, k_tell = jax.random.split(key)
    asked, asked_state = algo.ask(k_ask, opt_state, params)
    if population_based(config):
        solutions = jnp.where(of_population, opt_state.population, asked)
    else:
        solutions = asked
    genes, ev = _evaluate(bird, config, solutions, sim_state, desired)
    told, _ = algo.tell(k_tell, solutions, ev.fitness, asked_state, params)
    if population_based(config):
        stored = opt_state.replace(fitness=jnp.where(jnp.isnan(ev.fitness), jnp.inf, ev.fitness))
        opt_state = jax.tree.map(lambda a, b: jnp.where(of_population, a, b), stored, told)
    else:
        opt_state = told
    return opt_state, _update_best(best, ev, genes), counts.add(ev, of_population)


def _generation(bird, params, opt_state, best, counts, sim_state, desired, key, *, config):
    return _step(bird, config, params, (opt_state, best, counts), sim_state, desired, key, False)


#: Algorithm 5.1 lines 8-15, one generation: ask (rank, crossover, mutation), evaluate, tell.
#: ``generation(bird, params, opt_state, best, counters, sim_state, desired, key, config=...)``
#: -> (opt_state, best, counters).
generation = jax.jit(_generation, static_argnames=("config",))


@struct.dataclass
class DegreeResult:
    """What one degree produced: best fitness (m^2) and genes (rad), the committed vehicle's mass
    centre (m) after the degree, and the degree's counters."""

    fitness: jax.Array
    genes: jax.Array
    com: jax.Array
    counts: Counters


@partial(jax.jit, static_argnames=("config",))
def search_degree(
    bird, params, opt_state, sim_state, desired, key, evaluate_first, *, config: SearchConfig
):
    """One wingbeat degree (Algorithm 5.1 lines 7-16): G generations in a ``lax.scan``.

    ``desired`` (3,) m is the position the fitness scores, ``key`` the degree's key.
    ``evaluate_first`` (traced bool; population-based optimisers): first evaluate the
    carried population on this degree (lines 2-5 on degree 0; every degree with
    ``reevaluate``). That evaluation is the scan's step 0, skipped by ``lax.cond`` when not
    asked for, so the whole degree compiles a single MJX rollout. The best individual seen is
    committed. Returns (opt_state, committed vehicle state, DegreeResult).
    """
    carry = (opt_state, empty_best(sim_state), Counters.zero())
    if population_based(config):
        steps = jnp.arange(config.generations + 1)  # step 0: the carried population
    else:
        steps = jnp.arange(1, config.generations + 1)

    def body(carry, g):
        def run(c):
            return _step(
                bird, config, params, c, sim_state, desired, jax.random.fold_in(key, g), g == 0
            )

        skip = (g == 0) & ~evaluate_first
        return jax.lax.cond(skip, lambda c: c, run, carry), None

    (opt_state, best, counts), _ = jax.lax.scan(body, carry, steps)
    com = sim.mass_centre_of(bird, best.state.data)
    return opt_state, best.state, DegreeResult(best.fitness, best.genes, com, counts)


#: The cosine reference flight (``evaluate.cosine_reference``), jitted once for ``compiled``.
reference = jax.jit(cosine_reference, static_argnames=("n_degrees",))


# ---------------------------------------------------------------------------------------------
# Driver: degrees, counters, checkpoints
# ---------------------------------------------------------------------------------------------

_EXECUTABLES: dict = {}


def compiled(fn, static: dict, *args) -> tuple[Callable, float]:
    """(executable, compile seconds) of the jitted ``fn`` for these arguments' shapes and the
    ``static`` keyword arguments; compiled once per process (0 s when reused), so a search, its
    resumption and a second run in the same process share one compilation."""
    leaves, treedef = jax.tree.flatten(args)
    avals = tuple((np.shape(x), jnp.result_type(x)) for x in leaves)
    key = (fn, tuple(sorted(static.items())), treedef, avals)
    if key in _EXECUTABLES:
        return _EXECUTABLES[key], 0.0
    t0 = time.perf_counter()
    exe = fn.lower(*args, **static).compile()
    _EXECUTABLES[key] = exe
    return exe, time.perf_counter() - t0


@dataclasses.dataclass
class SearchResult:
    """Per-degree results (rows 0..degrees_done-1 valid) and counters of a search.

    fitness (n,) m^2; genes (n, 18) rad; com (n, 3) m, mass centre of the committed vehicle after
    each degree; times (n,) s; desired (n, 3) m; evaluations (n,) in each degree's generations;
    population_evaluations (n,) of the initial (degree 0) or re-evaluated population; failed
    (diverged evaluations, +inf fitness). Wall times (s, summed over resumed sessions):
    compile_s (XLA compilation), run_s (the degrees' computation), checkpoint_s (writing).
    """

    config: SearchConfig
    seed: int
    degrees_done: int
    fitness: np.ndarray
    genes: np.ndarray
    com: np.ndarray
    times: np.ndarray
    desired: np.ndarray
    evaluations: np.ndarray
    population_evaluations: np.ndarray
    failed: int
    compile_s: float
    run_s: float
    checkpoint_s: float
    sessions: int
    final_state: Any = None
    opt_state: Any = None

    @property
    def n_degrees(self) -> int:
        return len(self.desired)

    @property
    def complete(self) -> bool:
        return self.degrees_done == self.n_degrees

    @property
    def generation_evaluations(self) -> int:
        """Evaluations in generations: the paper's P x G x degrees."""
        return int(np.sum(self.evaluations[: self.degrees_done]))

    @property
    def init_evaluations(self) -> int:
        """Evaluations of the initial population (Algorithm 5.1 lines 2-5), P."""
        return int(self.population_evaluations[0]) if self.degrees_done else 0

    @property
    def reevaluations(self) -> int:
        """Evaluations of the carried population on later degrees (``reevaluate``)."""
        return int(np.sum(self.population_evaluations[1 : self.degrees_done]))

    @property
    def ga_evaluations(self) -> int:
        """All evaluations: initial population + generations (+ re-evaluations)."""
        return self.generation_evaluations + int(
            np.sum(self.population_evaluations[: self.degrees_done])
        )


def _hash_arrays(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.ascontiguousarray(np.asarray(a))
        h.update(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()[:16]


def fingerprint(config: SearchConfig, params, seed: int, start: sim.State, desired) -> dict:
    """What must match for a checkpoint to be resumed: settings, seed, start state, targets."""
    p = {f.name: np.asarray(getattr(params, f.name)).tolist() for f in dataclasses.fields(params)}
    return {
        "version": CHECKPOINT_VERSION,
        "config": dataclasses.asdict(config),
        "params": p,
        "seed": int(seed),
        "start": _hash_arrays(start.data.qpos, start.data.qvel, start.theta),
        "desired": _hash_arrays(desired),
    }


_RESULT_ARRAYS = ("fitness", "genes", "com", "times", "evaluations", "population_evaluations")


def save_checkpoint(path: str, fp: dict, degree: int, opt_state, sim_state, key, res: SearchResult):
    """Atomically write the search after ``degree`` degrees (temp file + fsync + os.replace):
    optimiser and committed vehicle state arrays, RNG key, per-degree results, counters."""
    leaves = jax.tree.leaves((opt_state, sim_state))
    arrays = {f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)}
    arrays.update({k: getattr(res, k) for k in _RESULT_ARRAYS})
    arrays.update(
        fingerprint=np.asarray(json.dumps(fp, sort_keys=True)),
        degree=np.asarray(degree, np.int64),
        key=np.asarray(key),
        desired=res.desired,
        failed=np.asarray(res.failed, np.int64),
        compile_s=np.asarray(res.compile_s),
        run_s=np.asarray(res.run_s),
        checkpoint_s=np.asarray(res.checkpoint_s),
        sessions=np.asarray(res.sessions, np.int64),
    )
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    tmp = os.path.join(d, f".{os.path.basename(path)}.{os.getpid()}.tmp")
    with open(tmp, "wb") as f:
        np.savez(f, **arrays)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def load_checkpoint(path: str) -> dict:
    """The arrays of a checkpoint (``fingerprint`` decoded to a dict)."""
    if not os.path.exists(path):
        raise FileNotFoundError(f"no checkpoint at {path!r}")
    with np.load(path) as z:
        data = {k: z[k] for k in z.files}
    data["fingerprint"] = json.loads(str(data["fingerprint"]))
    return data


def _restore(data: dict, template) -> Any:
    leaves_t, treedef = jax.tree.flatten(template)
    n = sum(k.startswith("leaf_") for k in data)
    if n != len(leaves_t):
        raise ValueError(f"checkpoint holds {n} state arrays, this search needs {len(leaves_t)}")
    leaves = []
    for i, t in enumerate(leaves_t):
        a = data[f"leaf_{i:04d}"]
        if a.shape != t.shape or a.dtype != t.dtype:
            raise ValueError(
                f"checkpoint state array {i} is {a.dtype}{a.shape}, expected {t.dtype}{t.shape}"
            )
        leaves.append(jnp.asarray(a))
    return jax.tree.unflatten(treedef, leaves)


def _why_all_diverged(opt_state) -> str:
    """The likely cause when a whole degree diverged, for the error message."""
    bad = not all(np.all(np.isfinite(np.asarray(x))) for x in jax.tree.leaves(opt_state)
                  if jnp.issubdtype(jnp.result_type(x), jnp.floating))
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


def run_search(
    bird,
    start: sim.State,
    desired,
    config: SearchConfig = SearchConfig(),
    params=None,
    seed: int = 0,
    checkpoint: str | None = None,
    resume: bool = False,
    max_degrees: int | None = None,
    callback: Callable[[int, dict], None] | None = None,
) -> SearchResult:
    """Algorithm 5.1 over the degrees of ``desired`` ((n, 3) m: the mass centre wanted after each
    degree, e.g. ``cosine_reference(...).positions`` or waypoints), from ``start``.

    ``params``: the optimiser's (default ``optimizer_params(config, bird)``). ``checkpoint``: npz
    path written after the initialisation and every degree; ``resume``: continue from it (it
    must have been written with the same settings, seed, start and targets; FileNotFoundError
    if absent). ``max_degrees``: stop after that many degrees in this call (the checkpoint lets a
    later call finish). ``callback(degree, info)`` after each degree. Raises
    ``sim.SimulationDiverged`` if every individual of a degree diverged.
    """
    config.validate()
    if params is None:
        params = optimizer_params(config, bird)
    desired = np.asarray(desired, np.float32)
    if desired.ndim != 2 or desired.shape[1] != 3 or len(desired) < 1:
        raise ValueError(f"desired positions must be an (n >= 1, 3) array, got {desired.shape}")
    n = len(desired)
    fp = fingerprint(config, params, seed, start, desired)
    # Several CPU devices and a population that splits evenly: every input lives on all of them
    # and each generation's evaluation is split across them (``_evaluate``).
    put = parallel.replicate if config.split() else (lambda x: x)
    bird, params = put(bird), put(params)
    root = jax.random.PRNGKey(seed)
    k_init, k_run = jax.random.fold_in(root, 0), jax.random.fold_in(root, 1)
    h = config.horizon_degrees

    def target(d):
        return jnp.asarray(desired[min(d + h - 1, n - 1)])

    res = SearchResult(
        config=config,
        seed=int(seed),
        degrees_done=0,
        fitness=np.full(n, np.nan, np.float32),
        genes=np.full((n, NGENE), np.nan, np.float32),
        com=np.full((n, 3), np.nan, np.float32),
        times=np.full(n, np.nan, np.float32),
        desired=desired,
        evaluations=np.zeros(n, np.int64),
        population_evaluations=np.zeros(n, np.int64),
        failed=0,
        compile_s=0.0,
        run_s=0.0,
        checkpoint_s=0.0,
        sessions=1,
    )
    if resume:
        if checkpoint is None:
            raise ValueError("resume needs a checkpoint path")
        data = load_checkpoint(checkpoint)
        if data["fingerprint"] != fp:
            diff = sorted(k for k in fp if data["fingerprint"].get(k) != fp[k])
            raise ValueError(
                f"checkpoint {checkpoint!r} was written with different {', '.join(diff)}; "
                "resume with the settings it was started with"
            )
        template = jax.eval_shape(lambda: (init_search(params, k_init, config=config), start))
        opt_state, sim_state = _restore(data, template)
        done = int(data["degree"])
        for k in _RESULT_ARRAYS:
            getattr(res, k)[:] = data[k]
        res.failed = int(data["failed"])
        res.compile_s = float(data["compile_s"])
        res.run_s = float(data["run_s"])
        res.checkpoint_s = float(data["checkpoint_s"])
        res.sessions = int(data["sessions"]) + 1
        res.degrees_done = done
    else:
        t0 = time.perf_counter()
        opt_state = jax.block_until_ready(init_search(params, k_init, config=config))
        res.compile_s += time.perf_counter() - t0  # almost all of it compilation
        sim_state, done = start, 0
        if checkpoint:
            t0 = time.perf_counter()
            save_checkpoint(checkpoint, fp, 0, opt_state, sim_state, k_run, res)
            res.checkpoint_s += time.perf_counter() - t0

    stop = n if max_degrees is None else min(n, done + int(max_degrees))
    if done < stop:
        opt_state, sim_state = put((opt_state, sim_state))
        degree_c, dt = compiled(
            search_degree,
            {"config": config},
            bird,
            params,
            opt_state,
            sim_state,
            put(target(done)),
            put(k_run),
            put(jnp.asarray(True)),
        )
        res.compile_s += dt

    for d in range(done, stop):
        t0 = time.perf_counter()
        k_d = jax.random.fold_in(k_run, d)
        first = jnp.asarray(population_based(config) and (d == 0 or config.reevaluate))
        opt_state, sim_state, out = degree_c(
            bird, params, *put((opt_state, sim_state, target(d), k_d, first))
        )
        fit, genes, com = np.asarray(out.fitness), np.asarray(out.genes), np.asarray(out.com)
        c = jax.device_get(out.counts)
        t_sim = float(sim_state.data.time)
        dt_run = time.perf_counter() - t0
        res.run_s += dt_run
        res.fitness[d], res.genes[d], res.com[d], res.times[d] = fit, genes, com, t_sim
        res.evaluations[d] = int(c.generation)
        res.population_evaluations[d] = int(c.population)
        res.failed += int(c.failed)
        res.degrees_done = d + 1
        if not np.isfinite(fit):
            raise sim.SimulationDiverged(
                f"GA degree {d}: all {int(c.generation + c.population)} evaluations diverged "
                "(fitness +inf); nothing to commit. " + _why_all_diverged(opt_state)
            )
        if checkpoint:
            t0 = time.perf_counter()
            save_checkpoint(checkpoint, fp, d + 1, opt_state, sim_state, k_run, res)
            res.checkpoint_s += time.perf_counter() - t0
        if callback is not None:
            evals = int(c.generation + c.population)
            callback(
                d, {"fitness": float(fit), "evaluations": evals, "run_s": dt_run, "result": res}
            )

    res.final_state, res.opt_state = sim_state, opt_state
    return res
