"""``mjx-bird sweep``: the cases of a spec, a run stopped after its first chunk and resumed gives
the table of an uninterrupted run, nothing is recomputed, and a bad spec is one line, exit 2.

The runs are in-process (``cli.main``), so they share one compiled program: 64 cases of 0.5 s,
4 chunks of 16, one path."""

from __future__ import annotations

import json
import math

import pytest

from mjx_bird import cli
from mjx_bird.studies import sweep

SPEC = {
    "seconds": 0.5,
    "chunk_size": 16,
    "parameters": {
        "start_speed": [0.0, 4.0, 6.0, 8.0],
        "delta_trim": {"low": 0.33, "high": 0.45, "num": 4},
        "k_psi": [0.4, 0.6],
        "lookahead": [12.0, 17.28],
    },
}
N_CASES, N_CHUNKS = 64, 4


def _write(tmp_path, obj, name="spec.json"):
    p = tmp_path / name
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return str(p)


def _sweep(spec, out, *extra):
    return cli.main(["sweep", "--spec", spec, "--out", str(out), "--quiet", *extra])


def _summary(out):
    return json.loads((out / "summary.json").read_text())


def test_grid_cases_and_chunks(tmp_path):
    spec = sweep.load_spec(_write(tmp_path, SPEC))
    table = sweep.cases(spec)
    assert len(table) == N_CASES
    assert table[0] == {"start_speed": 0.0, "delta_trim": 0.33, "k_psi": 0.4, "lookahead": 12.0}
    assert table[1]["lookahead"] == 17.28  # the last parameter varies fastest
    chunks = sweep.plan(spec, table)
    assert [c.case_ids for c in chunks] == [tuple(range(k, k + 16)) for k in range(0, 64, 16)]


def test_random_cases_are_seeded_and_grouped_by_path(tmp_path):
    obj = {
        "sample": "random",
        "samples": 40,
        "seed": 3,
        "chunk_size": 8,
        "parameters": {"k_v": {"low": 0.1, "high": 0.2}, "path": ["straight_climb", "turn_left"]},
    }
    spec = sweep.load_spec(_write(tmp_path, obj))
    a, b = sweep.cases(spec), sweep.cases(spec)
    assert a == b and len(a) == 40
    assert all(0.1 <= c["k_v"] <= 0.2 for c in a)
    other = sweep.cases(sweep.load_spec(_write(tmp_path, {**obj, "seed": 4}, "other.json")))
    assert other != a
    for c in sweep.plan(spec, a):  # every chunk one path, at most chunk_size cases
        assert len(c.case_ids) <= 8 and {a[i]["path"] for i in c.case_ids} == {c.path}


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """An uninterrupted sweep, and one stopped after its first chunk then resumed."""
    tmp = tmp_path_factory.mktemp("sweep")
    spec = _write(tmp, SPEC)
    full, part = tmp / "full", tmp / "part"
    assert _sweep(spec, full) == 0
    assert _sweep(spec, part, "--max-chunks", "1") == 0
    stopped = sorted(p.name for p in part.iterdir() if not p.name.startswith("."))
    first = part / "chunk_00000.json"
    before = (first.stat().st_mtime_ns, first.stat().st_ino, first.read_bytes())
    assert _sweep(spec, part) == 0
    after = (first.stat().st_mtime_ns, first.stat().st_ino, first.read_bytes())
    return {"spec": spec, "full": full, "part": part, "stopped": stopped, "first": (before, after)}


def test_resumed_sweep_gives_the_uninterrupted_table(runs):
    full, part = runs["full"], runs["part"]
    assert runs["stopped"] == ["chunk_00000.json", "sweep.json"]  # no table before the end
    for name in ("results.csv", "results.json"):
        assert (part / name).read_bytes() == (full / name).read_bytes(), name


def test_resume_recomputes_nothing(runs):
    before, after = runs["first"]
    assert before == after  # the first chunk's file was not written again
    s = _summary(runs["part"])
    assert (s["chunks_reused"], s["chunks_computed"], s["complete"]) == (1, N_CHUNKS - 1, True)
    assert _summary(runs["full"])["chunks_computed"] == N_CHUNKS
    # a finished sweep run again: every chunk reused, the same table
    table = (runs["full"] / "results.csv").read_bytes()
    assert _sweep(runs["spec"], runs["full"]) == 0
    assert _summary(runs["full"])["chunks_computed"] == 0
    assert (runs["full"] / "results.csv").read_bytes() == table


def test_results_have_one_row_per_case_with_its_measures(runs):
    rows = json.loads((runs["full"] / "results.json").read_text())
    assert [r["case"] for r in rows] == list(range(N_CASES))
    header = (runs["full"] / "results.csv").read_text().splitlines()[0].split(",")
    assert header == ["case", *SPEC["parameters"], *sweep.MEASURES]
    for r in rows:
        assert r["diverged"] is False and r["fail_reason"] == ""
        assert math.isclose(r["flight_time_s"], 0.5, abs_tol=2e-3)
        assert 0.0 < r["mean_error_3d_m"] <= r["max_error_3d_m"] < 5.0
        assert r["final_altitude_m"] < 10.5 and r["distance_m"] >= 0.0
    # released faster, the vehicle flies farther in the same 0.5 s
    by_speed = {v: [r["distance_m"] for r in rows if r["start_speed"] == v] for v in (0.0, 8.0)}
    assert min(by_speed[8.0]) > max(by_speed[0.0])
    files = set(_summary(runs["full"])["files"])
    assert {"sweep.json", "results.csv", "results.json", "summary.json"} <= files
    assert {f"chunk_{i:05d}.json" for i in range(N_CHUNKS)} <= files


def test_another_spec_in_the_same_folder_is_refused(runs, tmp_path, capsys):
    other = _write(tmp_path, {**SPEC, "seconds": 0.25})
    assert _sweep(other, runs["part"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "another spec" in err[0]


@pytest.mark.parametrize(
    "spec, match",
    [
        ('{"parameters": {"k_v": [0.1]', "not valid JSON"),
        ([1, 2], "must be a JSON object"),
        ({"parameters": {"k_vv": [0.1]}}, "unknown parameter 'k_vv'"),
        ({"parameters": {"k_v": [0.1, "x"]}}, r"parameters.k_v\[1\] must be a number"),
        ({"parameters": {"k_v": []}}, "empty list"),
        ({"parameters": {"k_v": {"low": 0.2, "high": 0.1, "num": 3}}}, "above high"),
        ({"parameters": {"k_v": {"low": 0.1, "high": 0.2}}}, "needs low, high and num"),
        ({"parameters": {"start_speed": [-1.0]}}, r"start_speed\[0\] must be in"),
        ({"parameters": {"path": ["no_such_path"]}}, "neither a built-in path"),
        ({"parameters": {"k_v": [0.1]}, "seconds": 0}, "seconds must be in"),
        ({"parameters": {"k_v": [0.1]}, "sample": "random"}, "samples must be a number"),
        ({"parameters": {"k_v": [0.1]}, "chunks": 3}, "unknown key 'chunks'"),
        ({"parameters": {}}, "at least one parameter"),
    ],
)
def test_bad_spec_is_one_line_and_exit_2(tmp_path, capsys, spec, match):
    import re

    out = tmp_path / "out"
    assert _sweep(_write(tmp_path, spec), out) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mjx-bird sweep: error: "), err
    assert re.search(match, err[0]), err[0]
    assert not out.exists()  # refused before any folder is made


def test_missing_spec_file_exits_2(tmp_path, capsys):
    assert _sweep(str(tmp_path / "none.json"), tmp_path / "out") == 2
    assert "does not exist" in capsys.readouterr().err
