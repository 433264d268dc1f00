"""Paths, their validation, the tracking metrics, and a short tracking flight."""

import numpy as np
import pytest

from mjx_bird.cosine import paths
from mjx_bird.io import writers
from mjx_bird.physics import sim
from mjx_bird.runs import metrics, tracking


def _write(tmp_path, text, name="p.csv"):
    f = tmp_path / name
    f.write_text(text)
    return str(f)


def test_metrics_hand_made_trajectory():
    # A mass centre moving along x at 1 m/s, 0.1 m above the path, samples every 0.5 s.
    t = np.arange(0, 10.01, 0.5)
    com = np.column_stack([t, np.zeros_like(t), np.full_like(t, 0.1)])
    pts = np.array([[2.0, 0.0, 0.0], [5.0, 0.2, 0.0], [5.25, 0.0, 0.0], [9.0, 0.0, 0.0]])
    m = metrics.path_metrics(t, com, pts, reach_radius=0.5)
    np.testing.assert_allclose(m["error_x_m"], [0.0, 0.0, -0.25, 0.0])
    np.testing.assert_allclose(m["error_y_m"], [0.0, -0.2, 0.0, 0.0])
    np.testing.assert_allclose(m["error_z_m"], [0.1, 0.1, 0.1, 0.1])
    # point 3 lies between samples 5.0 and 5.5: the search starts at point 2's sample (t = 5)
    np.testing.assert_allclose(m["tof_s"], [2.0, 5.0, 5.0, 9.0])
    np.testing.assert_allclose(m["max_error_3d_m"], np.hypot(0.25, 0.1))
    assert m["all_reached_in_order"]
    # Searching forward: a point behind the vehicle is matched no earlier than its predecessor.
    back = metrics.path_metrics(t, com, np.array([[6.0, 0, 0], [1.0, 0, 0]]), reach_radius=0.5)
    assert back["tof_s"][1] >= back["tof_s"][0]
    assert not back["all_reached_in_order"]


def test_distance_to_path_and_stabilisation():
    pts = np.array([[0.0, 0, 0], [10.0, 0, 0]])
    com = np.array([[5.0, 3.0, 0.0], [5.0, 0.4, 0.0], [12.0, 0.0, 0.0]])
    np.testing.assert_allclose(metrics.distance_to_path(com, pts), [3.0, 0.4, 2.0])
    t = np.array([0.0, 1.0, 2.0])
    assert metrics.stabilisation_time(t, com[:2], pts, every=1) == 1.0


def test_builtin_paths_match_the_paper():
    counts = {"straight_climb": 70, "turn_right": 170, "turn_left": 150}
    for name, n in counts.items():
        p = paths.builtin_path(name, z0=10.0)
        assert len(p) >= n
        gain = p[:, 2].max() - p[0, 2]
        assert 2.0 <= gain <= 3.0, (name, gain)
        paths.validate(p, name)
    right, left = paths.builtin_path("turn_right"), paths.builtin_path("turn_left")
    assert right[-1, 1] < -50 and left[-1, 1] > 50  # they turn the way their name says
    comb = paths.builtin_path("combined")
    assert comb[:, 1].max() > 50  # it turns left (+y) ...
    heading_end = np.arctan2(*(comb[-1, 1::-1] - comb[-5, 1::-1]))
    assert abs(heading_end) < 0.1  # ... and right again, back to +x


@pytest.mark.parametrize(
    "text, match",
    [
        ("a,b,c\n1,2,3\n4,5,6\n", "lacks column"),
        ("x,y,z\n1,2,3\n", "at least 2"),
        ("x,y,z\n0,0,10\nnan,0,10\n", "row 2 column x"),
        ("x,y,z\n0,0,10\nabc,0,10\n", "row 2 column x"),
        ("x,y,z\n0,0,10\n50,0,10\n50,0,10\n", "row 3 repeats row 2"),
        ("x,y,z\n0,0,10\n50,0,10\n55,5,10\n50,10,10\n0,10,10\n", "sharper than the vehicle"),
        ("x,y,z\n0,0\n", "fields"),
    ],
)
def test_bad_path_files(tmp_path, text, match):
    with pytest.raises(ValueError, match=match):
        paths.load_csv(_write(tmp_path, text))


def test_missing_path_file(tmp_path):
    with pytest.raises(FileNotFoundError):
        paths.load_csv(str(tmp_path / "nope.csv"))


def test_good_path_file_roundtrip(tmp_path):
    p = paths.builtin_path("turn_left")
    f = str(tmp_path / "left.csv")
    writers.write_path_csv(f, p)
    np.testing.assert_allclose(paths.load_csv(f), p, atol=1e-6)


@pytest.mark.slow  # a compile of the tracking flight (~45 s): full suite only
def test_short_tracking_run_moves_toward_next_point(compiled):
    bird = compiled.bird
    z0 = bird.morph.perch_height
    # Start in cruise (7 m/s) at the path's start; the path bends gently to the left and climbs.
    pts = np.column_stack(
        [np.linspace(0, 200, 41), np.linspace(0, 15, 41) ** 2 / 15, z0 + np.linspace(0, 2, 41)]
    )
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    qpos = np.array(compiled.mj.qpos0)
    state = sim.init(bird, qpos=qpos, qvel=qvel)
    rec, m, _ = tracking.track(bird, pts, seconds=4.0, progress=False, name="test", state=state)
    com = rec["com"]
    target = pts[5]  # 25 m ahead at the start
    assert np.linalg.norm(com[-1] - target) < np.linalg.norm(com[0] - target) - 15.0
    # the guidance never asks for an angle outside the joint limits
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    assert np.all(rec["q_d"] >= lo - 1e-6) and np.all(rec["q_d"] <= hi + 1e-6)
    # lateral: it stays within a metre of the curving path
    assert metrics.distance_to_path(com, pts).max() < 1.0


def test_fresh_states_are_strongly_typed_as_a_programs_outputs(bird):
    """A flight runs in chunks, each chunk's program fed the state the last one returned, and a
    jitted program is keyed on its inputs' weak types: a weakly typed leaf in a fresh state (a
    Python scalar, ``jnp.asarray(0.0)``) that the program's arithmetic returns strongly typed
    compiles the first chunk's program a second time for the later ones (a planned flight would
    compile both its programs twice). Every fresh state of the physics and of the controllers is
    strongly typed."""
    import jax
    import jax.numpy as jnp

    from mjx_bird.cosine import guidance, landing, planner
    from mjx_bird.cosine import policy as PL

    gstate, lstate, _ = landing.init_state(landing.LandingPlan(target=jnp.zeros(3)))
    fresh = {
        "sim.init": sim.init(bird),
        "guidance.init_guidance": guidance.init_guidance(),
        "planner.init_state": planner.init_state(),
        "policy.init_controller": PL.init_controller(),
        "landing.init_state": (gstate, lstate),
    }
    for name, state in fresh.items():
        weak = [x for x in jax.tree.leaves(state) if getattr(x, "weak_type", False)]
        assert not weak, (name, weak)
