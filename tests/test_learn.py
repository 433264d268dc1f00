"""The evolved guidance: what the policy observes, the zero residual is the cascade, training
improves on the cascade and resumes exactly, a bad policy file is refused with one line."""

import dataclasses
import json
import subprocess
import sys

import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird import cli
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine import policy as PL
from mjx_bird.cosine.follower import path_follower
from mjx_bird.io import policy_file
from mjx_bird.physics import sim
from mjx_bird.physics.wind import AirSpec, GustSpec, TurbulenceSpec
from mjx_bird.runs import tracking
from mjx_bird.studies import learn

#: The tiny training of the tests: 4 members x 2 episodes of 0.5 s, the same episodes in every
#: generation (a fixed objective, so that generations compare).
TINY = learn.LearnConfig(
    population=4,
    generations=3,
    episodes=2,
    episode_s=0.5,
    seed=7,
    checkpoint_every=1,
    fixed_episodes=True,
)


def _cruise_state(bird, t: float):
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 8.0
    qpos = np.asarray(sim.init(bird).data.qpos).copy()
    qpos[2] = 10.0
    s = sim.init(bird, qpos=qpos, qvel=qvel, theta=1.0, time=t)
    return s.replace(data=sim.kinematics(bird, s.data))


def _observe(bird, state, air_spec):
    pts = paths.builtin_path("straight_climb", 10.0)
    f = path_follower(pts)
    ref, seg = f(bird, state, jnp.asarray(0, jnp.int32))
    gstate = G.init_guidance()
    return np.asarray(
        PL.observe(bird, state, f, seg, ref, gstate, G.GuidanceGains(), air_spec.air())
    )


def test_observation_at_t_ignores_the_air_after_t(bird):
    t = 3.0
    state = _cruise_state(bird, t)
    turb = TurbulenceSpec("light", 1000, 10.0, 16)
    # the same turbulence, and a gust that begins after t: changed in strength and timing
    later_a = AirSpec(gusts=(GustSpec(3.0, 10.0, (0, 0, 1), t + 0.01),), turbulence=turb)
    later_b = AirSpec(gusts=(GustSpec(-2.0, 20.0, (1, 0, 0), t + 0.5),), turbulence=turb)
    # a gust already blowing at t must change the observation (the test can fail)
    now = AirSpec(gusts=(GustSpec(3.0, 10.0, (0, 0, 1), t - 1.0),), turbulence=turb)
    a, b, c = (_observe(bird, state, s) for s in (later_a, later_b, now))
    assert a.shape == (PL.N_OBS,)
    assert np.all(np.isfinite(a))
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.05


@pytest.mark.slow
def test_zero_policy_flies_the_cascade_exactly(bird):
    pts = paths.builtin_path("straight_climb", bird.morph.perch_height)
    kw = dict(seconds=2.0, progress=False, name="straight_climb")
    rec_c, m_c, _ = tracking.track(bird, pts, **kw)
    spec = PL.PolicySpec()
    rec_p, m_p, s_p = tracking.track(
        bird, pts, guidance="policy", policy=(spec, PL.zero_weights(spec)), **kw
    )
    assert s_p["guidance"] == "policy"
    for k in ("qpos", "qvel", "q_d", "ctrl"):
        np.testing.assert_array_equal(rec_c[k], rec_p[k])
    # a policy that is not zero flies another flight
    w = PL.zero_weights(spec).copy()
    w[-PL.N_ACT :] = 0.5  # the output layer's biases
    rec_w, _, _ = tracking.track(bird, pts, guidance="policy", policy=(spec, w), **kw)
    assert np.abs(rec_w["q_d"] - rec_c["q_d"]).max() > 1e-3


#: A training in a process of its own (nothing earlier test modules left in this process), with
#: the session's compilation cache (``MJX_BIRD_CACHE``, set by tests/conftest.py): the later
#: trainings load the programs the first compiled.
_TRAIN = """
import sys
from mjx_bird.physics import model
from mjx_bird.runtime import executables
executables.use_persistent_cache(executables.default_cache_dir())
from mjx_bird.studies import learn
from mjx_bird.studies.learn import LearnConfig
learn.train(model.build().bird, eval(sys.argv[1]), sys.argv[2], resume=sys.argv[3] == "1",
            progress=False)
"""


def _train(config, out, resume=False):
    run = subprocess.run(
        [sys.executable, "-c", _TRAIN, repr(config), str(out), "1" if resume else "0"],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert run.returncode == 0, run.stderr[-3000:]


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    out = tmp_path_factory.mktemp("learn_full")
    _train(TINY, out)
    return out, None


@pytest.mark.slow
def test_training_improves_on_the_cascade(trained):
    out, summary = trained
    curve = [r for r in _curve(out)]
    assert len(curve) == TINY.generations
    # generation 0: the strategy's mean is the zero policy, the cascade exactly
    assert curve[0]["mean_policy"] == curve[0]["cascade"]
    # the episodes are the same every generation: the cascade's score with them
    assert all(r["cascade"] == curve[0]["cascade"] for r in curve)
    # after training, the strategy's mean flies them better than the cascade
    last = curve[-1]
    assert last["mean_policy"] < last["cascade"], curve
    w, meta = policy_file.read_policy(str(out / "policy.npz"))
    assert w.size == PL.PolicySpec().n_params and np.abs(w).max() > 0
    assert meta["aero"] == "paper" and meta["training"]["seed"] == TINY.seed


@pytest.mark.slow
def test_resume_equals_the_uninterrupted_run(bird, trained, tmp_path):
    out_full, _ = trained
    short = dataclasses.replace(TINY, generations=2)
    _train(short, tmp_path)
    _train(TINY, tmp_path, resume=True)
    w_full, _ = policy_file.read_policy(str(out_full / "policy.npz"))
    w_res, _ = policy_file.read_policy(str(tmp_path / "policy.npz"))
    np.testing.assert_array_equal(w_full, w_res)
    drop = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert drop(_curve(out_full)) == drop(_curve(tmp_path))
    # a checkpoint of other settings is refused
    with pytest.raises(ValueError, match="other settings"):
        learn.train(bird, dataclasses.replace(TINY, seed=8), str(tmp_path), resume=True)


def _curve(out):
    import csv

    with open(out / "curve.csv") as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


@pytest.mark.parametrize(
    "content, match",
    [
        (b"not a zip", "is not a policy file"),
        (None, "is missing"),  # a good archive without its policy.json
        ("json", "architecture"),  # a description of another architecture
    ],
)
def test_bad_policy_file_is_refused_with_one_line(tmp_path, capsys, content, match):
    path = tmp_path / "policy.npz"
    if content == b"not a zip":
        path.write_bytes(content)
    else:
        np.savez(path, weights=np.zeros(10, np.float32))
    if content == "json":
        meta = {"format": policy_file.POLICY_FORMAT, "n_weights": 10, "architecture": {}}
        (tmp_path / "policy.json").write_text(json.dumps(meta))
    argv = ["track", "--path", "straight_climb", "--guidance", "policy", "--policy", str(path)]
    rc = cli.main([*argv, "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    lines = [line for line in err.strip().splitlines() if line]
    assert len(lines) == 1 and match in lines[0], err
    assert lines[0].startswith("mjx-bird track: error: --policy")


@pytest.mark.parametrize(
    "argv, match",
    [
        (["--population", "2"], "--population must be in [4, 512]"),
        (["--strategy", "no_such_es"], "--strategy must be an evosax algorithm"),
        (["--strategy", "Open_ES", "--population", "5"], "population must be even"),
        (["--episode-seconds", "0"], "--episode-seconds must be in [0.1, 60]"),
        (["--resume"], "holds no learn run"),
    ],
)
def test_learn_bad_input_is_one_line(tmp_path, capsys, argv, match):
    try:
        rc = cli.main(["learn", "--out", str(tmp_path / "run"), *argv])
    except SystemExit as e:  # argparse
        rc = e.code
    err = capsys.readouterr().err
    assert rc == 2
    assert match in err, err
    assert len([line for line in err.strip().splitlines() if "error" in line]) == 1
