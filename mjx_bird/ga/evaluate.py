"""Fitness of wingbeat parameters (Algorithm 5.1 lines 3-4 and 13-14) and the cosine reference.

One *evaluation* is one individual's fitness: the vehicle advanced from the current state for one
degree of wingbeat (``steps_per_degree`` physics steps, joint targets from Eqs. 4-5 with the
individual's u_up/u_down, ``cosine.generator.joint_targets``), and the squared error of the mass
centre it reaches against the desired position (m^2, the mean over x, y, z: the paper's "MSE").
A run that diverged (NaN, |qvel| limit, ground) scores +inf.

``horizon_degrees`` > 1 holds the parameters for that many degrees and scores the position at the
end of the horizon (a receding-horizon variant, not in the paper); the state after the first
degree is what a search commits. The default 1 is Algorithm 5.1.

Pure functions; ``evaluate_population`` is the one vmap over the population. The caller jits.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from mjx_bird import sim
from mjx_bird.cosine.generator import CosineParams, cosine_targets, joint_targets
from mjx_bird.ga.algorithm import genes_to_amplitudes


def gene_controller(bird, state: sim.State, genes: jax.Array):
    """``sim.rollout`` controller holding the 18 genes (rad): Eqs. (4)-(5) at the state's Theta."""
    u_up, u_down = genes_to_amplitudes(genes)
    return joint_targets(bird, state.theta, u_up, u_down), genes


def cosine_controller(bird, state: sim.State, params: CosineParams):
    """``sim.rollout`` controller of the cosine generator, Eqs. (2)-(5)."""
    return cosine_targets(bird, state.theta, params), params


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


@struct.dataclass
class Evaluation:
    """Result of evaluating individuals (leading axis = population after ``evaluate_population``).

    fitness: m^2; state: the vehicle after the first degree (what a search commits); com: mass
    centre (m) at the end of the horizon, the position the fitness scores; count: evaluations
    done (1 per individual), what the search's counters add up.
    """

    fitness: jax.Array
    state: sim.State
    com: jax.Array
    count: jax.Array


def evaluate_individual(
    bird, state: sim.State, genes: jax.Array, desired: jax.Array, horizon_degrees: int = 1
) -> Evaluation:
    """Algorithm 5.1 lines 3-4: fitness of one individual (18 genes, rad) from ``state``.

    ``desired`` (3,) m is the desired mass-centre position at the end of the horizon.
    """
    if horizon_degrees == 1:
        first = last = advance(bird, state, genes, 1)
    else:
        # One rollout instance in a scan over the degrees (compiles once), keeping the first.
        def body(carry, i):
            s, first = carry
            s = advance(bird, s, genes, 1)
            first = jax.tree.map(lambda a, b: jnp.where(i == 0, a, b), s, first)
            return (s, first), None

        (last, first), _ = jax.lax.scan(body, (state, state), jnp.arange(horizon_degrees))
    com = sim.mass_centre_of(bird, last.data)
    return Evaluation(position_error(com, desired, last.fail), first, com, jnp.ones((), jnp.int32))


def evaluate_population(
    bird, state: sim.State, population: jax.Array, desired: jax.Array, horizon_degrees: int = 1
) -> Evaluation:
    """Lines 12-15: ``evaluate_individual`` vmapped over a (P, 18) population, one MJX batch."""
    return jax.vmap(evaluate_individual, in_axes=(None, None, 0, None, None))(
        bird, state, population, desired, horizon_degrees
    )


@struct.dataclass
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
