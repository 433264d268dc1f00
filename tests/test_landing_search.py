"""The landing-plan and flare searches' costs, scores and rounds (``mjx_bird.studies.
landing_search``, ``mjx_bird.studies.flare_search``), by hand: no flight is flown."""

import types

import numpy as np
import pytest

from mjx_bird.runs.touchdown import GOAL, RESOLVE
from mjx_bird.studies import flare_search as FS
from mjx_bird.studies import landing_search as LS

#: A landing's figures within every bound
GOOD = {
    "touched_down": True,
    "touchdown_error_m": 1.0,
    "v_horizontal_m_s": 1.5,
    "v_vertical_m_s": -0.5,
    "speed_m_s": 1.6,
    "roll_deg": 5.0,
    "pitch_deg": 10.0,
    "max_roll_before_deg": 8.0,
    "final_roll_deg": 2.0,
    "final_pitch_deg": 3.0,
    "wing_contact": False,
}


def test_a_case_costs_its_worst_figure_over_its_bound():
    assert LS.case_cost(GOOD, False) == pytest.approx(0.5)  # 1 m of 2 m, 1.5 of 3 m/s
    assert LS.case_cost({**GOOD, "wing_contact": True}, False) == pytest.approx(1.5)
    assert LS.case_cost({**GOOD, "roll_deg": -30.0}, False) == pytest.approx(
        30.0 / GOAL["roll_deg"]
    )
    assert LS.case_cost(GOOD, True) == 10.0
    assert LS.case_cost({"touched_down": False}, False) == 10.0
    # the resolve's bounds: 5 m and 4.5 m/s, the roll at contact against the goal's 20 deg
    assert LS.case_cost(GOOD, False, "resolve") == pytest.approx(1.6 / RESOLVE["speed_m_s"])
    tumbled = {**GOOD, "final_pitch_deg": 90.0, "max_roll_before_deg": 90.0}
    assert LS.case_cost(tumbled, False, "resolve") < 1.0
    assert LS.case_cost(tumbled, False, "upright") == pytest.approx(1.5)
    assert LS.case_cost({**GOOD, "max_roll_before_deg": 90.0}, False, "rule") == 2.0
    # exact: under 1 exactly where the resolve holds
    edge = {**GOOD, "roll_deg": 44.0}
    assert LS.case_cost(edge, False, "exact") < 1.0 < LS.case_cost(edge, False, "rule")


def test_a_plan_scores_its_worst_case_plus_the_mean(monkeypatch):
    figures = {"a": GOOD, "b": {**GOOD, "touchdown_error_m": 3.0}}
    monkeypatch.setattr(LS, "landing_metrics", lambda mj, rec, target, dt, w: dict(rec))
    bird = types.SimpleNamespace(dt=0.01, physics=types.SimpleNamespace(gravity=9.81))
    mj = types.SimpleNamespace(body_mass=np.ones(3))
    cases = {"a": ((200.0, 0.0, 0.0), 10.0), "b": ((200.0, 0.0, 0.0), 10.0)}
    keys = [(0, "a"), (0, "b"), (1, "a"), (1, "b")]
    fail = [0, 0, 0, 3]
    rows = LS.score(
        bird, mj, [{"x": 0}, {"x": 1}], keys, lambda j: figures[keys[j][1]], fail, "goal", cases
    )
    assert [r["plan"] for r in rows] == [{"x": 0}, {"x": 1}]
    assert rows[0]["cases"]["b"]["cost"] == pytest.approx(1.5)
    assert rows[0]["cost"] == pytest.approx(1.5 + (0.5 + 1.5) / 2)
    assert rows[1]["cases"]["b"] == {"failed": True, "cost": 10.0}
    assert rows[1]["cost"] == pytest.approx(10.0 + (0.5 + 10.0) / 2)


def test_the_search_keeps_the_best_and_narrows_about_it():
    goal = {"u": 0.7, "v": -0.2}
    space = {"u": (0.0, 1.0), "v": (-1.0, 1.0)}
    seen, written = [], []

    def evaluate(plans):
        seen.append(plans)
        return [
            {"plan": p, "cases": {}, "cost": sum(abs(p[k] - goal[k]) for k in goal)} for p in plans
        ]

    def run():
        return LS.search(
            evaluate,
            {"u": 0.1, "v": 0.9},
            space,
            lambda h, b: written.append((len(h), b["cost"])),
            rounds=6,
            candidates=8,
            spread=0.3,
            seed=4,
        )

    best = run()
    assert len(seen) == 6 and all(len(p) == 8 for p in seen)
    assert seen[0][0] == {"u": 0.1, "v": 0.9}  # each round flies the best so far first
    for before, plans in zip(seen, seen[1:]):
        assert plans[0] in before
    assert [n for n, _ in written] == [8 * (r + 1) for r in range(6)]
    costs = [c for _, c in written]
    assert costs == sorted(costs, reverse=True) and costs[-1] < costs[0]
    assert all(lo <= best[k] <= hi for k, (lo, hi) in space.items())
    assert best == run()  # the seed fixes the rounds


def test_the_space_takes_the_bounds_and_leaves_out_the_fixed_fields():
    space = LS.search_space({"lead": 3.0}, {"theta_approach": [0.0, 0.6], "orbit_radius": [0, 9]})
    assert "lead" not in space and space["theta_approach"] == (0.0, 0.6)
    assert space["orbit_radius"] == (0, 9) and space["v_approach"] == LS.SPACE["v_approach"]
    with pytest.raises(ValueError, match="not plan fields: wingspan"):
        LS.search_space({}, {"wingspan": [1, 2]})


def test_the_rough_air_options():
    flags = [f for f, _ in LS.SETTING_OPTIONS]
    assert flags == ["--rough", "--rough-orbit", "--onset"]
    assert LS.cruise_setting(False, False) == (None, False, True)
    cruise, orbit, in_cruise = LS.cruise_setting(False, True)
    assert cruise is not None and orbit and not in_cruise
    assert LS.cruise_setting(True, False)[1:] == (True, True)
    with pytest.raises(ValueError, match="give one"):
        LS.cruise_setting(True, True)


def test_the_flare_branches_before_any_searched_flare_and_searches_plan_fields():
    assert FS.branch_distance() == FS.SPACE["flare_to_go"][1] + FS.BRANCH_MARGIN_M
    assert LS.search_space({}, {}, FS.SPACE) == FS.SPACE  # every one a plan field
