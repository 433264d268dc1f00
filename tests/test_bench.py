"""`mjx-bird bench` runs on a tiny setting and writes a well-formed bench.json (speed goals are
measured by the benchmark itself, not by timed tests)."""

import json
import os

from mjx_bird import cli


def test_bench_tiny_writes_well_formed_json(tmp_path):
    out = str(tmp_path / "bench")
    argv = [
        "bench",
        "--out",
        out,
        "--batches",
        "2",
        "--reps",
        "1",
        "--steps",
        "3",
        "--c-steps",
        "50",
        "--cosine-seconds",
        "0.02",
        "--no-gradient",
        "--no-roofline",  # its 7 compiles: test_the_step_flops_are_counted
        "--ga-degrees",
        "0",  # the GA as it runs is tests/test_ga.py's
        "--rollout-vehicles",
        "3",
        "--aero-steps",
        "4",
    ]
    assert cli.main(argv) == 0
    res = json.load(open(os.path.join(out, "bench.json")))
    for key in (
        "c_mujoco_steps_per_s",
        "population_env_steps_per_s",
        "ratio_to_c",
        "cosine_sim_seconds_per_wall_second",
        "ga_paper_wingbeat_projected_s",
        "compile_s",
        "machine",
    ):
        assert key in res, key
    assert res["c_mujoco_steps_per_s"] > 0
    assert set(res["population_env_steps_per_s"]) == {"2"}
    r = res["ratio_to_c"]["2"]
    assert r == res["population_env_steps_per_s"]["2"] / res["c_mujoco_steps_per_s_at"]["2"]
    assert res["compile_s"]["batched_step_2"] > 0 and res["compile_s"]["ga_generation"] > 0
    assert res["ga_paper_wingbeat_projected_s"] == 3.6e7 / res["population_evaluations_per_s"]["2"]
    assert res["machine"]["cpus"] >= 1
    # the stages asked off are not in it
    for key in ("ga_evaluations_per_s", "ga_to_population_one_device", "roofline"):
        assert key not in res, key
    assert "gradient_wingbeat_s" not in res and "ga_degree" not in res["compile_s"]
    assert res["population_devices"]["2"] >= 1
    # the C peers: mujoco.rollout on every core, C steps with NumPy aerodynamics; each ratio is
    # the MJX rate over the peer's rate during the same repetitions
    assert res["c_rollout_threads"] == (os.cpu_count() or 1)
    assert res["settings"]["rollout_vehicles"] == 3 and res["settings"]["aero_steps"] == 4
    assert res["c_rollout_steps_per_s"] > 0 and res["c_numpy_aero_steps_per_s"] > 0
    pop = res["population_env_steps_per_s"]["2"]
    one = res.get("population_env_steps_per_s_one_core", res["population_env_steps_per_s"])["2"]
    r = res["ratio_mjx_all_cores_to_c_rollout"]["2"]
    assert r == pop / res["c_rollout_steps_per_s_at"]["2"]
    c_one = res["ratio_mjx_one_core_to_c_one_core"]["2"]
    assert c_one == res.get("ratio_to_c_one_core", res["ratio_to_c"])["2"]
    a = res["ratio_mjx_one_core_to_c_numpy_aero"]["2"]
    assert a == one / res["c_numpy_aero_steps_per_s_at"]["2"]


def test_the_step_flops_are_counted():
    """XLA's flop count of one population step (the roofline's numerator), per member: the same
    at batch 2 as the bench README's batch-1000 figure within a factor 2 (58,338)."""
    import jax

    from mjx_bird.bench.roofline import step_flops
    from mjx_bird.bench.run import make_population
    from mjx_bird.physics import model

    bird = model.build().bird
    states, params = jax.device_put(make_population(bird, 2), jax.local_devices()[0])
    assert 3e4 < step_flops(bird, states, params) < 1.2e5


def test_the_core_peak_is_read_from_cpuinfo(tmp_path):
    from mjx_bird.bench.roofline import cpu_peak

    f = tmp_path / "cpuinfo"
    f.write_text("processor\t: 0\ncpu MHz\t\t: 2500.000\nflags\t\t: fpu sse avx avx2 fma\n")
    p = cpu_peak(str(f))
    assert p["float32_lanes"] == 8 and p["flops_per_cycle"] == 32
    assert p["peak_flops_per_s"] == 32 * 2.5e9
    f.write_text("cpu MHz\t: 1000\nflags\t: sse avx512f fma\n")
    assert cpu_peak(str(f))["peak_flops_per_s"] == 64 * 1e9
    f.write_text("flags\t: sse\n")
    assert cpu_peak(str(f)) == {}


def test_the_c_peers_step_the_flight_model():
    """The rollout peer steps every vehicle as C MuJoCo's own mj_step does; the NumPy-aero peer
    flies the same first step as mj_step with the reference aerodynamics set beforehand."""
    import mujoco
    import numpy as np

    from mjx_bird.bench.peers import CNumpyAero, CRollout, start_states
    from mjx_bird.physics import model
    from mjx_bird.physics.aero import paper_numpy as numpy_aero

    c = model.build()
    mj = c.mj
    states = start_states(mj, 3)
    with CRollout(mj, 3, 5, nthread=2) as r:
        out = r.run().copy()
    d = mujoco.MjData(mj)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    for i in range(3):
        mujoco.mj_setState(mj, d, states[i], spec)
        mujoco.mj_step(mj, d, nstep=5)
        final = np.empty_like(states[i])
        mujoco.mj_getState(mj, d, final, spec)
        np.testing.assert_array_equal(out[i, -1], final)
    peer = CNumpyAero(mj, c.bird.morph, c.bird.physics.air_density, 1)
    qpos = peer.run()
    mujoco.mj_setState(mj, d, states[0], spec)
    mujoco.mj_forward(mj, d)
    d.xfrc_applied[:] = numpy_aero.aero(mj, d, c.bird.morph, c.bird.physics.air_density)[3]
    mujoco.mj_step(mj, d)
    np.testing.assert_array_equal(qpos, d.qpos)


def test_bench_rejects_bad_settings(capsys):
    assert cli.main(["bench", "--batches", "0"]) == 2
    assert "--batches" in capsys.readouterr().err
