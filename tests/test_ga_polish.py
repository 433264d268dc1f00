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
from mjx_bird.ga import optimizers, search
from mjx_bird.ga import polish as M
from mjx_bird.runtime.executables import compiled

P, G, H = 8, 3, 12
#: Degrees of the reference: the two searched degrees' horizons score every degree.
N_DEG = 2 + H
DELTA = 0.3
HORIZON = search.SearchConfig(P, G, horizon_degrees=H, tolerance=0.0)


@pytest.fixture(scope="module")
def start(bird, helpers):
    """7 m/s forward, the GA module's start (its programs' shapes); ``bird``: conftest's."""
    return helpers.forward_velocity_state(bird, 7.0)


@pytest.fixture(scope="module")
def reference(bird, start):
    exe, _ = compiled(search.reference, {"n_degrees": N_DEG}, bird, start, CosineParams.make(DELTA))
    return exe(bird, start, CosineParams.make(DELTA))


def _adam_reference(grad_of, g, lo, hi, steps, rate, b1=0.9, b2=0.999, eps=1e-8):
    """Adam (Kingma and Ba's bias-corrected moments, optax's defaults) in NumPy float64, each
    iterate clipped to [lo, hi], a non-finite gradient component taken as 0: the iterates."""
    mu, nu, out = np.zeros_like(g), np.zeros_like(g), [g]
    for t in range(1, steps + 1):
        d = grad_of(g)
        d = np.where(np.isfinite(d), d, 0.0)
        mu, nu = b1 * mu + (1 - b1) * d, b2 * nu + (1 - b2) * d * d
        g = np.clip(g - rate * (mu / (1 - b1**t)) / (np.sqrt(nu / (1 - b2**t)) + eps), lo, hi)
        out.append(g)
    return out


def test_descend_is_clipped_adam_and_returns_the_best_seen():
    """By hand, no MJX: on a weighted quadratic whose minimum lies partly outside the limits,
    plus sqrt|g_0| (its gradient NaN at g_0 = 0), ``descend`` takes the iterates of Adam with
    clipping (a NumPy reference in float64: iterates within 1e-5, values, whose slope is up
    to ~10 here, within 1e-4), holds the NaN component, and returns
    the lowest of the start (its given value) and every iterate. Given a value no step can
    beat, the start comes back unchanged."""
    w = np.array([1.0, 4.0, 0.5, 2.0])
    target = np.array([0.3, -2.0, 0.8, 1.5])
    lo, hi = -np.ones(4), np.ones(4)

    def f(g):
        return jnp.sum(w * (g - target) ** 2) + jnp.sqrt(jnp.abs(g[0]))

    def f_np(g):
        return float(np.sum(w * (g - target) ** 2) + np.sqrt(abs(g[0])))

    def grad_np(g):
        d = 2 * w * (g - target)
        d[0] = np.nan if g[0] == 0 else d[0] + 0.5 * np.sign(g[0]) / np.sqrt(abs(g[0]))
        return d

    g0 = np.array([0.0, -0.8, -0.5, 0.0])
    steps, rate = 6, 0.1
    run = jax.jit(M.descend, static_argnums=(0, 5, 6))
    f0 = jnp.asarray(f_np(g0), jnp.float32)
    genes, value = run(f, jnp.asarray(g0, jnp.float32), f0, lo, hi, steps, rate)
    iterates = _adam_reference(grad_np, g0, lo, hi, steps, rate)
    values = [f_np(g) for g in iterates]
    k = int(np.argmin(values))
    assert k == steps and values[-1] < 0.6 * values[0]  # the case descends to its last step
    np.testing.assert_allclose(np.asarray(genes), iterates[k], rtol=0, atol=1e-5)
    np.testing.assert_allclose(float(value), values[k], rtol=0, atol=1e-4)
    assert float(genes[0]) == 0.0 and float(genes[1]) == -1.0  # held; clipped at the limit
    same, zero = run(f, jnp.asarray(g0, jnp.float32), jnp.float32(0.0), lo, hi, steps, rate)
    np.testing.assert_array_equal(np.asarray(same), g0.astype(np.float32))
    assert float(zero) == 0.0
    # Wide limits and a rate that overshoots: the best seen is the third iterate, not the last.
    wide = 10 * hi
    genes, value = run(f, jnp.asarray(g0, jnp.float32), f0, -wide, wide, steps, 0.5)
    iterates = _adam_reference(grad_np, g0, -wide, wide, steps, 0.5)
    values = [f_np(g) for g in iterates]
    assert int(np.argmin(values)) == 3 and values[-1] > 5 * values[3]
    np.testing.assert_allclose(np.asarray(genes), iterates[3], rtol=0, atol=1e-5)
    np.testing.assert_allclose(float(value), values[3], rtol=0, atol=1e-4)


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
    """K = 2 gradient steps a degree on the degree's best: here the best of the population's
    evaluation alone (a tolerance every individual meets stops each degree after it, and the
    stop rule is a run-time input: the plain search below runs the GA module's horizon
    program). The steps, through the horizon's rollout, lower degree 0's best fitness below
    the plain search's (same seed, same population), and degree 1's further (lamarckian: its
    population holds degree 0's polished genes). They are
    counted per degree (``polish_steps``), in gradient steps and the degrees they flew forward
    (H per step and H for the last score), not in the evaluations, which are the plain
    search's. The committed genes stay in the limits and the vehicle within 2 mm of the
    reference; lamarckian: the last degree's polished genes are in the population."""
    stop = dict(tolerance=9.0, min_generations=0)
    config = dataclasses.replace(HORIZON, polish=2, **stop)
    desired = reference.positions
    res = search.run_search(bird, start, desired, config, seed=1, n_degrees=2)
    plain_config = dataclasses.replace(HORIZON, **stop)
    assert search.program_config(plain_config) == HORIZON
    plain = search.run_search(bird, start, desired, plain_config, seed=1, n_degrees=2)
    # measured: 0.92 and 0.56 of the plain search's (1.7e-8 and 2.4e-8 m^2; the fitness rounds
    # to ~1e-10 m^2 here); degree 1 breeds from degree 0's polished genes
    ratio = res.fitness[:2] / plain.fitness[:2]
    assert ratio[0] < 0.97 and ratio[1] < 0.8, (res.fitness[:2], plain.fitness[:2])
    np.testing.assert_array_equal(res.polish_steps[:2], 2)
    assert res.gradient_steps == 4 and res.polish_degrees == H * (4 + 2)
    np.testing.assert_array_equal(res.evaluations[:2], plain.evaluations[:2])
    assert res.ga_evaluations == plain.ga_evaluations == P * 2
    assert res.simulated_degrees == plain.simulated_degrees == P * H * 2 + 2
    lo, hi = optimizers.gene_bounds(config, bird)
    assert np.all(res.genes[:2] >= np.asarray(lo)) and np.all(res.genes[:2] <= np.asarray(hi))
    assert np.abs(res.com[:2] - np.asarray(reference.positions)[:2]).max() < 2e-3
    pop = np.asarray(res.opt_state.population)
    assert np.any(np.all(pop == res.genes[1], axis=1))
