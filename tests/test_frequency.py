"""Wingbeat frequency in the simulation state: Theta advances at the commanded frequency, which
takes effect at the wingbeat boundary; the physics step does not change."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine.frequency import constant_frequency, with_frequency
from mjx_bird.physics import sim

N = 700


@pytest.fixture(scope="module")
def hold(bird):
    q0 = jnp.asarray(np.zeros(15), jnp.float32)

    def run(state, controller):
        return sim.rollout(bird, state, controller, q0, N, aero_on=False)[2]

    fn = jax.jit(run, static_argnums=1)
    return lambda state, controller: jax.tree.map(np.asarray, fn(state, controller))


def test_default_frequency_is_the_base_frequency_bit_for_bit(bird, hold, helpers):
    """A state carries f = Physics.flap_frequency_hz, and Theta advances exactly as a state
    without a frequency (the constant increment 2 pi f0 h): the same bits."""
    hold_controller = helpers.hold_controller
    s = sim.init(bird)
    assert float(s.freq) == float(s.freq_cmd) == bird.physics.flap_frequency_hz
    a = hold(s, hold_controller)
    b = hold(s.replace(freq=None, freq_cmd=None), hold_controller)
    np.testing.assert_array_equal(a["theta"], b["theta"])
    np.testing.assert_array_equal(a["qpos"], b["qpos"])
    # one degree per step at the default 1.5 Hz and 1 step per degree: 360 steps a wingbeat
    # (360 float32 increments of 1 deg from 0 end within ulps of 2 pi: on it or one step later)
    assert np.flatnonzero(np.diff(a["theta"]) < 0)[0] + 1 in (360, 361)


def test_theta_follows_a_frequency_command_from_the_next_wingbeat(bird, hold, helpers):
    """1.5 Hz, then 2.0 Hz commanded from step 10 on (t = 10 h, Theta = 10 deg).

    By hand, h = 1 / (360 x 1.5) s: the first wingbeat is still flown at 1.5 Hz, 1 deg per step,
    and ends when Theta wraps at state b = 360 (t = 0.6667 s; float32 sums of 1 deg may reach
    2 pi one step later, b = 361); from state b on Theta advances 2.0 / 1.5 = 4/3 deg per step,
    so the second wingbeat takes 360 / (4/3) = 270 steps = 0.5 s = 1 / 2.0 Hz (state 630,
    t = 1.1667 s). The recorded f is 1.5 Hz before state b and 2.0 Hz from b on.
    """
    hold_controller = helpers.hold_controller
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


def test_frequency_command_by_hand(bird):
    """f' = clip(f + clip(k_f (D - clip(D, delta_min, delta_max)), +-f_step), f_min, f_max)."""
    from mjx_bird.cosine import guidance as G

    g = G.GuidanceGains(k_f=1.0, delta_min=0.15, delta_max=0.8, f_step=0.1, f_min=1.2, f_max=2.0)
    gs = G.init_guidance()

    def cmd(f, demand, gains=g):
        s = sim.init(bird, frequency=f)
        return float(G.frequency_command(bird, s, gs.replace(demand=jnp.asarray(demand)), gains))

    assert cmd(1.5, 0.3) == 1.5  # Delta inside its range: f unchanged
    assert cmd(1.5, 0.85) == pytest.approx(1.55)  # 0.05 above the ceiling: +0.05 Hz
    assert cmd(1.5, 0.10) == pytest.approx(1.45)  # 0.05 below the floor: -0.05 Hz
    assert cmd(1.5, 3.0) == pytest.approx(1.6)  # rate limit f_step
    assert cmd(1.95, 3.0) == pytest.approx(2.0) and cmd(1.25, -3.0) == pytest.approx(1.2)
    # k_f = 0: the state's frequency, even outside [f_min, f_max]
    assert cmd(3.0, 3.0, g.replace(k_f=0.0)) == 3.0
    assert not G.varies_frequency(G.GuidanceGains()) and G.varies_frequency(g)
    # the wrapper keeps the guidance's air probe
    ctrl = G.controller(G.hold_reference(10.0), G.GuidanceGains())
    assert with_frequency(ctrl, constant_frequency(2.0)).senses_air


def _float32(gains):
    """Gains as float32 arrays: one traced signature, one compiled rollout for every test."""
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), gains)


@pytest.fixture(scope="module")
def guided(bird, helpers):
    """A flapping flight from 6 m/s under the guidance with traced gains and its frequency law
    on, 800 steps."""
    from mjx_bird.cosine import guidance as G

    ref = G.hold_reference(bird.morph.perch_height)

    def run(state, gains):
        ctrl = G.controller(ref, gains, vary_frequency=True)
        return sim.rollout(bird, state, ctrl, (G.init_guidance(0.4), jnp.zeros(())), 800)[2]

    fn = jax.jit(run)
    s0 = helpers.forward_velocity_state(bird)
    return lambda gains: jax.tree.map(np.asarray, fn(s0, gains)), s0


def test_the_guidance_changes_f_only_at_wingbeat_boundaries_within_its_range(bird, guided):
    """A floor of Delta above any demand (delta_min = 0.9): the law lowers f by f_step = 0.1 Hz
    at every wingbeat boundary, 1.5 -> 1.4 -> 1.3 Hz, and never below f_min = 1.3 Hz; in between
    Theta advances 2 pi f h per step (by hand: 1.4 / 1.5 deg at 1.4 Hz)."""
    from mjx_bird.cosine import guidance as G

    run, _ = guided
    g = G.GuidanceGains(k_f=5.0, delta_min=0.9, delta_max=1.0, f_min=1.3, f_step=0.1)
    rec = run(_float32(g))
    f, th = rec["freq"], rec["theta"].astype(np.float64)
    wraps = np.flatnonzero(np.diff(rec["theta"]) < 0) + 1
    changes = np.flatnonzero(np.diff(f) != 0) + 1
    np.testing.assert_array_equal(changes, wraps[: len(changes)])  # only at boundaries
    assert len(changes) >= 2
    np.testing.assert_allclose(
        f[changes], [1.4, 1.3][: len(changes)] + [1.3] * (len(changes) - 2), atol=1e-6
    )
    assert f.min() >= 1.3 - 1e-6 and f.max() <= 1.5
    step = np.mod(np.diff(th), 2 * math.pi)
    np.testing.assert_allclose(step, 2 * math.pi * f[:-1] * bird.dt, rtol=2e-4)
    b = wraps[0]  # N steps after the first boundary: Theta_b + 2 pi 1.4 h N (mod 2 pi)
    n = wraps[1] - b - 1
    np.testing.assert_allclose(
        th[b + n], np.mod(th[b] + 2 * math.pi * 1.4 * bird.dt * n, 2 * math.pi), atol=2e-5
    )


def test_gains_that_keep_f_fly_the_fixed_frequency_flight_bit_for_bit(bird, guided):
    """Traced gains with k_f = 0 command f = f0 every step: the same bits as the controller that
    commands no frequency (``vary_frequency=False``, what default and traced gains get)."""
    from mjx_bird.cosine import guidance as G

    run, s0 = guided
    gains = _float32(G.GuidanceGains())
    a = run(gains)
    assert np.all(a["freq"] == 1.5)
    ref = G.hold_reference(bird.morph.perch_height)

    def fixed(s, g):
        ctrl = G.controller(ref, g, vary_frequency=False)
        return sim.rollout(bird, s, ctrl, (G.init_guidance(0.4), jnp.zeros(())), 800)[2]

    b = jax.tree.map(np.asarray, jax.jit(fixed)(s0, gains))
    assert "freq" not in b
    for k in ("theta", "qpos", "qvel", "ctrl", "q_d"):
        np.testing.assert_array_equal(a[k], b[k])
