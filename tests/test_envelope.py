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
