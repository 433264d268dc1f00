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
        "--ga-generations",
        "1",
        "--ga-degrees",
        "1",
        "--ga-horizon",
        "2",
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
    # the GA measured as it runs: 1 degree of 1 generation at P = 2 is 2 + 2 evaluations
    assert res["ga_evaluations_per_s"] > 0 and res["compile_s"]["ga_degree"] > 0
    assert res["ga_paper_wingbeat_projected_from_ga_s"] == 3.6e7 / res["ga_evaluations_per_s"]
    assert res["population_devices"]["2"] >= 1
    g = res["ga_to_population_one_device"]
    assert g["literal_ratio"] > 0 and g["horizon_ratio"] > 0


def test_bench_rejects_bad_settings(capsys):
    assert cli.main(["bench", "--batches", "0"]) == 2
    assert "--batches" in capsys.readouterr().err
