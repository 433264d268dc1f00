"""The memetic step of the search (``SearchConfig.polish``): gradient steps on a degree's best.

After a degree's generations, ``polish`` takes K Adam steps (optax) on the best individual's
genes, the gradient of its fitness (``evaluate.evaluate_individual``: the same horizon, desired
positions and weights) taken by ``jax.value_and_grad`` through the MJX rollout, the
aerodynamics, the PD law and the wingbeat generator. Each step's genes are clipped to the joint
limits. The best of the unpolished genes and the K + 1 polished ones (the last scored by one
more forward rollout) is what the degree commits: polishing never makes the committed genes'
fitness larger.

Two ways the polished genes go on (``POLISH_MODES``):

- ``lamarckian``: they are written back into the population (in place of its worst member),
  so the next generations breed from them;
- ``baldwinian``: the population keeps its own genes; only the commit and the degree's best
  fitness use the polished ones (the search learns nothing from the polish but its score).

Cost: every step is one forward rollout of H degrees and its reverse pass, and one more forward
rollout scores the last step's genes; the search counts the steps apart from the evaluations
(``degree.Counters.polish``, ``SearchResult.polish_steps``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_bird.ga.evaluate import evaluate_individual

#: What becomes of polished genes: written back into the population, or only scored.
POLISH_MODES = ("lamarckian", "baldwinian")


def polish(bird, config, state, genes, fitness, desired, weights, switch, lo, hi):
    """``config.polish`` Adam steps (rate ``config.polish_rate``, rad) on ``genes`` (the
    degree's best, fitness ``fitness`` m^2) from ``state``. Returns (genes, fitness) of the
    best seen, the unpolished ones included."""

    def f(g):
        ev = evaluate_individual(bird, state, g, desired, weights, switch, config.terminal)
        return ev.fitness

    return descend(f, genes, fitness, lo, hi, config.polish, config.polish_rate)


def descend(f, genes, fitness, lo, hi, steps: int, rate: float):
    """``steps`` Adam steps (optax, learning rate ``rate``) on ``f`` from ``genes`` (whose
    value is ``fitness``), each step's genes clipped to [lo, hi] and a non-finite gradient
    component taken as 0. Returns (genes, value) of the lowest value seen: ``genes`` itself,
    the genes of each step (scored by the gradient's forward pass) or the last step's (scored
    by one more call of ``f``)."""
    import optax  # here: the settings (``POLISH_MODES``) load without it

    value_and_grad = jax.value_and_grad(f)
    opt = optax.adam(rate)

    def keep(best, g, v):
        better = v < best[1]  # +inf or NaN is never better
        return jnp.where(better, g, best[0]), jnp.where(better, v, best[1]).astype(best[1].dtype)

    def body(carry, _):
        g, opt_state, best = carry
        v, grad = value_and_grad(g)
        best = keep(best, g, v)
        grad = jnp.where(jnp.isfinite(grad), grad, 0.0)
        update, opt_state = opt.update(grad, opt_state)
        return (jnp.clip(g + update, lo, hi), opt_state, best), None

    carry = (genes, opt.init(genes), (genes, fitness))
    (g, _, best), _ = jax.lax.scan(body, carry, None, length=steps)
    return keep(best, g, f(g))


def write_back(opt_state, solution, fitness):
    """A population-based optimiser's state with ``solution`` (its solution space) in place of
    the member of the largest stored fitness, which becomes ``fitness``."""
    i = jnp.argmax(jnp.where(jnp.isnan(opt_state.fitness), jnp.inf, opt_state.fitness))
    pop = opt_state.population.at[i].set(solution.astype(opt_state.population.dtype))
    fit = opt_state.fitness.at[i].set(fitness.astype(opt_state.fitness.dtype))
    return opt_state.replace(population=pop, fitness=fit)
