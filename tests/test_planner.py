"""The predictive guidance (``mjx_bird.cosine.planner``): its adjustment by hand, u = 0 is the cascade's
command exactly, the path it scores against, and one short planned flight: every plan at least
as good as the cascade on the planner's own model, inside its bounds, and a record that replays
in C MuJoCo (the planner adds no force and no state)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird.cosine import planner
from mjx_bird.cosine.generator import CosineParams
from mjx_bird.io import record
from mjx_bird.physics import airfield


def test_adjustment_by_hand():
    p = CosineParams.make(0.3, 0.35, 0.1, offset=np.arange(15) * 0.01)
    same = planner.adjust(p, jnp.zeros(5))
    np.testing.assert_array_equal(same.delta, p.delta)
    np.testing.assert_array_equal(same.offset, p.offset)
    u = jnp.asarray([0.05, 0.02, 0.1, -0.2, 0.03])
    a = planner.adjust(p, u)
    # Delta: right 0.3 + 0.05 - 0.02, left 0.35 + 0.05 + 0.02, tail unchanged
    np.testing.assert_allclose(a.delta, [0.33, 0.42, 0.1], rtol=1e-6)
    want = np.arange(15) * 0.01
    want[[1, 7]] += 0.03  # sweep, both arms
    want[2] += 0.1  # twist: right arm +, left arm -
    want[8] -= 0.1
    want[12] -= 0.2  # tail bend
    np.testing.assert_allclose(a.offset, want, rtol=1e-6, atol=1e-7)


def test_the_scored_path_extends_the_first_and_last_segments():
    pts = np.array([[100.0, 0.0, 10.0], [110.0, 0.0, 10.0], [110.0, 10.0, 11.0]], np.float32)
    ext = planner.extended(pts, length=50.0)
    np.testing.assert_allclose(ext[0], [50.0, 0.0, 10.0])
    np.testing.assert_allclose(ext[1:-1], pts)
    np.testing.assert_allclose(ext[-1], pts[-1] + 50.0 * (pts[-1] - pts[-2]) / np.sqrt(101.0))
    # a point behind the first path point is at its distance from the extended segment
    d2 = planner._distance_sq(jnp.asarray([0.0, 3.0, 14.0]), jnp.asarray(planner.extended(pts)))
    assert float(d2) == pytest.approx(9.0 + 16.0, rel=1e-5)


def test_a_sampled_field_conditioned_on_the_probe_reads_it_there_and_varies_as_before():
    field = airfield.turbulence_modes(
        jax.random.PRNGKey(3), (1.5, 1.5, 0.8), (67.0, 67.0, 10.0), 16
    )
    at = jnp.asarray([12.0, -3.0, 9.5])
    cond = planner.condition_on_probe(field, at)
    np.testing.assert_allclose(airfield.turbulence_velocity(cond, at), 0.0, atol=1e-5)
    x = jnp.asarray([[20.0, 1.0, 9.0], [40.0, -2.0, 11.0]])
    # the shift is one constant: differences between points are the field's own
    want = airfield.turbulence_velocity(field, x) - airfield.turbulence_velocity(field, at)
    np.testing.assert_allclose(airfield.turbulence_velocity(cond, x), want, atol=1e-5)
    assert float(jnp.max(jnp.abs(want))) > 0.1  # the field is not flat there


def test_bad_settings_are_refused(compiled):
    from mjx_bird.cosine.guidance import GuidanceGains

    pts = np.array([[60.0, 0.0, 10.0], [100.0, 0.0, 10.0]], np.float32)
    with pytest.raises(ValueError, match="held wingbeat frequency"):
        planner.track(compiled.bird, pts, 1.0, gains=GuidanceGains(k_f=0.5), frequency=2.0)
    with pytest.raises(ValueError, match="population"):
        planner.PlannerConfig(population=1).validate()
    with pytest.raises(ValueError, match="horizon_beats"):
        planner.PlannerConfig(horizon_beats=0).validate()
    with pytest.raises(ValueError, match="oracle planner needs an air"):
        planner.track(compiled.bird, pts, 1.0, oracle=True)


def test_a_short_planned_flight(compiled, tmp_path):
    bird = compiled.bird
    pts = np.array([[60.0, 0.0, 10.0], [100.0, 0.0, 10.0], [140.0, 5.0, 10.0]], np.float32)
    cfg = planner.PlannerConfig(population=3, generations=1, horizon_beats=1, after_s=0.0)
    rec, log = planner.track(bird, pts, 1.3, cfg)
    n_beat = round(360 * bird.physics.steps_per_degree)
    assert len(rec["time"]) == 2 * n_beat and log["fail"] == 0
    assert len(log["u"]) == 2
    assert np.all(log["cost"] <= log["cost_cascade"])
    assert np.all(np.abs(log["u"]) <= np.asarray(cfg.bound) + 1e-6)
    np.testing.assert_allclose(np.diff(rec["time"]), bird.dt, rtol=1e-3)
    record.save_record(str(tmp_path), rec, bird.xml)
    rec_file, mj_file = record.load_record(str(tmp_path))
    start = n_beat - 50  # across the second plan's boundary
    out = record.replay_c(mj_file, rec_file, start=start, n=100)
    np.testing.assert_allclose(out["qpos"], out["qpos_rec"], atol=1e-4)


def test_a_planned_flight_at_another_frequency_plans_once_a_wingbeat_and_with_no_room_is_the_cascade(
    compiled,
):
    """At 2 Hz the planner plans once per 2 Hz wingbeat (270 steps, not the physics' 360), and
    with every adjustment bounded to 0 its flight is the cascade's own flight at 2 Hz
    (``tracking.track``, a different program: the same physics to float32 rounding)."""
    from mjx_bird.runs import tracking

    bird = compiled.bird
    pts = np.array([[60.0, 0.0, 10.0], [100.0, 0.0, 10.0], [140.0, 5.0, 10.0]], np.float32)
    cfg = planner.PlannerConfig(
        population=3, generations=1, horizon_beats=1, after_s=0.0, bound=(0.0,) * 5
    )
    n_beat = planner.beat_steps(bird, 2.0)
    assert n_beat == round(360 * bird.physics.steps_per_degree * bird.physics.flap_frequency_hz / 2)
    rec, log = planner.track(bird, pts, 1.0, cfg, frequency=2.0)
    assert len(rec["time"]) == 2 * n_beat and len(log["u"]) == 2 and log["fail"] == 0
    np.testing.assert_array_equal(log["u"], 0.0)
    np.testing.assert_allclose(rec["freq"], 2.0)
    wraps = np.flatnonzero(np.diff(rec["theta"]) < 0) + 1  # wingbeat boundaries
    np.testing.assert_array_equal(np.diff(wraps), n_beat)
    casc, _, _ = tracking.track(bird, pts, 2 * n_beat * bird.dt, frequency=2.0, progress=False)
    n = min(len(casc["time"]), len(rec["time"]))
    np.testing.assert_allclose(rec["com"][:n], casc["com"][:n], atol=1e-4)
