"""The slow-flight search (``mjx_bird.studies.slow_flight``): the unit box, the gaits of its
families, the score of a flight by hand, and the rounds over a stand-in for the flights."""

import math
import types

import numpy as np
import pytest

from mjx_bird.cosine import gaits
from mjx_bird.physics import sim
from mjx_bird.studies import envelope
from mjx_bird.studies import slow_flight as slow

#: 1 step per degree at 1 Hz: 360 steps a wingbeat, one wingbeat a second
BIRD = types.SimpleNamespace(
    physics=types.SimpleNamespace(steps_per_degree=1, flap_frequency_hz=1.0),
    morph=types.SimpleNamespace(perch_height=10.0),
)
CFG = envelope.EnvelopeConfig(speeds=(0.0,) * 3, seconds=20.0, measure_wingbeats=2)


def _flight(speed, climb=0.0, fail=sim.OK, z=10.0):
    t = np.arange(20 * 360 + 1) / 360.0
    com = np.stack([speed * t, 0.0 * t, z + climb * t], axis=1)
    return t, com, fail


def _flown(*flights):
    t = flights[0][0]
    return {
        "time": t,
        "com": np.stack([f[1] for f in flights]),
        "fail": np.array([f[2] for f in flights]),
        "fail_time": np.array([7.5 for _ in flights]),
    }


def test_the_unit_box_maps_onto_the_family_bounds():
    p = slow.decode("vortex_ring", np.zeros(len(slow.FAMILIES["vortex_ring"])), trim_max_deg=6.0)
    assert p == {k: lo for k, (lo, _) in slow.FAMILIES["vortex_ring"].items()}
    p = slow.decode("continuous", np.ones(4), trim_max_deg=6.0)
    assert p["theta_trim"] == pytest.approx(6.0 * slow.DEG) and p["v_ref"] == 5.0


def test_the_box_s_lower_bounds_move_on_request_and_an_empty_box_is_refused():
    """``trim_min_deg`` and ``v_ref_min`` move the pitch trim's and the speed's lower bounds (the
    unsteady model trims nose down, outside the paper's box); the rest stay ``GAINS``'."""
    lo = slow.decode("continuous", np.zeros(4), 6.0, 8.0, trim_min_deg=-12.0, v_ref_min=4.0)
    hi = slow.decode("continuous", np.ones(4), 6.0, 8.0, trim_min_deg=-12.0, v_ref_min=4.0)
    assert lo["theta_trim"] == pytest.approx(-12.0 * slow.DEG) and lo["v_ref"] == 4.0
    assert hi["theta_trim"] == pytest.approx(6.0 * slow.DEG) and hi["v_ref"] == 8.0
    assert (lo["delta_min"], hi["k_psi"]) == (slow.GAINS["delta_min"][0], slow.GAINS["k_psi"][1])
    with pytest.raises(ValueError, match="theta_trim"):
        slow.decode("continuous", np.zeros(4), 6.0, trim_min_deg=7.0)
    with pytest.raises(ValueError, match="v_ref"):
        slow.decode("continuous", np.zeros(4), 6.0, v_ref_max=1.0)


def test_a_wider_speed_box_and_a_model_s_base_gains(bird):
    """``v_ref_max`` widens the speed reference's box only; ``base`` (a preset's gains on
    another model) sets every member's unsearched gains and its static twist gain, the searched
    ones each member's own."""
    from mjx_bird import presets

    p = slow.decode("continuous", np.ones(4), trim_max_deg=6.0, v_ref_max=9.0)
    assert p["v_ref"] == 9.0 and p["delta_min"] == slow.GAINS["delta_min"][1]
    assert slow.decode("continuous", np.zeros(4), v_ref_max=9.0)["v_ref"] == slow.GAINS["v_ref"][0]
    base = presets.changed_fields(
        presets.gains("seagull_vehicle", "unsteady"), presets.gains("seagull_vehicle")
    )
    assert {"twist_gain", "k_p", "v_ref", "delta_min"} <= set(base)
    params = [slow.decode("continuous", np.full(4, x)) for x in (0.2, 0.8)]
    gains, _ = slow.population(bird, "continuous", params, base)
    assert gains.twist_gain == base["twist_gain"]
    np.testing.assert_allclose(np.asarray(gains.k_p), [base["k_p"]] * 2, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(gains.v_ref), [q["v_ref"] for q in params], rtol=1e-6)
    plain, _ = slow.population(bird, "continuous", params)
    assert plain.twist_gain == 1.0 and float(np.asarray(plain.k_p)[0]) != base["k_p"]


def test_a_level_steady_member_holds_and_scores_its_speed():
    rows = slow.score(
        BIRD, _flown(_flight(3.0), _flight(3.0, climb=0.2), _flight(3.0, fail=2)), CFG
    )
    assert rows[0]["holds"] and rows[0]["speed_m_s"] == pytest.approx(3.0)
    assert slow.cost(rows[0]) == pytest.approx(3.0)
    assert not rows[1]["holds"] and rows[1]["climb_m_s"] == pytest.approx(0.2)
    assert slow.cost(rows[1]) == pytest.approx(100.2)
    assert rows[2] == {"fail": 2, "fail_time_s": 7.5, "holds": False}
    assert slow.cost(rows[2]) == pytest.approx(192.5)
    # out of the band after the settling time
    low = slow.score(BIRD, _flown(_flight(3.0, z=10.0 + CFG.band_m[0] - 0.1)), CFG)[0]
    assert not low["holds"]


def test_the_families_gaits(bird):
    p = slow.decode("vortex_ring", np.full(len(slow.FAMILIES["vortex_ring"]), 0.5))
    g = slow.gait_of(bird, "vortex_ring", p)
    assert isinstance(g, gaits.Gait)
    twists = slow.gait_of(bird, "continuous_twists", p)
    base = gaits.continuous(bird)
    assert np.asarray(twists.u_max)[2] == pytest.approx(p["arm_twist_hi"] * math.pi / 180)
    np.testing.assert_array_equal(np.asarray(twists.u_max)[:2], np.asarray(base.u_max)[:2])
    assert slow.gait_of(bird, "continuous", p) is not None


def test_the_rounds_fly_the_elite_again_and_keep_the_best(monkeypatch):
    """A stand-in for the flights: a member flies level at the speed 1 + |u - 0.3|."""
    monkeypatch.setattr(slow, "population", lambda bird, family, params, base=None: (params, None))

    def fly(bird, cfg, params, sw, gait, per_member):
        speeds = [1.0 + abs(p["v_ref"] - 3.0) for p in params]
        return _flown(*(_flight(v) for v in speeds))

    monkeypatch.setattr(envelope, "fly_population", fly)
    cfg = envelope.EnvelopeConfig(speeds=(0.0,) * 6, seconds=20.0, measure_wingbeats=2)
    seen = []
    history, best = slow.search(
        BIRD,
        "continuous",
        cfg,
        rounds=3,
        seed=1,
        elite=2,
        spread=0.25,
        trim_max=10.0,
        on_round=lambda h, b: seen.append((len(h), b["cost"])),
    )
    assert [n for n, _ in seen] == [6, 12, 18]
    assert best == min(history, key=lambda h: h["cost"])
    elite = sorted(history[:6], key=lambda h: h["cost"])[:2]
    assert [h["u"] for h in history[6:8]] == [h["u"] for h in elite]  # flown again first
    assert [h["cost"] for h in history[6:8]] == [h["cost"] for h in elite]
