"""The batched gain searches' own logic (``studies.gain_search``, ``studies.tracking_search``):
the CMA-ES loop on a function with a known minimum, and the tracking search's members, costs
and tabled errors against hand calculations. The flights themselves are covered where they are
flown (``fly_airs``: tests/test_air_guidance.py)."""

import numpy as np
import pytest

from mjx_bird import presets
from mjx_bird.runs import tracking
from mjx_bird.studies import gain_search, tracking_search


def test_cma_search_finds_a_quadratic_minimum_and_flies_the_base_first():
    target = np.array([0.7, -0.4, 0.2])
    seen = []

    def cost(x):
        seen.append(np.array(x))
        return np.sum((np.asarray(x) - target) ** 2, axis=1)

    best, x, history = gain_search.cma_search(3, 8, 25, 0, cost)
    assert np.all(seen[0][0] == 0.0)  # the base (x = 0) is a member of the first generation
    assert history[0]["best"] <= float(np.sum(target**2))
    assert best == pytest.approx(float(np.sum((x - target) ** 2)), rel=1e-5)
    assert best < 1e-3 * float(np.sum(target**2))
    assert [h["best_so_far"] for h in history] == sorted(
        (h["best_so_far"] for h in history), reverse=True
    )


def test_tracking_search_base_member_is_the_preset():
    """x = 0 flies the preset's gains exactly; x = 1 moves each gain by its scale (a gain whose
    base is 0 by its ``STEPS`` entry)."""
    base = presets.gains("seagull_vehicle", "unsteady")
    cfg = tracking_search.TrackSearchConfig()
    d = len(cfg.names)
    v0, v1 = tracking_search.variants_of(base, cfg, np.stack([np.zeros(d), np.ones(d)]))
    for name, value in presets.gain_fields("seagull_vehicle", "unsteady").items():
        assert v0[name] == pytest.approx(float(value), abs=1e-12)
    for name in cfg.names:
        assert v0[name] == pytest.approx(float(getattr(base, name)), abs=1e-12)
    s = tracking_search.scales(base, cfg)
    for i, name in enumerate(cfg.names):
        assert v1[name] - v0[name] == pytest.approx(s[i], rel=1e-9)
    assert s[cfg.names.index("k_ff")] == tracking_search.STEPS["k_ff"]
    assert s[cfg.names.index("k_psi")] == pytest.approx(0.25 * abs(base.k_psi))
    assert s[cfg.names.index("k_z")] == cfg.floor  # 0.25 of k_z is below the floor


def test_tracking_search_costs():
    """The tabled error is the largest 3D error over the paper's tabled points (a hand
    calculation); a member that misses a point costs more than any that reaches them all, and
    less the closer it flew."""
    name = "straight_climb"
    table = tracking.paper_table()[name]
    n = max(k for k, *_ in table)
    ex = np.zeros(n)
    ey = np.zeros(n)
    ez = np.zeros(n)
    k_big = table[2][0]
    ex[k_big - 1], ey[k_big - 1], ez[k_big - 1] = 0.3, -0.4, 1.2  # |e| = 1.3
    ez[table[0][0] - 1] = -0.5
    m = {"error_x_m": ex, "error_y_m": ey, "error_z_m": ez, "tof_s": np.arange(n, dtype=float)}
    assert tracking_search.tabled_max_error(name, m) == pytest.approx(1.3)
    # the same from a report's CSV rows (text cells), NaN rows aside; no rows: None
    text = [{f"ours_error_{a}_m": str(v) for a, v in zip("xyz", e)} for e in ((0.3, -0.4, 1.2),)]
    text.append({f"ours_error_{a}_m": "nan" for a in "xyz"})
    assert tracking.tabled_max_error_3d(text) == pytest.approx(1.3)
    assert tracking.tabled_max_error_3d([]) is None
    ok = {"ok": True, "n_reached": n, "n_points": n, "mean_error_3d_m": 0.2, "_metrics": m}
    assert tracking_search.member_cost(name, ok, {name: 0.65}) == pytest.approx(2.0)
    missed = dict(ok, ok=False, n_reached=n - 3, mean_error_3d_m=1.5)
    cost = tracking_search.member_cost(name, missed, {name: 0.65})
    assert cost == pytest.approx(gain_search.CRASH_COST + 1.5)
    lost = dict(missed, mean_error_3d_m=float("nan"))
    assert tracking_search.member_cost(name, lost, {name: 0.65}) > cost


def test_tracking_search_config_refuses_unknown_names_and_paths():
    with pytest.raises(ValueError, match="unknown guidance gains: nope"):
        tracking_search.TrackSearchConfig(names=("k_z", "nope")).validate()
    with pytest.raises(ValueError, match="paths without tabled points"):
        tracking_search.TrackSearchConfig(paths=("helix",)).validate()
