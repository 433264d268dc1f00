"""Wingbeat frequency as a control: wrap a controller so that it commands f (Hz) as well.

The physics step h stays the one ``Physics.flap_frequency_hz`` (f0) sets; the wingbeat angle
advances at 2 pi f per second with f carried in ``sim.State.freq`` and a commanded f taking effect
at the next wingbeat boundary (``sim.wingbeat_advance``). The cosine generator computes its target
rates dq_d/dt = (dq_d/dTheta) 2 pi f0; at another f they are scaled by f / f0 (``rate_scale``).
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp


def rate_scale(bird, state):
    """f / f0 of the state's wingbeat: exactly 1 at f = f0 (the generator's rates unchanged, bit
    for bit)."""
    f0 = bird.physics.flap_frequency_hz
    return jnp.where(state.freq == f0, 1.0, state.freq * (1.0 / f0))


@dataclasses.dataclass(frozen=True)
class WithFrequency:
    """A ``sim.rollout`` controller that flies ``controller`` and commands the wingbeat frequency
    ``frequency_fn(bird, state) -> f`` (Hz) for the next wingbeat. A controller that senses the
    air (``senses_air``) is still handed it."""

    controller: object
    frequency_fn: object

    @property
    def senses_air(self) -> bool:
        return getattr(self.controller, "senses_air", False)

    def __call__(self, bird, state, cstate, *air):
        (q_d, qd_dot), cstate = self.controller(bird, state, cstate, *air)
        return (q_d, qd_dot * rate_scale(bird, state), self.frequency_fn(bird, state)), cstate


def with_frequency(controller, frequency_fn) -> WithFrequency:
    """``WithFrequency``: ``controller`` commanding the frequency ``frequency_fn`` gives."""
    return WithFrequency(controller, frequency_fn)


@dataclasses.dataclass(frozen=True)
class ConstantFrequency:
    """``frequency_fn`` of a constant command f (Hz; a traced array for a batch)."""

    frequency_hz: object

    def __call__(self, bird, state):
        return jnp.asarray(self.frequency_hz, state.freq.dtype)


def constant_frequency(frequency_hz) -> ConstantFrequency:
    """``ConstantFrequency`` of ``frequency_hz``."""
    return ConstantFrequency(frequency_hz)
