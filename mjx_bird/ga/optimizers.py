"""The optimisers of the search by name: construction, default parameters, decoding to genes.

``paper_ga`` searches in radians inside the joint limits; every evosax algorithm searches the
unit box, mapped to the joint limits (``decode``), with a first step suited to it.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import optax
from evosax.algorithms import algorithms as EVOSAX_ALGORITHMS
from evosax.algorithms.population_based.base import PopulationBasedAlgorithm

from mjx_bird.ga.algorithm import PaperGA, check_params
from mjx_bird.ga.algorithm import gene_bounds as _gene_bounds
from mjx_bird.ga.config import SV_POPULATIONS, SearchConfig

# Unit-box settings for the evosax optimisers (their own defaults assume a scale of ~1).
SIMPLE_GA_STD = 0.1  # Gaussian mutation std in the unit box: 0.1 of each joint's range
CMA_ES_STD_INIT = 0.25  # initial step in the unit box, the mean starting at its centre
POPULATION_STD_INIT = 0.1  # first mutation std of the self-adapting GAs (SAMR, GESMR, MR15, LGA)


def gene_bounds(config: SearchConfig, bird) -> tuple[jax.Array, jax.Array]:
    """(lower, upper) rad of one set of the config's genes: their joints' limits."""
    return _gene_bounds(bird, config.genes)


def genome_bounds(config: SearchConfig, bird) -> tuple[jax.Array, jax.Array]:
    """(lower, upper) rad of everything the optimiser searches: ``gene_bounds`` for each set
    of the plan."""
    lo, hi = gene_bounds(config, bird)
    return jnp.tile(lo, config.plan_sets), jnp.tile(hi, config.plan_sets)


def make_optimizer(config: SearchConfig, bounds: tuple | None = None):
    """The algorithm named by ``config.optimizer`` (``config.genome_size`` genes, P individuals).

    ``bounds`` (lower, upper) only feed ``PaperGA.default_params``.
    """
    n, sol, algo = config.population_size, jnp.zeros(config.genome_size), config.algorithm
    if algo == "paper_ga":
        lo, hi = (None, None) if bounds is None else bounds
        return PaperGA(n, sol, lower=lo, upper=hi, elitism=config.elitism, step=config.step)
    cls = EVOSAX_ALGORITHMS[algo]
    if algo == "SimpleGA":
        return cls(n, sol, std_schedule=optax.constant_schedule(SIMPLE_GA_STD))
    if algo == "RandomSearch":
        return cls(n, sol, sampling_fn=lambda key: jax.random.uniform(key, sol.shape))
    if algo.startswith("SV_"):
        return cls(n // SV_POPULATIONS, SV_POPULATIONS, sol)
    return cls(n, sol)


def population_based(config: SearchConfig) -> bool:
    """Whether the optimiser carries an evaluated population (``paper_ga``, the GAs, DE, PSO)."""
    if config.algorithm == "paper_ga":
        return True
    return isinstance(make_optimizer(config), PopulationBasedAlgorithm)


def optimizer_params(config: SearchConfig, bird, **overrides):
    """The optimiser's default Params (for ``paper_ga`` with the joint-limit bounds; for the
    evosax ones a first step suited to the unit box), with ``overrides`` (fields of that
    optimiser's Params, e.g. ``crossover_rate``) replaced.

    Raises ValueError for an unknown field or a rate outside [0, 1].
    """
    config.validate()
    if config.plan_sets > 1 and not population_based(config):
        raise ValueError(
            f"plan {config.plan} needs a population-based optimizer (paper_ga, the GAs, DE, "
            f"PSO), got {config.optimizer}"
        )
    if config.polish and config.polish_mode == "lamarckian" and not population_based(config):
        raise ValueError(
            f"polish mode lamarckian writes into a population: it needs a population-based "
            f"optimizer (paper_ga, the GAs, DE, PSO), got {config.optimizer}; use baldwinian"
        )
    lo, hi = genome_bounds(config, bird)
    algo = make_optimizer(config, (np.asarray(lo), np.asarray(hi)))
    params = algo.default_params
    if config.algorithm == "paper_ga" and config.genome_size != 18:
        params = params.replace(step_learning_rate=1.0 / np.sqrt(config.genome_size))
    if config.algorithm != "paper_ga" and hasattr(params, "std_init"):
        std = POPULATION_STD_INIT if population_based(config) else CMA_ES_STD_INIT
        params = params.replace(std_init=jnp.asarray(std))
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
    if config.algorithm == "paper_ga":
        check_params(params)
    return params


def decode(config: SearchConfig, bird, solutions: jax.Array) -> jax.Array:
    """Optimiser solutions -> genes (rad) inside the joint limits (every set of the plan).

    ``paper_ga`` already works in radians within the limits (a clip guards only rounding);
    the evosax optimisers work in the unit box, clipped to it, then scaled to the limits.
    """
    lo, hi = genome_bounds(config, bird)
    if config.algorithm == "paper_ga":
        return jnp.clip(solutions, lo, hi)
    return jnp.clip(lo + jnp.clip(solutions, 0.0, 1.0) * (hi - lo), lo, hi)


def encode(config: SearchConfig, bird, genes: jax.Array) -> jax.Array:
    """Genes (rad, inside the limits) -> the optimiser's solutions: ``decode``'s inverse."""
    if config.algorithm == "paper_ga":
        return genes
    lo, hi = genome_bounds(config, bird)
    return (genes - lo) / (hi - lo)


def initial_solutions(config: SearchConfig, algo, key, params):
    if config.algorithm == "paper_ga":
        return algo.sample_population(key, params)
    return jax.random.uniform(key, (config.population_size, config.genome_size))
