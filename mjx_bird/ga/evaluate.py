"""Fitness of wingbeat parameters (Algorithm 5.1 lines 3-4 and 13-14) and the cosine reference.

One *evaluation* is one individual's fitness: the vehicle advanced from the current state under
the individual's u_up/u_down (Eqs. 4-5, ``cosine.generator.joint_targets``) and the squared error
of the mass centre it reaches against the desired positions (m^2, the mean over x, y, z: the
paper's "MSE"). A run that diverged (NaN, |qvel| limit, ground) scores +inf.

The horizon. Algorithm 5.1 scores the position after one degree (``horizon_degrees=1``). With one
physics step per degree that position depends on the genes only at O(dt^3) (the aerodynamics of a
step come from the state it starts from, and the internal joint torques cannot move the mass
centre), so 16 random individuals end within 1.5e-6 m of each other: the literal fitness cannot
tell genes apart. ``horizon_degrees`` H > 1 holds the genes for H degrees (a receding horizon:
the search commits only the first degree and plans again from there) and scores the positions
reached after each of them against ``desired`` (H, 3) with ``weights`` (H,): all ones scores the
error summed over the horizon (``score="sum"``), a one-hot the error at its end (``score="end"``).
Summing sees the velocity the genes give as well as the position, which is what keeps a receding
horizon from drifting.

Counting: an evaluation is one individual scored once (``count``, the paper's unit); it simulates
H degrees (``degrees``), which is what it costs.

Pure functions; ``evaluate_population`` is the one vmap over the population. The caller jits.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from mjx_bird.cosine.generator import CosineParams, cosine_controller, joint_targets
from mjx_bird.ga.algorithm import genes_to_amplitudes
from mjx_bird.physics import pytree, sim

#: How a horizon is scored: the mean error over its degrees, or the error at its end.
SCORES = ("sum", "end")


def gene_controller(bird, state: sim.State, genes: jax.Array):
    """``sim.rollout`` controller holding the genes (rad): Eqs. (4)-(5) at the state's Theta."""
    u_up, u_down = genes_to_amplitudes(genes)
    return joint_targets(bird, state.theta, u_up, u_down), genes


def advance(bird, state: sim.State, genes: jax.Array, n_degrees: int = 1) -> sim.State:
    """The vehicle after n_degrees (static) degrees of wingbeat under the genes."""
    n = n_degrees * bird.physics.steps_per_degree
    state, _, _ = sim.rollout(bird, state, gene_controller, genes, n, record=False)
    return state


def position_error(com: jax.Array, desired: jax.Array, fail: jax.Array | None = None) -> jax.Array:
    """Mean squared error (m^2) over x, y, z between a reached and a desired position.

    NaN, or a failed run (``fail`` != sim.OK), gives +inf: evosax minimises and must never pick
    a diverged individual.
    """
    err = jnp.mean(jnp.square(com - desired), axis=-1)
    bad = jnp.isnan(err)
    if fail is not None:
        bad = bad | (fail != sim.OK)
    return jnp.where(bad, jnp.inf, err)


def horizon_weights(horizon_degrees: int, score: str, valid: int | jax.Array) -> jax.Array:
    """Weights (H,) of a horizon of which the first ``valid`` degrees have a desired position:
    ones on them (``sum``) or a one-hot on the last of them (``end``)."""
    if score not in SCORES:
        raise ValueError(f"score must be one of {', '.join(SCORES)}, got {score!r}")
    i = jnp.arange(horizon_degrees)
    if score == "sum":
        return (i < valid).astype(jnp.float32)
    return (i == jnp.minimum(valid, horizon_degrees) - 1).astype(jnp.float32)


@pytree.dataclass
class Evaluation:
    """Result of evaluating individuals (leading axis = population after ``evaluate_population``).

    fitness: m^2, the weighted mean of the per-degree errors; com: (H, 3) m, the mass centre after
    each degree of the horizon; count: evaluations done (1 per individual); degrees: degrees
    simulated for them (H per individual).
    """

    fitness: jax.Array
    com: jax.Array
    count: jax.Array
    degrees: jax.Array


def evaluate_individual(
    bird,
    state: sim.State,
    genes: jax.Array,
    desired: jax.Array,
    weights: jax.Array | None = None,
    switch: jax.Array | None = None,
    terminal: float = 0.0,
) -> Evaluation:
    """Algorithm 5.1 lines 3-4: fitness of one individual (genes, rad) from ``state``.

    ``desired`` (H, 3) m: the desired mass centre after each of the H (static) degrees the genes
    are held for, or (3,) for one degree; ``weights`` (H,): each degree's weight in the fitness
    (default: the end only, Algorithm 5.1 for H = 1). ``switch`` (traced int): a plan of two
    sets (``SearchConfig.plan``): ``genes`` is both sets end to end, the first flown for the
    horizon's first ``switch`` physics steps (to the wingbeat boundary), the second after.
    ``terminal`` (static): weight of ``terminal_error``, added to the fitness.
    """
    desired = jnp.atleast_2d(desired)
    h, spd = desired.shape[0], bird.physics.steps_per_degree
    if weights is None:
        weights = horizon_weights(h, "end", h)

    if switch is None:

        def body(s, _):
            (q_d, qd_dot), _ = gene_controller(bird, s, genes)
            s1, info = sim.step(bird, s, q_d, qd_dot)
            return s1, info["com"]  # the mass centre of the state the step started from

        last, com_start = jax.lax.scan(body, state, None, length=h * spd)
    else:
        n = genes.shape[-1] // 2

        def body(carry, _):
            s, k = carry
            g = jnp.where(k < switch, genes[:n], genes[n:])
            (q_d, qd_dot), _ = gene_controller(bird, s, g)
            s1, info = sim.step(bird, s, q_d, qd_dot)
            return (s1, k + 1), info["com"]

        (last, _), com_start = jax.lax.scan(
            body, (state, jnp.zeros((), jnp.int32)), None, length=h * spd
        )
    # After degree j (1..H): the state at the start of step j * spd, the last one computed anew.
    com = jnp.concatenate([com_start[spd::spd], sim.mass_centre_of(bird, last.data)[None]])
    err = jnp.where(weights > 0, position_error(com, desired), 0.0)
    fitness = jnp.sum(weights * err) / jnp.sum(weights)
    if terminal:
        fitness = fitness + terminal * terminal_error(com, desired, weights)
    fitness = jnp.where((last.fail != sim.OK) | jnp.isnan(fitness), jnp.inf, fitness)
    one = jnp.ones((), jnp.int32)
    return Evaluation(fitness, com, one, one * h)


def terminal_error(com: jax.Array, desired: jax.Array, weights: jax.Array) -> jax.Array:
    """The velocity the horizon ends with, as a position error (m^2): the difference of the
    last two scored degrees' positions against the desired positions' (m per degree), times
    the horizon's H degrees (the drift it would make over one more horizon), squared and
    averaged over x, y, z. Positions only, reached and desired: the search still sees only the
    desired positions. Zero for a horizon of one scored degree."""
    h = com.shape[0]
    last = h - 1 - jnp.argmax((weights > 0)[::-1])
    prev = jnp.maximum(last - 1, 0)
    drift = (com[last] - com[prev]) - (desired[last] - desired[prev])
    return jnp.mean(jnp.square(drift * h))


def evaluate_population(
    bird,
    state: sim.State,
    population: jax.Array,
    desired: jax.Array,
    weights=None,
    switch=None,
    terminal: float = 0.0,
) -> Evaluation:
    """Lines 12-15: ``evaluate_individual`` vmapped over a (P, genome) population, one MJX
    batch."""
    one = partial(evaluate_individual, terminal=terminal)
    return jax.vmap(one, in_axes=(None, None, 0, None, None, None))(
        bird, state, population, desired, weights, switch
    )


def commit(bird, state: sim.State, genes: jax.Array):
    """One degree flown under the chosen genes by a single-vehicle rollout that records every
    step (``sim.rollout``): what a search commits, and the record of it.

    Returns (state after the degree, records of its ``steps_per_degree`` steps).
    """
    n = bird.physics.steps_per_degree
    final, _, recs = sim.rollout(bird, state, gene_controller, genes, n, record=True)
    return final, recs


@pytree.dataclass
class Reference:
    """The cosine generator's flight, degree by degree (the desired positions of Sec. 5.3.1).

    positions (n, 3) m: mass centre after each degree; times (n,) s: simulation time then;
    final: the vehicle after the last degree; evaluations: counted, 1 per degree.
    """

    positions: jax.Array
    times: jax.Array
    final: sim.State
    evaluations: jax.Array


def cosine_reference(bird, state: sim.State, params: CosineParams, n_degrees: int) -> Reference:
    """Fly ``n_degrees`` (static) degrees under the cosine generator from ``state``.

    Each degree is one evaluation of the cosine method (Eqs. 2-5 then the dynamics), counted by
    the loop that runs it: 360 per wingbeat, the paper's figure.
    """
    spd = bird.physics.steps_per_degree

    def body(carry, _):
        s, count = carry
        s, _, _ = sim.rollout(bird, s, cosine_controller, params, spd, record=False)
        com = sim.mass_centre_of(bird, s.data)
        return (s, count + 1), (com, s.data.time)

    (final, count), (pos, times) = jax.lax.scan(
        body, (state, jnp.zeros((), jnp.int32)), None, length=n_degrees
    )
    return Reference(pos, times, final, count)
