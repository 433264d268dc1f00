"""Wingbeat frequency in the simulation state: Theta advances at the commanded frequency, which
takes effect at the wingbeat boundary; the physics step does not change."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird import sim
from mjx_bird.cosine.frequency import constant_frequency, with_frequency
from tests.conftest import hold_controller

N = 700


@pytest.fixture(scope="module")
def hold(bird):
    q0 = jnp.asarray(np.zeros(15), jnp.float32)

    def run(state, controller):
        return sim.rollout(bird, state, controller, q0, N, aero_on=False)[2]

    fn = jax.jit(run, static_argnums=1)
    return lambda state, controller: jax.tree.map(np.asarray, fn(state, controller))


def test_default_frequency_is_the_base_frequency_bit_for_bit(bird, hold):
    """A state carries f = Physics.flap_frequency_hz, and Theta advances exactly as a state
    without a frequency (the constant increment 2 pi f0 h): the same bits."""
    s = sim.init(bird)
    assert float(s.freq) == float(s.freq_cmd) == bird.physics.flap_frequency_hz
    a = hold(s, hold_controller)
    b = hold(s.replace(freq=None, freq_cmd=None), hold_controller)
    np.testing.assert_array_equal(a["theta"], b["theta"])
    np.testing.assert_array_equal(a["qpos"], b["qpos"])
    # one degree per step at the default 1.5 Hz and 1 step per degree: 360 steps a wingbeat
    # (360 float32 increments of 1 deg from 0 end within ulps of 2 pi: on it or one step later)
    assert np.flatnonzero(np.diff(a["theta"]) < 0)[0] + 1 in (360, 361)


def test_theta_follows_a_frequency_command_from_the_next_wingbeat(bird, hold):
    """1.5 Hz, then 2.0 Hz commanded from step 10 on (t = 10 h, Theta = 10 deg).

    By hand, h = 1 / (360 x 1.5) s: the first wingbeat is still flown at 1.5 Hz, 1 deg per step,
    and ends when Theta wraps at state b = 360 (t = 0.6667 s; float32 sums of 1 deg may reach
    2 pi one step later, b = 361); from state b on Theta advances 2.0 / 1.5 = 4/3 deg per step,
    so the second wingbeat takes 360 / (4/3) = 270 steps = 0.5 s = 1 / 2.0 Hz (state 630,
    t = 1.1667 s). The recorded f is 1.5 Hz before state b and 2.0 Hz from b on.
    """
    h = bird.dt
    assert h == pytest.approx(1.0 / 540.0)

    def command(b, s):
        return jnp.where(s.data.time >= 9.5 * h, 2.0, 1.5)

    rec = hold(sim.init(bird), with_frequency(hold_controller, command))
    step = np.mod(np.diff(rec["theta"].astype(np.float64)), 2 * math.pi)
    wraps = np.flatnonzero(np.diff(rec["theta"]) < 0) + 1
    b = wraps[0]
    assert b in (360, 361)
    np.testing.assert_allclose(np.degrees(step[:b]), 1.0, atol=2e-4)
    np.testing.assert_allclose(np.degrees(step[b:]), 4.0 / 3.0, atol=2e-4)
    assert wraps[1] - b in (270, 271)  # 270 float32 increments of 4/3 deg: 2 pi within ulps
    np.testing.assert_allclose(rec["time"][wraps[1]] - rec["time"][b], 0.5, atol=1.01 * h)
    np.testing.assert_allclose(rec["time"][wraps[1]], 1.1667, atol=2.01 * h)
    assert np.all(rec["freq"][:b] == 1.5) and np.all(rec["freq"][b:] == 2.0)
    # the physics step is the one f0 = 1.5 Hz set
    np.testing.assert_allclose(np.diff(rec["time"]), h, rtol=1e-4)


def test_a_command_between_boundaries_waits_and_the_rates_follow_f(bird):
    s = sim.init(bird, theta=1.0)
    th, f, pending = sim.wingbeat_advance(bird, s, 3.0)
    assert float(f) == 1.5 and float(pending) == 3.0  # mid-wingbeat: not yet
    assert float(th) == pytest.approx(1.0 + 2 * math.pi / 360, rel=1e-6)
    s2 = sim.init(bird, theta=2 * math.pi - 1e-3)
    th, f, _ = sim.wingbeat_advance(bird, s2, 3.0)
    assert float(th) < 0.02 and float(f) == 3.0  # wrapped: the next step flies at 3 Hz
    # the wrapper scales the generator's rates dq/dTheta 2 pi f0 by f / f0
    q = jnp.ones(15)

    def ctrl(b, st, cs):
        return (q, q), cs

    (_, rate, f_cmd), _ = with_frequency(ctrl, constant_frequency(2.0))(
        bird, s.replace(freq=jnp.asarray(3.0)), None
    )
    np.testing.assert_allclose(rate, 2.0) and np.testing.assert_allclose(f_cmd, 2.0)
    with pytest.raises(ValueError, match="frequency"):
        sim.init(bird, frequency=float("nan"))
