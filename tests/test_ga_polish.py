"""The memetic step of the GA (``ga.polish``, ``SearchConfig.polish``): gradient steps through
the horizon's rollout on a degree's best genes, and their counting in a search.

A module of its own: its programs (the reverse pass of the rollout) are released after it, as
every test module's are (conftest), so they do not add to the GA module's memory maps.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine.generator import CosineParams
from mjx_bird.ga import algorithm as A
from mjx_bird.ga import evaluate as E
from mjx_bird.ga import optimizers, search
from mjx_bird.ga import polish as M
from mjx_bird.physics import model, sim
from mjx_bird.runtime.executables import compiled

P, G, H, N_DEG = 8, 3, 12, 2
DELTA = 0.3
HORIZON = search.SearchConfig(P, G, horizon_degrees=H, tolerance=0.0)
_evaluate_individual = jax.jit(E.evaluate_individual)


@pytest.fixture(scope="module")
def bird():
    return model.build().bird


@pytest.fixture(scope="module")
def start(bird):
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    return sim.init(bird, qvel=qvel)


@pytest.fixture(scope="module")
def reference(bird, start):
    exe, _ = compiled(search.reference, {"n_degrees": N_DEG}, bird, start, CosineParams.make(DELTA))
    return exe(bird, start, CosineParams.make(DELTA))


POLISH = dataclasses.replace(HORIZON, polish=4, polish_rate=0.02)


def test_polish_descends_the_horizon_error_and_never_returns_worse(bird, start):
    """Four Adam steps from genes at 30 % of every range toward the positions genes at 60 %
    reach: the horizon error falls (the gradient through the rollout points downhill; bound:
    below 0.9 of the start's); the fitness returned is the returned genes' own (a fresh
    evaluation, to float32 rounding); they stay in the limits. Given a fitness no step can
    beat (0), the genes come back unchanged."""
    lo, hi = optimizers.genome_bounds(POLISH, bird)
    g0, target = lo + 0.3 * (hi - lo), lo + 0.6 * (hi - lo)
    ones = jnp.ones(H)
    desired = _evaluate_individual(bird, start, target, jnp.zeros((H, 3)), ones).com
    f0 = _evaluate_individual(bird, start, g0, desired, ones).fitness
    run = jax.jit(M.polish, static_argnums=1)
    genes, fit = run(bird, POLISH, start, g0, f0, desired, ones, None, lo, hi)
    assert float(fit) < 0.9 * float(f0), (float(fit), float(f0))
    assert np.all(np.asarray(genes) >= np.asarray(lo)) and np.all(np.asarray(genes) <= hi)
    again = _evaluate_individual(bird, start, genes, desired, ones).fitness
    np.testing.assert_allclose(float(again), float(fit), rtol=1e-3)
    same, zero = run(bird, POLISH, start, g0, jnp.zeros_like(f0), desired, ones, None, lo, hi)
    np.testing.assert_array_equal(np.asarray(same), np.asarray(g0))
    assert float(zero) == 0.0


def test_write_back_replaces_the_worst_member_and_counts_nan_as_worst():
    """By hand, no MJX: the member of the largest stored fitness (NaN the largest) takes the
    polished solution and its fitness; the others are untouched."""
    ga = A.PaperGA(4, jnp.zeros(3), -jnp.ones(3), jnp.ones(3))
    pop = jnp.arange(12.0).reshape(4, 3) / 12
    state = ga.init(
        jax.random.PRNGKey(0), pop, jnp.asarray([0.3, 0.9, 0.1, 0.5]), ga.default_params
    )
    new = M.write_back(state, jnp.full(3, -0.5), jnp.asarray(0.05))
    np.testing.assert_array_equal(new.population[1], -0.5)
    np.testing.assert_array_equal(np.asarray(new.population)[[0, 2, 3]], np.asarray(pop)[[0, 2, 3]])
    np.testing.assert_allclose(new.fitness, [0.3, 0.05, 0.1, 0.5])
    nan = state.replace(fitness=jnp.asarray([0.3, 0.9, jnp.nan, 0.5]))
    np.testing.assert_array_equal(
        M.write_back(nan, jnp.zeros(3), jnp.asarray(0.0)).population[2], 0
    )


def test_a_memetic_search_counts_its_gradient_steps_apart(bird, start, reference):
    """K = 2 gradient steps a degree: counted per degree (``polish_steps``), in gradient steps
    and the degrees they flew forward (H per step and H for the last score), not in the
    evaluations, which are the plain search's. The committed genes stay in the limits and the vehicle within 2 mm of the
    reference; lamarckian: the last degree's polished genes are in the population."""
    config = dataclasses.replace(HORIZON, polish=2)
    res = search.run_search(bird, start, reference.positions, config, seed=1, n_degrees=2)
    np.testing.assert_array_equal(res.polish_steps[:2], 2)
    assert res.gradient_steps == 4 and res.polish_degrees == H * (4 + 2)
    assert res.ga_evaluations == (P * G + P) * 2
    assert res.simulated_degrees == (P * G + P) * H * 2 + 2
    lo, hi = optimizers.gene_bounds(config, bird)
    assert np.all(res.genes[:2] >= np.asarray(lo)) and np.all(res.genes[:2] <= np.asarray(hi))
    assert np.abs(res.com[:2] - np.asarray(reference.positions)[:2]).max() < 2e-3
    pop = np.asarray(res.opt_state.population)
    assert np.any(np.all(pop == res.genes[1], axis=1))
