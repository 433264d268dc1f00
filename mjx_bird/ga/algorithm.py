"""The genetic algorithm of Sec. 5.3 / Algorithm 5.1 as an evosax population-based algorithm.

An individual is the 18 wingbeat parameters of Sec. 5.3.1: (u_down, u_up) of joints 1-6 and 13-15
(``GENE_JOINTS``), interleaved as ``[u_down_1, u_up_1, u_down_2, u_up_2, ..., u_down_15, u_up_15]``
(rad) so that a single-point cut falls between joints more often than inside one; joints 7-12
mirror 1-6 (``genes_to_amplitudes``). The ``asymmetric`` layout gives every one of the 15 joints
its own pair (30 genes), so that the two wings can differ and the vehicle can bank. Every gene
lives in its joint's limits [u_min, u_max] (Table 2), and no operator leaves them:

- initialisation uniform in the limits (Algorithm 5.1 line 1, ``uniform_population``);
- rank selection (line 8): Baker's linear ranking, ``rank_selection``;
- single-point crossover (line 9): a prefix of one parent and the suffix of another, ``crossover``;
- mutation (line 10): a Gaussian step on a few genes, clipped to the limits, ``mutation``; its
  step is the paper's fixed fraction of the range or self-adapted per individual (``adapt_step``);
- generational replacement (line 11), keeping ``elitism`` best individuals unchanged (not in the
  paper; ``elitism=0`` is the paper's literal GA).

evosax conventions: it minimises, ``State``/``Params`` are flax dataclasses (they extend evosax's
own; the package's other pytrees are ``physics.pytree`` dataclasses), the operators are pure
module-level functions on one solution, vmapped over the population; the population size and the
number of elites are static (on the instance), rates and bounds are traced (in ``Params``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np
from evosax.algorithms.population_based.base import (
    Params as BaseParams,
)
from evosax.algorithms.population_based.base import (
    PopulationBasedAlgorithm,
)
from evosax.algorithms.population_based.base import (
    State as BaseState,
)
from evosax.algorithms.population_based.base import (
    metrics_fn as base_metrics_fn,
)
from evosax.core.fitness_shaping import identity_fitness_shaping_fn
from evosax.types import Fitness, Population, Solution
from flax import struct

from mjx_bird.physics.constants import GENE_JOINTS, NGENE, NJOINT

#: Mutation steps of ``PaperGA``: the paper's fixed step, or one self-adapted per individual.
STEP_ADAPTATIONS = ("fixed", "self_adaptive")

# ---------------------------------------------------------------------------------------------
# Genes <-> joint amplitudes
# ---------------------------------------------------------------------------------------------

# Joint i takes its parameters from the gene joint it mirrors: 7-12 copy 1-6 (0-based 6-11 -> 0-5).
_MIRROR = tuple(i - 6 if 6 <= i < 12 else i for i in range(NJOINT))
#: For each of the 15 joints, the index (0..8) of the gene joint that drives it.
GENE_SOURCE = np.array([GENE_JOINTS.index(j) for j in _MIRROR])


#: Gene layouts: ``mirrored``, the paper's 18 genes (joints 7-12 copy 1-6), or ``asymmetric``,
#: (u_down, u_up) of all 15 joints (30 genes), so the wings can differ (bank and turn).
GENE_LAYOUTS = ("mirrored", "asymmetric")
_N_GENES = {"mirrored": NGENE, "asymmetric": 2 * NJOINT}


def n_genes(layout: str = "mirrored") -> int:
    """Genes per individual of a layout: 18 (mirrored) or 30 (asymmetric)."""
    if layout not in _N_GENES:
        raise ValueError(f"gene layout must be one of {', '.join(GENE_LAYOUTS)}, got {layout!r}")
    return _N_GENES[layout]


def _joints(layout: str) -> np.ndarray:
    return np.asarray(GENE_JOINTS) if n_genes(layout) == NGENE else np.arange(NJOINT)


def genes_to_amplitudes(genes: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Genes (rad) -> (u_up (15,), u_down (15,)) rad. 18 genes: joints 7-12 mirror 1-6;
    30 genes: every joint its own (the layout follows from the static length)."""
    if genes.shape[-1] == 2 * NJOINT:
        return genes[..., 1::2], genes[..., 0::2]
    src = jnp.asarray(GENE_SOURCE)
    return genes[..., 1::2][..., src], genes[..., 0::2][..., src]


def amplitudes_to_genes(u_up: jax.Array, u_down: jax.Array, layout: str = "mirrored") -> jax.Array:
    """Inverse of ``genes_to_amplitudes`` (mirrored: joints 7-12 are ignored)."""
    j = jnp.asarray(_joints(layout))
    return jnp.stack([u_down[..., j], u_up[..., j]], axis=-1).reshape(
        u_up.shape[:-1] + (n_genes(layout),)
    )


def gene_bounds(bird, layout: str = "mirrored") -> tuple[jax.Array, jax.Array]:
    """Lower and upper bound (n_genes,) rad of every gene: its joint's [u_min, u_max] (Table 2)."""
    j = jnp.asarray(np.repeat(_joints(layout), 2))
    return bird.q_min[j], bird.q_max[j]


# ---------------------------------------------------------------------------------------------
# Operators: pure functions (selection on the population, crossover/mutation on one solution)
# ---------------------------------------------------------------------------------------------


def uniform_population(
    key: jax.Array, lower: jax.Array, upper: jax.Array, population_size: int
) -> jax.Array:
    """Algorithm 5.1 line 1: (population_size, n) genes uniform in [lower, upper]."""
    u = jax.random.uniform(key, (population_size,) + jnp.shape(lower))
    return jnp.clip(lower + u * (upper - lower), lower, upper)


def rank_weights(population_size: int, selection_pressure: jax.Array) -> jax.Array:
    """Baker's linear ranking: selection probability of rank r (0 = best), summing to 1.

    p_r = (s - 2 (s - 1) r / (n - 1)) / n: the best is expected s times in the mating pool, the
    median once, the worst 2 - s times.
    """
    n = population_size
    r = jnp.arange(n) / max(n - 1, 1)
    w = selection_pressure - 2.0 * (selection_pressure - 1.0) * r
    return w / jnp.sum(w)


def rank_selection(
    key: jax.Array, fitness: Fitness, num: int, selection_pressure: jax.Array
) -> jax.Array:
    """Algorithm 5.1 line 8: indices (num,) of parents drawn by linear ranking on the fitness.

    Only the order of the fitness counts (NaN and inf rank last), so the selection does not
    depend on the error's scale, which shrinks from m^2 to um^2 within a degree.
    """
    fit = jnp.where(jnp.isnan(fitness), jnp.inf, fitness)
    order = jnp.argsort(fit)
    pos = jax.random.choice(
        key, fit.shape[0], (num,), p=rank_weights(fit.shape[0], selection_pressure)
    )
    return order[pos]


def crossover(
    key: jax.Array, parent_1: Solution, parent_2: Solution, crossover_rate: jax.Array
) -> Solution:
    """Single-point crossover (line 9): with probability crossover_rate the child is
    ``parent_1[:c] ++ parent_2[c:]`` with the cut c uniform in 1..n-1, else a copy of parent_1.

    Each gene is taken from a parent, so the child stays inside the bounds the parents satisfy.
    """
    key_do, key_cut = jax.random.split(key)
    n = parent_1.shape[-1]
    cut = jax.random.randint(key_cut, (), 1, n)
    do = jax.random.uniform(key_do) < crossover_rate
    take_1 = (jnp.arange(n) < cut) | ~do
    return jnp.where(take_1, parent_1, parent_2)


def mutation(
    key: jax.Array,
    solution: Solution,
    lower: jax.Array,
    upper: jax.Array,
    mutation_rate: jax.Array,
    mutation_scale: jax.Array,
) -> Solution:
    """Mutation (line 10): each gene, with probability mutation_rate, takes a Gaussian step of
    standard deviation mutation_scale * (upper - lower), then is clipped to [lower, upper]."""
    key_mask, key_step = jax.random.split(key)
    mask = jax.random.uniform(key_mask, solution.shape) < mutation_rate
    step = mutation_scale * (upper - lower) * jax.random.normal(key_step, solution.shape)
    return jnp.clip(jnp.where(mask, solution + step, solution), lower, upper)


def adapt_step(
    key: jax.Array, step: jax.Array, learning_rate: jax.Array, step_min, step_max
) -> jax.Array:
    """Self-adaptive mutation step (Schwefel 1977; Back 1996, Sec. 2.1.2): the child's step
    (fraction of each gene's range) is its parent's times exp(learning_rate * N(0, 1)), kept in
    [step_min, step_max]. Steps that produced surviving children survive with them, so the step
    shrinks as the population closes in on an optimum and grows again when the optimum moves."""
    return jnp.clip(step * jnp.exp(learning_rate * jax.random.normal(key)), step_min, step_max)


# ---------------------------------------------------------------------------------------------
# The algorithm
# ---------------------------------------------------------------------------------------------


@struct.dataclass
class State(BaseState):
    population: Population  # (population_size, n) genes, rad
    fitness: Fitness  # (population_size,) error of each individual, m^2 (inf if it failed)
    step: jax.Array  # (population_size,) mutation step of each individual, fraction of range


@struct.dataclass
class Params(BaseParams):
    """Tunable (traced) settings of ``PaperGA``; the paper gives no values, defaults are ours.

    - ``crossover_rate`` = 0.8: probability that a child is a single-point crossover of two
      parents rather than a copy of one; 0.6-0.9 is the usual range (De Jong 1975, Grefenstette
      1986), high because with 18 genes and elitism a copy rarely adds anything.
    - ``mutation_rate`` = 1/18: per-gene probability, the classic 1/L (Muhlenbein 1992; Back 1993):
      on average one gene of each child changes, so children stay near their good parents.
    - ``mutation_scale`` = 0.1: step standard deviation as a fraction of the gene's range (rad):
      0.1 of [-90, 90] deg is 18 deg for the stroke, 0.5 deg for the 10 deg elbow.
    - ``selection_pressure`` = 1.5: Baker's linear ranking s in [1, 2] (1 = uniform, 2 = the best
      expected twice, the worst never); 1.5 converged further than 2.0 on a known-optimum degree
      (16 individuals, 60 generations, 8 seeds: median error ratio 4e-4 against 8e-3), since
      the stronger pressure clones the population before mutation has explored.
    - ``step_learning_rate`` = 1/sqrt(n), ``step_min`` = 1e-6, ``step_max`` = 0.5: the
      self-adaptive step (``PaperGA(step="self_adaptive")``, ``adapt_step``): the usual
      learning rate of one log-normally adapted step per individual (Schwefel 1977; Back 1996);
      its first value is ``mutation_scale``. With the fixed step of the paper's operators the
      search cannot resolve much below ``mutation_scale`` of a gene's range; the adaptive step
      resolves to ``step_min`` (1e-6 of the range, float32 resolution of the genes).
    - ``lower``/``upper``: gene bounds (rad), (n,): the joint limits of ``gene_bounds``.
    """

    lower: jax.Array
    upper: jax.Array
    crossover_rate: float = 0.8
    mutation_rate: float = 1.0 / NGENE
    mutation_scale: float = 0.1
    selection_pressure: float = 1.5
    step_learning_rate: float = 1.0 / math.sqrt(NGENE)  # 30 genes: set 1/sqrt(30)
    step_min: float = 1e-6
    step_max: float = 0.5


#: Allowed ranges of the scalar ``Params`` fields, checked by ``check_params``.
PARAM_RANGES = {
    "crossover_rate": (0.0, 1.0),
    "mutation_rate": (0.0, 1.0),
    "mutation_scale": (0.0, 1.0),
    "selection_pressure": (1.0, 2.0),
    "step_learning_rate": (0.0, 10.0),
    "step_min": (0.0, 1.0),
    "step_max": (0.0, 1.0),
}


def check_params(params: Params) -> None:
    """Raise ValueError naming the allowed range if a rate or bound is out of it."""
    for name, (lo, hi) in PARAM_RANGES.items():
        v = float(getattr(params, name))
        if not lo <= v <= hi:
            raise ValueError(f"PaperGA {name} must be in [{lo:g}, {hi:g}], got {v:g}")
    lower, upper = np.asarray(params.lower), np.asarray(params.upper)
    if not float(params.step_min) <= float(params.step_max):
        raise ValueError("PaperGA step_min must be <= step_max")
    if lower.shape != upper.shape or not np.all(lower <= upper):
        raise ValueError("PaperGA bounds must satisfy lower <= upper element-wise (same shape)")


class PaperGA(PopulationBasedAlgorithm):
    """Algorithm 5.1's GA: rank selection, single-point crossover, bounded mutation, elitism.

    ``lower``/``upper`` (n,) only set ``default_params``; the operators read the bounds from the
    params they are given. ``elitism`` (static) best individuals pass unchanged to the next
    generation (0 = the paper's literal generational GA). ``step`` (static): ``"fixed"``, the
    paper's mutation with the step ``mutation_scale`` of the range, or ``"self_adaptive"``, each
    individual carrying its own step (``adapt_step``), inherited from its first parent.
    """

    def __init__(
        self,
        population_size: int,
        solution: Solution,
        lower: jax.Array | np.ndarray | None = None,
        upper: jax.Array | np.ndarray | None = None,
        elitism: int = 1,
        step: str = "fixed",
        fitness_shaping_fn: Callable = identity_fitness_shaping_fn,
        metrics_fn: Callable = base_metrics_fn,
    ):
        if population_size < 2:
            raise ValueError(f"PaperGA population_size must be >= 2, got {population_size}")
        if not 0 <= elitism < population_size:
            raise ValueError(
                f"PaperGA elitism must be in [0, population_size - 1 = {population_size - 1}], "
                f"got {elitism}"
            )
        if step not in STEP_ADAPTATIONS:
            raise ValueError(f"PaperGA step must be one of {STEP_ADAPTATIONS}, got {step!r}")
        super().__init__(population_size, solution, fitness_shaping_fn, metrics_fn)
        self.elitism = int(elitism)
        self.step = step
        self._lower = lower
        self._upper = upper

    def _key(self):
        # What the jitted (static-``self``) ask/tell depend on; the bounds given to the
        # constructor only feed ``default_params``, so instances equal in this share compilations.
        return (
            type(self),
            self.population_size,
            self.num_dims,
            jax.tree.structure(self.solution),
            self.elitism,
            self.step,
            self.fitness_shaping_fn,
            self.metrics_fn,
        )

    def __hash__(self) -> int:
        return hash(self._key())

    def __eq__(self, other) -> bool:
        return isinstance(other, PaperGA) and self._key() == other._key()

    @property
    def _default_params(self) -> Params:
        shape = (self.num_dims,)
        lower = jnp.zeros(shape) if self._lower is None else jnp.asarray(self._lower, jnp.float32)
        upper = jnp.ones(shape) if self._upper is None else jnp.asarray(self._upper, jnp.float32)
        return Params(lower=lower, upper=upper)

    def sample_population(self, key: jax.Array, params: Params) -> Population:
        """Algorithm 5.1 line 1: a population uniform in the bounds of ``params``."""
        pop = uniform_population(key, params.lower, params.upper, self.population_size)
        return jax.vmap(self._unravel_solution)(pop)

    def _init(self, key: jax.Array, params: Params) -> State:
        return State(
            population=jnp.full((self.population_size, self.num_dims), jnp.nan),
            fitness=jnp.full((self.population_size,), jnp.inf),
            step=jnp.full((self.population_size,), params.mutation_scale, jnp.float32),
            best_solution=jnp.full((self.num_dims,), jnp.nan),
            best_fitness=jnp.inf,
            generation_counter=0,
        )

    def _ask(self, key: jax.Array, state: State, params: Params) -> tuple[Population, State]:
        n = self.population_size
        key_1, key_2, key_x, key_m, key_s = jax.random.split(key, 5)
        idx_1 = rank_selection(key_1, state.fitness, n, params.selection_pressure)
        idx_2 = rank_selection(key_2, state.fitness, n, params.selection_pressure)
        children = jax.vmap(crossover, in_axes=(0, 0, 0, None))(
            jax.random.split(key_x, n),
            state.population[idx_1],
            state.population[idx_2],
            params.crossover_rate,
        )
        if self.step == "self_adaptive":
            step = jax.vmap(adapt_step, in_axes=(0, 0, None, None, None))(
                jax.random.split(key_s, n),
                state.step[idx_1],
                params.step_learning_rate,
                params.step_min,
                params.step_max,
            )
        else:
            step = jnp.full((n,), params.mutation_scale, jnp.float32)
        children = jax.vmap(mutation, in_axes=(0, 0, None, None, None, 0))(
            jax.random.split(key_m, n),
            children,
            params.lower,
            params.upper,
            params.mutation_rate,
            step,
        )
        if self.elitism:
            fit = jnp.where(jnp.isnan(state.fitness), jnp.inf, state.fitness)
            elite = jnp.argsort(fit)[: self.elitism]
            children = children.at[: self.elitism].set(state.population[elite])
            step = step.at[: self.elitism].set(state.step[elite])
        return children, state.replace(step=step)

    def _tell(
        self,
        key: jax.Array,
        population: Population,
        fitness: Fitness,
        state: State,
        params: Params,
    ) -> State:
        fitness = jnp.where(jnp.isnan(fitness), jnp.inf, fitness)
        return state.replace(population=population, fitness=fitness)
