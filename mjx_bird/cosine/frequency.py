"""Wingbeat frequency as a control: wrap a controller so that it commands f (Hz) as well.

The physics step h stays the one ``Physics.flap_frequency_hz`` (f0) sets; the wingbeat angle
advances at 2 pi f per second with f carried in ``sim.State.freq`` and a commanded f taking effect
at the next wingbeat boundary (``sim.wingbeat_advance``). The cosine generator computes its target
rates dq_d/dt = (dq_d/dTheta) 2 pi f0; at another f they are scaled by f / f0 (``rate_scale``).
"""

from __future__ import annotations

import jax.numpy as jnp


def rate_scale(bird, state):
    """f / f0 of the state's wingbeat: exactly 1 at f = f0 (the generator's rates unchanged, bit
    for bit)."""
    f0 = bird.physics.flap_frequency_hz
    return jnp.where(state.freq == f0, 1.0, state.freq * (1.0 / f0))


def with_frequency(controller, frequency_fn):
    """A ``sim.rollout`` controller that flies ``controller`` and commands the wingbeat frequency
    ``frequency_fn(bird, state) -> f`` (Hz) for the next wingbeat. A controller that senses the
    air (``senses_air``) is still handed it."""
    senses_air = getattr(controller, "senses_air", False)

    def ctrl(bird, state, cstate, *air):
        (q_d, qd_dot), cstate = controller(bird, state, cstate, *air)
        return (q_d, qd_dot * rate_scale(bird, state), frequency_fn(bird, state)), cstate

    ctrl.senses_air = senses_air
    return ctrl


def constant_frequency(frequency_hz):
    """``frequency_fn`` of a constant command f (Hz; a traced array for a batch)."""

    def fn(bird, state):
        return jnp.asarray(frequency_hz, state.freq.dtype)

    return fn
