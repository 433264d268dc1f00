"""The envelope's measurements: the latched Delta read back from the joint targets, and the
population's gains."""

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.cosine.guidance import GuidanceGains, traced_fields
from mjx_bird.studies import envelope as E


def test_mean_delta_reads_the_latched_delta_back_from_the_targets(bird):
    """Targets of Eqs. (2)-(5) over one wingbeat at Delta = (0.37, 0.41) with guidance offsets on
    the other joints: the least-squares Delta of joints 1 and 7 is their mean, 0.39."""
    theta = np.linspace(0.0, 2 * np.pi, 360, endpoint=False)
    offset = jnp.zeros(15).at[1].set(0.1).at[2].set(0.05).at[12].set(-0.2)
    p = CosineParams.make(0.37, 0.41, 0.0, offset)
    q_d = np.stack([np.asarray(cosine_targets(bird, jnp.float32(t), p)[0]) for t in theta])
    rec = {"theta": theta, "q_d": q_d}
    assert E.mean_delta(bird, rec, 0, 360) == pytest.approx(0.39, abs=1e-5)


def test_population_gains_vary_only_the_speed_reference():
    cfg = E.EnvelopeConfig(speeds=(5.0, 8.0, 11.0))
    g = E.population_gains(cfg)
    np.testing.assert_array_equal(g.v_ref, [5.0, 8.0, 11.0])
    base = GuidanceGains()
    for k in traced_fields(GuidanceGains):
        v = getattr(g, k)
        assert v.shape == (3,), k
        if k != "v_ref":
            np.testing.assert_allclose(v, getattr(base, k), rtol=1e-6, err_msg=k)
    assert g.twist_gain == base.twist_gain  # a setting of the program: no member axis
    t = E.population_gains(E.EnvelopeConfig(speeds=(5.0, 8.0), theta_trims=(0.0, -0.2)))
    np.testing.assert_allclose(t.theta_trim, [0.0, -0.2])


def test_rows_for_table_fill_absent_measurements():
    rows = E.rows_for_table([{"a": 1.0, "b": 2.0}, {"a": 3.0}])
    assert rows == [{"a": 1.0, "b": 2.0}, {"a": 3.0, "b": ""}]


def test_a_cruise_start_flies_the_base_gains_alike_then_each_member_s_own(bird, monkeypatch):
    """With ``switch_s`` every chunk that starts before it flies the base gains in every member
    (one flight, alike), every later chunk each member's own; a stand-in for the flight records
    the gains each chunk was given. Without the base gains a switch is refused."""
    seen = []

    def chunk_fn(bird, n_steps, switched=False, ref=None):
        def run(state, cstate, gains, switch):
            seen.append(np.asarray(gains.v_ref))
            n = len(seen[-1])
            rec = {"com": np.zeros((n, n_steps, 3)), "time": np.zeros((n, n_steps))}
            return state, cstate, rec

        return run

    monkeypatch.setattr(E, "_chunk_fn", chunk_fn)
    wingbeat_s = 1.0 / bird.physics.flap_frequency_hz
    cfg = E.EnvelopeConfig(
        speeds=(5.0, 8.0), seconds=9 * wingbeat_s, measure_wingbeats=3, switch_s=4 * wingbeat_s
    )
    base = GuidanceGains(v_ref=6.5)
    E.fly_population(bird, cfg, E.population_gains(cfg, base), base=base)
    # chunks of 3 wingbeats start at 0, 3 (before 4: base), 6 (the members' own)
    assert len(seen) == 3
    for g in seen[:2]:
        np.testing.assert_array_equal(g, [6.5, 6.5])
    np.testing.assert_array_equal(seen[2], [5.0, 8.0])
    with pytest.raises(ValueError, match="switch_s > 0 needs the base gains"):
        E.fly_population(bird, cfg, E.population_gains(cfg, base))
