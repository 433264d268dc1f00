"""Climb measurement (``mjx_bird.studies.climb``) on hand-made trajectories of known climb angle."""

import math

import numpy as np
import pytest

from mjx_bird.studies import climb


def _trajectory(angle_deg: float, speed: float, f: float = 1.5, seconds: float = 8.0):
    """A mass centre climbing at ``angle_deg`` along the air path at ``speed`` (m/s), heading 30
    deg, with a flapping bob of 5 cm at f (Hz) up and down and 2 cm fore and aft."""
    h = 1.0 / (360 * f)
    t = np.arange(int(round(seconds / h)) + 1) * h
    g, psi = math.radians(angle_deg), math.radians(30.0)
    s = speed * t
    bob = np.sin(2 * math.pi * f * t)
    com = np.stack(
        [
            s * math.cos(g) * math.cos(psi) + 0.02 * bob,
            s * math.cos(g) * math.sin(psi),
            10.0 + s * math.sin(g) + 0.05 * bob,
        ],
        axis=1,
    )
    return t, com, 360


@pytest.mark.parametrize("angle", [12.0, 0.0, -4.5])
def test_climb_over_whole_wingbeats_recovers_the_angle(angle):
    """By hand: vz = V sin(gamma), horizontal speed V cos(gamma), gamma itself; the bob cancels
    over whole wingbeats (here states 360 k)."""
    t, com, beat = _trajectory(angle, 7.5)
    r = climb.climb_over(t, com, beat, 9 * beat)
    g = math.radians(angle)
    assert r["climb_rate_m_s"] == pytest.approx(7.5 * math.sin(g), abs=1e-9)
    assert r["speed_m_s"] == pytest.approx(7.5 * math.cos(g), rel=1e-9)
    assert r["angle_deg"] == pytest.approx(angle, abs=1e-7)
    # over a part of a wingbeat the bob does not cancel: the measurement would be off
    assert abs(climb.climb_over(t, com, beat, 9 * beat + 90)["angle_deg"] - angle) > 0.05


def test_excess_power_climb_rate_by_hand():
    """vz_P = (P_act - P_act,level) / (m g) against the level row of the same v_ref."""
    rows = [
        {
            "kind": "climb",
            "v_ref_m_s": 5.0,
            "rate_m_s": 0.0,
            "k_f": 0.0,
            "actuator_W": 3.0,
            "aero_W": -3.0,
        },
        {
            "kind": "climb",
            "v_ref_m_s": 5.0,
            "rate_m_s": 1.0,
            "k_f": 0.0,
            "actuator_W": 13.0,
            "aero_W": -4.0,
        },
        {
            "kind": "climb",
            "v_ref_m_s": 6.0,
            "rate_m_s": 1.0,
            "k_f": 0.0,
            "actuator_W": 9.0,
            "aero_W": -4.0,
        },
        {
            "kind": "glide",
            "v_ref_m_s": 5.0,
            "rate_m_s": -1.0,
            "k_f": 0.0,
            "actuator_W": 0.1,
            "aero_W": -9.0,
        },
    ]
    climb._excess_power(rows, weight=9.81)
    assert rows[1]["excess_power_W"] == pytest.approx(10.0)
    assert rows[1]["excess_power_climb_rate_m_s"] == pytest.approx(10.0 / 9.81)
    assert rows[1]["aero_power_change_W"] == pytest.approx(-1.0)
    assert rows[0]["excess_power_W"] == 0.0
    assert "excess_power_W" not in rows[2] and "excess_power_W" not in rows[3]  # no level row


def test_ramp_reference_by_hand(bird):
    """z_ref = z0 + c max(t - t0, 0) and vz_ref = c from t0 on."""
    import jax.numpy as jnp

    from mjx_bird.physics import sim

    ref_fn = climb.ramp_reference(10.0)
    rs = (jnp.asarray(2.0), jnp.asarray(5.0))
    for t, z, vz in ((0.0, 10.0, 0.0), (5.0, 10.0, 2.0), (7.5, 15.0, 2.0)):
        ref, out = ref_fn(bird, sim.init(bird, time=t), rs)
        assert float(ref.z) == pytest.approx(z) and float(ref.vz) == vz and out is rs


def test_members_of_the_config():
    cfg = climb.ClimbConfig(
        speeds=(5.0, 6.0), climb_rates=(0.0, 1.0), feedback_rates=(1.0,), glide_speeds=(9.0,)
    )
    m = cfg.members()
    assert [(r["kind"], r["v_ref_m_s"], r["rate_m_s"], r["feedforward"]) for r in m] == [
        ("climb", 5.0, 0.0, False),
        ("climb", 5.0, 1.0, True),
        ("climb", 6.0, 0.0, False),
        ("climb", 6.0, 1.0, True),
        ("climb", 5.0, 1.0, False),
        ("glide", 9.0, 0.0, False),
    ]
    _, g, (rate, t0) = climb.population(cfg)
    glide = np.array([r["kind"] == "glide" for r in m])
    # gliders never flap: Delta pinned to 0, the yaw loop (differential flapping) off; they hold
    # their speed with the pitch, the altitude loops off
    assert np.all(np.asarray(g.delta_max)[glide] == 0) and np.all(np.asarray(g.k_beta)[glide] == 0)
    assert np.all(np.asarray(g.k_zt)[glide] == 0) and np.all(np.asarray(g.k_vzt)[glide] == 0)
    assert np.all(np.asarray(g.k_vt)[glide] == 0.05) and np.all(np.asarray(g.k_vt)[~glide] == 0)
    assert np.all(np.asarray(g.delta_min)[~glide] == 0.05)
    np.testing.assert_array_equal(np.asarray(t0), [15.0] * 5 + [0.0])
    # feed-forward by hand: K (Delta_l + k_ffz c)^2 = K Delta_l^2 + m g c
    k = np.asarray(g.k_ffz)
    assert k[1] == k[3] > 0 and k[0] == k[4] == k[5] == 0
    dl, kp = cfg.level_delta, cfg.power_per_delta_squared_W
    assert kp * (dl + k[1] * 1.0) ** 2 == pytest.approx(kp * dl**2 + 9.81 * 1.0, rel=1e-6)
