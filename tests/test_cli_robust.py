"""Output folders under stress: a lock per --out, --overwrite that never takes a run's inputs or
files of no mjx-bird run, reruns that fail leaving the folder as it was. Every flight stubbed:
seconds, not minutes."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import textwrap
from types import SimpleNamespace

import numpy as np
import pytest
from records import fake_record

from mjx_bird import cli
from mjx_bird.cli import common
from mjx_bird.io import runfolder

BIRD = SimpleNamespace(morph=SimpleNamespace(perch_height=10.0), dt=0.01)


class Built(BaseException):
    """Raised in place of building the model: the input got past every validation."""


@pytest.fixture
def no_build(monkeypatch):
    def refuse(*args, **kwargs):
        raise Built

    for mod in ("fly", "track", "info"):
        monkeypatch.setattr(f"mjx_bird.cli.{mod}.build_model", refuse)
    monkeypatch.setattr(common, "build_model", refuse)
    monkeypatch.setattr("mjx_bird.physics.model.build", refuse)


@pytest.fixture(scope="module")
def model_xml():
    from mjx_bird.physics import model

    return model.compile_mj()


def run_cli(argv, capsys):
    try:
        rc = cli.main(argv)
    except SystemExit as e:
        rc = e.code
    return rc, capsys.readouterr().err


def one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if "error:" in line]
    assert len(lines) == 1, err
    assert "Traceback" not in err and "unexpected" not in err, err
    return lines[0]


def snapshot(folder) -> dict:
    """name -> bytes of every plain file in ``folder`` (hidden ones too)."""
    return {
        n: open(os.path.join(folder, n), "rb").read()
        for n in sorted(os.listdir(folder))
        if os.path.isfile(os.path.join(folder, n))
    }


# ---------------------------------------------------------------------------------------------
# 1. A lock on every output folder
# ---------------------------------------------------------------------------------------------


def test_a_second_run_into_a_locked_folder_is_refused_naming_the_pid(tmp_path, capsys, no_build):
    out = tmp_path / "o"
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            textwrap.dedent(
                f"""
                import sys, time
                from mjx_bird.io.runfolder import RunFolder
                f = RunFolder({str(out)!r}, "fly")
                print("held", flush=True)
                sys.stdin.read()
                """
            ),
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": os.getcwd()},
    )
    try:
        assert holder.stdout.readline().strip() == "held"
        rc, err = run_cli(["fly", "--seconds", "2", "--out", str(out)], capsys)
        line = one_error_line(err)
        assert rc == 2 and f"pid {holder.pid}" in line and "in use" in line
    finally:
        holder.stdin.close()
        holder.wait(30)
    # the holder ended: its lock is free again
    with pytest.raises(Built):
        cli.main(["fly", "--seconds", "2", "--out", str(out)])


def test_a_lock_held_in_this_process_refuses_a_second_run(tmp_path, capsys, no_build):
    out = str(tmp_path / "o")
    first = runfolder.RunFolder(out, "fly")
    rc, err = run_cli(["track", "--path", "straight_climb", "--out", out], capsys)
    assert rc == 2 and f"pid {os.getpid()}" in one_error_line(err)
    first.abort()
    with pytest.raises(Built):
        cli.main(["fly", "--seconds", "2", "--out", out])
    assert not os.path.exists(os.path.join(out, runfolder.LOCK_NAME))  # released at exit


def test_a_stale_lock_of_a_dead_process_is_taken_over(tmp_path, no_build):
    out = tmp_path / "o"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (out / runfolder.LOCK_NAME).write_text(f"{dead.pid}\n")
    with pytest.raises(Built):
        cli.main(["fly", "--seconds", "2", "--out", str(out)])
    assert os.listdir(out) == []


# ---------------------------------------------------------------------------------------------
# 2. --overwrite removes only what an mjx_bird manifest lists, never a run's inputs
# ---------------------------------------------------------------------------------------------


def test_render_into_its_record_s_folder_never_removes_its_inputs(tmp_path, capsys, model_xml):
    mj, xml = model_xml
    f = fake_record(tmp_path / "f", mj, xml)
    (tmp_path / "f" / "trajectory.csv").write_text("t\n0\n")
    files = ["model.xml", "record.npz", "summary.json", "trajectory.csv"]
    (tmp_path / "f" / "summary.json").write_text(json.dumps({"command": "fly", "files": files}))
    before = snapshot(f)
    argv = ["render", "--record", os.path.join(f, "record.npz"), "--out", f, "--overwrite"]
    rc, err = run_cli(argv + ["--no-video"], capsys)
    assert rc == 2 and "record.npz" in one_error_line(err)
    assert snapshot(f) == before


def test_overwrite_keeps_the_files_a_foreign_manifest_lists(tmp_path, capsys, no_build):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "summary.json").write_text(json.dumps({"command": "build", "files": ["notes.txt"]}))
    rc, err = run_cli(["fly", "--seconds", "2", "--out", str(out)], capsys)
    assert rc == 2 and "files of no mjx-bird run" in one_error_line(err)
    before = snapshot(out)
    for argv in (["fly", "--seconds", "2"], ["ga", "--wingbeats", "1"]):  # ga: its own check
        rc, err = run_cli([*argv, "--out", str(out), "--overwrite"], capsys)
        line = one_error_line(err)
        assert rc == 2 and "would replace (summary.json)" in line, line
        assert snapshot(out) == before  # the user's summary.json is not replaced either
    (out / "summary.json").unlink()
    folder = runfolder.RunFolder(str(out), "fly", overwrite=True)  # nothing of theirs replaced
    open(folder.file("trajectory.csv"), "w").write("t\n")
    folder.finish({})
    assert (out / "notes.txt").read_text() == "mine"
    # a manifest of ours lists only its command's known outputs: notes.txt is never one
    (out / "summary.json").write_text(
        json.dumps({"command": "fly", "files": ["notes.txt", "trajectory.csv"]})
    )
    assert runfolder.read_manifest(str(out)) == ("fly", ["trajectory.csv"])
    folder = runfolder.RunFolder(str(out), "track", overwrite=True)
    folder.finish({})
    assert sorted(os.listdir(out)) == ["notes.txt", "summary.json"]


# ---------------------------------------------------------------------------------------------
# 3. A failed rerun leaves the folder as it was
# ---------------------------------------------------------------------------------------------


def test_a_rerun_failing_while_writing_leaves_the_folder_as_it_was(tmp_path, capsys, monkeypatch):
    from mjx_bird.io import writers
    from mjx_bird.runs import flight

    out = tmp_path / "o"
    out.mkdir()
    for name in ("trajectory.csv", "record.npz", "model.xml"):
        (out / name).write_text(f"old {name}")
    files = ["model.xml", "record.npz", "summary.json", "trajectory.csv"]
    (out / "summary.json").write_text(json.dumps({"command": "fly", "files": files}))
    before = snapshot(out)

    def full_disk(path, **arrays):
        raise OSError(28, "No space left on device")

    def fake_fly(bird, seconds=60.0, out_dir=None, **kw):
        writers.write_text(out_dir.file("trajectory.csv"), "new")
        writers.write_npz(out_dir.file("record.npz"), {"time": np.zeros(3)})

    monkeypatch.setattr("mjx_bird.cli.fly.build_model", lambda args: SimpleNamespace(bird=BIRD))
    monkeypatch.setattr(flight, "fly", fake_fly)
    monkeypatch.setattr(writers.np, "savez_compressed", full_disk)
    rc, err = run_cli(["fly", "--seconds", "2", "--out", str(out), "--quiet"], capsys)
    line = one_error_line(err)
    assert rc == 4 and "Errno" not in err, err
    assert line.endswith(
        f"cannot write {out}/record.npz (No space left on device); {out}/ is left as it was"
    )
    assert snapshot(out) == before and sorted(os.listdir(out)) == sorted(before)


def test_a_rerun_that_finishes_replaces_every_file(tmp_path):
    out = tmp_path / "o"
    folder = runfolder.RunFolder(str(out), "fly")
    np.savez(folder.file("record.npz"), a=np.zeros(2))
    assert os.listdir(out) != ["record.npz"]  # staged, not in place yet
    folder.finish({"n": 1})
    assert sorted(os.listdir(out)) == ["record.npz", "summary.json"]


# ---------------------------------------------------------------------------------------------
# 4. Every bad file or value: one line naming the file and the key or row, exit 2
# ---------------------------------------------------------------------------------------------

DEEP = "[" * 100_000 + "]" * 100_000


def ga_settings(**change) -> dict:
    from mjx_bird.cli.ga import DEFAULTS

    return {**DEFAULTS, **change}


def write(path, content) -> str:
    os.makedirs(os.path.dirname(str(path)), exist_ok=True)
    mode = "wb" if isinstance(content, bytes) else "w"
    with open(path, mode) as f:
        f.write(content)
    return str(path)


def _ga_folder(tmp, settings_text, checkpoint=None) -> str:
    d = tmp / "ga"
    write(d / "settings.json", settings_text)
    if checkpoint is not None:
        np.savez(d / "checkpoint.npz", **checkpoint)
    return str(d)


@pytest.mark.parametrize(
    "case, match",
    [
        ("settings_list", "settings.json: the GA settings must be a JSON object"),
        ("settings_deep", "nested 100000 deep, more than the 64"),
        ("settings_four", 'settings.json: population must be an integer, got "four"'),
        ("settings_bool", "settings.json: population must be an integer, got true"),
        ("settings_choice", "settings.json: score must be one of"),
        ("fingerprint_list", "its fingerprint is a JSON list"),
        ("checkpoint_npy", "not a readable GA checkpoint"),
    ],
)
def test_a_broken_ga_folder_is_one_line_exit_2(tmp_path, capsys, no_build, case, match):
    good = json.dumps(ga_settings())
    ckpt = {"fingerprint": np.asarray("[1, 2]"), "degree": np.asarray(3), "fitness": np.zeros(9)}
    folder = {
        "settings_list": lambda: _ga_folder(tmp_path, "[1, 2]"),
        "settings_deep": lambda: _ga_folder(tmp_path, DEEP),
        "settings_four": lambda: _ga_folder(tmp_path, json.dumps(ga_settings(population="four"))),
        "settings_bool": lambda: _ga_folder(tmp_path, json.dumps(ga_settings(population=True))),
        "settings_choice": lambda: _ga_folder(tmp_path, json.dumps(ga_settings(score="best"))),
        "fingerprint_list": lambda: _ga_folder(tmp_path, good, ckpt),
        "checkpoint_npy": lambda: _ga_folder(tmp_path, good),
    }[case]()
    if case == "checkpoint_npy":
        np.save(os.path.join(folder, "c.npy"), np.zeros(3))
        os.replace(os.path.join(folder, "c.npy"), os.path.join(folder, "checkpoint.npz"))
    rc, err = run_cli(["ga", "--resume", folder, "--no-progress"], capsys)
    assert rc == 2 and match in one_error_line(err), err


def test_a_ga_start_state_of_the_wrong_shape_is_refused(tmp_path):
    from mjx_bird.runs import ga_runs

    bird = SimpleNamespace(mx=SimpleNamespace(nq=22, nv=21))
    bad = {
        "qpos2d": dict(qpos=np.zeros((2, 22)), qvel=np.zeros(21)),
        "theta3": dict(qpos=np.zeros(22), qvel=np.zeros(21), theta=np.zeros(3)),
        "nan": dict(qpos=np.full(22, np.nan), qvel=np.zeros(21)),
        "text": dict(qpos=np.array(["a"] * 22), qvel=np.zeros(21)),
        "missing": dict(qpos=np.zeros(22)),
    }
    for name, arrays in bad.items():
        np.savez(tmp_path / f"{name}.npz", **arrays)
        with pytest.raises(ValueError, match=rf"--start {tmp_path}/{name}.npz: "):
            ga_runs.start_state(bird, str(tmp_path / f"{name}.npz"))


@pytest.mark.parametrize(
    "content, match",
    [
        ("x,y,z\n1,2,3\nnan,2,3\n", "row 3 column x = 'nan' is not a number"),
        ("1,2,3\n4,5\n", "row 2 has 2 fields"),
        ("1,2,3\n1_00,5,6\n", "row 2 column x = '1_00' is not a number"),
        ("1,2,3\n1e9,5,6\n", "row 2 column x = 1e+09 is not a finite number within"),
        ("", "need an (n, 3) array"),
    ],
)
def test_bad_ga_waypoints_name_the_file_and_row(tmp_path, content, match):
    from mjx_bird.runs import ga_runs

    f = write(tmp_path / "w.csv", content)
    with pytest.raises(ValueError, match=re_escape(f"--waypoints {f}: ") + ".*" + re_escape(match)):
        ga_runs.load_waypoints(f)


def re_escape(text: str) -> str:
    import re

    return re.escape(text)


def test_ga_out_a_file_is_an_output_error(tmp_path, capsys, no_build):
    f = write(tmp_path / "file", "x")
    rc, err = run_cli(["ga", "--out", f], capsys)
    assert rc == 4 and "exists and is not a folder" in one_error_line(err)


def test_a_ga_run_that_failed_before_its_first_checkpoint_does_not_block_its_rerun(tmp_path):
    from mjx_bird.cli import ga

    out = tmp_path / "g"
    write(out / "settings.json", json.dumps(ga_settings()))
    ga._check_out(str(out), False, ga_settings())  # its own leftover: no refusal
    with pytest.raises(ValueError, match="holds another GA run"):
        ga._check_out(str(out), False, ga_settings(population=8))


@pytest.mark.parametrize("flag", ["--air", "--spec", "--plan"])
@pytest.mark.parametrize(
    "content, match",
    [
        (DEEP, "nested 100000 deep, more than the 64 allowed"),
        ('{"a": 1, "a": 2}', "the key 'a' appears twice"),
        ("[1e400]", "[0] is 1e400; every number must be finite"),
        ("[NaN]", "[0] is NaN; every number must be finite"),
        ("[1e39]", "outside the range of float32 numbers"),
        (b"\xff\xfe[]", "not a UTF-8 text file"),
    ],
)
def test_bad_json_inputs_are_one_line_exit_2(tmp_path, capsys, no_build, flag, content, match):
    f = write(tmp_path / "in.json", content)
    argv = {
        "--air": ["fly", "--seconds", "1", "--air", f],
        "--spec": ["sweep", "--spec", f],
        "--plan": ["land", "--target", "300", "0", "0", "--plan", f],
    }[flag]
    rc, err = run_cli([*argv, "--out", str(tmp_path / "o")], capsys)
    line = one_error_line(err)
    assert rc == 2 and match in line and f in line, line
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "spec, match",
    [
        ('{"parameters": {"k_v": [0.1]}, "sample": "random", "samples": Infinity}', "samples is"),
        ('{"parameters": {"k_v": [0.1]}, "chunk_size": 1e400}', "chunk_size is 1e400"),
        ('{"parameters": {"k_v": [NaN]}}', "parameters.k_v[0] is NaN"),
        ('{"parameters": {"k_v": [1e308]}}', "parameters.k_v[0] = 1e+308 is outside the range"),
        ('{"parameters": {"k_v": [true]}}', "parameters.k_v[0] must be a number, got true"),
    ],
)
def test_bad_sweep_numbers_name_the_key(tmp_path, capsys, spec, match):
    f = write(tmp_path / "s.json", spec)
    rc, err = run_cli(["sweep", "--spec", f, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and match in one_error_line(err)


@pytest.mark.parametrize(
    "kind, match",
    [
        ("fifo", "not a regular file"),
        ("devfull", "not a regular file"),
        ("folder", "is a folder"),
    ],
)
@pytest.mark.parametrize("flag", ["--air", "--spec", "--plan", "--path", "--record"])
def test_special_files_are_refused_without_being_read(
    tmp_path, capsys, no_build, kind, match, flag
):
    f = {"fifo": str(tmp_path / "fifo"), "devfull": "/dev/full", "folder": str(tmp_path / "d")}[
        kind
    ]
    if kind == "fifo":
        os.mkfifo(f)
    if kind == "folder":
        os.mkdir(f)
        if flag == "--record":
            pytest.skip("a folder is a record's folder")
    argv = {
        "--air": ["fly", "--seconds", "1", "--air", f],
        "--spec": ["sweep", "--spec", f],
        "--plan": ["land", "--target", "300", "0", "0", "--plan", f],
        "--path": ["track", "--path", f],
        "--record": ["render", "--record", f, "--no-video"],
    }[flag]
    rc, err = run_cli([*argv, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and match in one_error_line(err)


@pytest.mark.parametrize(
    "content, match",
    [
        ("x,y,z,z\n100,0,10,1\n110,0,10,1\n", "names column 'z' twice"),
        ("x,y,z\n1_00,0,10\n110,0,10\n", "row 1 column x = '1_00' is not a number"),
        ("x,y,z\n0x10,0,10\n110,0,10\n", "row 1 column x = '0x10' is not a number"),
        ("x,y,z\ninf,0,10\n110,0,10\n", "row 1 column x = 'inf' is not a number"),
    ],
)
def test_path_files_are_read_strictly(tmp_path, capsys, no_build, content, match):
    f = write(tmp_path / "p.csv", content)
    rc, err = run_cli(["track", "--path", f, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and match in one_error_line(err)


def test_a_misspelt_built_in_path_lists_the_built_in_names(capsys, no_build, tmp_path):
    rc, err = run_cli(["track", "--path", "Straight_Climb", "--out", str(tmp_path / "o")], capsys)
    line = one_error_line(err)
    assert rc == 2 and "straight_climb, turn_right, turn_left, combined" in line
    assert "did you mean straight_climb" in line


def test_booleans_in_the_air_are_not_numbers(tmp_path, capsys, no_build):
    f = write(tmp_path / "a.json", '{"steady": [true, 0, 0]}')
    rc, err = run_cli(["fly", "--seconds", "1", "--air", f, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and f"{f}: steady[0] is true, not a number" in one_error_line(err)


@pytest.mark.parametrize(
    "argv, match",
    [
        (["fly", "--seconds", "1_0"], "--seconds must be a number, got '1_0'"),
        (["fly", "--wind", "1_0,0,0"], "--wind must be VX,VY,VZ"),
        (["ga", "--population", "1_0"], "--population must be an integer, got '1_0'"),
        (["ga", "--tolerance", "nan"], "--tolerance must be a finite number"),
        (["bench", "--cosine-seconds", "nan"], "--cosine-seconds must be in (0, 3600]"),
        (["bench", "--reps", "0"], "--reps must be in (0, 1000]"),
        (["bench", "--batches", "1_0"], "--batches must be comma-separated integers"),
        (["render", "--record", "r", "--fps", "0x10"], "--fps must be a number"),
    ],
)
def test_command_line_numbers_are_read_strictly(argv, match, capsys, no_build):
    rc, err = run_cli(argv, capsys)
    assert rc == 2 and match in one_error_line(err)


@pytest.mark.parametrize("case", ["no_theta", "xfrc_rank", "npy", "bad_xml", "com_shape"])
def test_a_broken_record_is_one_line_naming_the_file(tmp_path, capsys, model_xml, case):
    mj, xml = model_xml
    f = fake_record(
        tmp_path / "r",
        mj,
        xml,
        **{
            "xfrc_rank": dict(xfrc_applied=np.zeros((5, 6))),
            "com_shape": dict(com=np.zeros(5)),
        }.get(case, {}),
    )
    rec = os.path.join(f, "record.npz")
    if case == "no_theta":
        z = dict(np.load(rec))
        z.pop("theta")
        np.savez(rec, **z)
    elif case == "npy":
        np.save(os.path.join(f, "x.npy"), np.zeros(3))
        os.replace(os.path.join(f, "x.npy"), rec)
    elif case == "bad_xml":
        write(os.path.join(f, "model.xml"), "<mujoco><worldbody>")
    match = {
        "no_theta": "record lacks ['theta']",
        "xfrc_rank": "'xfrc_applied' has shape (5, 6), expected (5, 11, 6)",
        "npy": "a single .npy array, not an .npz archive",
        "bad_xml": "model.xml: not a MuJoCo model",
        "com_shape": "'com' has shape (5,), expected (5, 3)",
    }[case]
    rc, err = run_cli(
        ["render", "--record", rec, "--no-video", "--out", str(tmp_path / "o")], capsys
    )
    line = one_error_line(err)
    assert rc == 2 and match in line and f in line, line


@pytest.mark.parametrize(
    "out, code, match",
    [
        ("", 2, "--out must name a folder, got ''"),
        ("loop", 4, "a loop of symbolic links"),
        ("dangling", 4, "which does not exist"),
        ("/proc/self", 4, "is not writable"),
        ("file", 4, "exists and is not a folder"),
    ],
)
def test_bad_output_folders_are_one_line(tmp_path, capsys, no_build, out, code, match):
    if out == "loop":
        os.symlink(tmp_path / "loop2", tmp_path / "loop")
        os.symlink(tmp_path / "loop", tmp_path / "loop2")
    elif out == "dangling":
        os.symlink(tmp_path / "nowhere", tmp_path / "dangling")
    elif out == "file":
        write(tmp_path / "file", "x")
    path = out if out in ("", "/proc/self") else str(tmp_path / out)
    rc, err = run_cli(["fly", "--seconds", "1", "--out", path], capsys)
    line = one_error_line(err)
    assert rc == code and match in line and "Errno" not in line, line


def test_a_folder_as_a_plan_is_bad_input(tmp_path, capsys, no_build):
    rc, err = run_cli(["land", "--target", "300", "0", "0", "--plan", str(tmp_path)], capsys)
    assert rc == 2 and "is a folder" in one_error_line(err)


def test_a_closed_stdout_is_not_an_error():
    env = {**os.environ, "PYTHONPATH": os.getcwd(), "MUJOCO_GL": "egl"}
    p = subprocess.Popen(
        [sys.executable, "-m", "mjx_bird.cli", "info"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )
    p.stdout.read(10)
    p.stdout.close()  # as `mjx-bird info | head -c 10` does
    err = p.stderr.read().decode()
    assert p.wait(120) == 0 and "error" not in err.lower(), err


# ---------------------------------------------------------------------------------------------
# 5. A crash is an outcome of the flight: its record up to the crash, crashed: true, exit 5
# ---------------------------------------------------------------------------------------------


def _ground_state(t: float):
    from mjx_bird.physics import sim

    return SimpleNamespace(fail=np.int32(sim.FAIL_GROUND), fail_time=np.float32(t))


def test_check_flight_keeps_the_steps_up_to_the_crash():
    from mjx_bird.physics import sim

    n = 10
    records = {"time": np.arange(n, dtype=np.float32) * 0.1, "com": np.ones((n, 3)) * [1, 2, 3]}
    with pytest.raises(sim.SimulationCrashed) as e:
        sim.check_flight(_ground_state(0.4), records, "fly")
    c = e.value
    assert len(c.records["time"]) == 5 and c.records["time"][-1] == np.float32(0.4)
    assert c.time == pytest.approx(0.4) and c.place == (1.0, 2.0, 3.0)
    assert "below the ground" in c.reason
    text = str(c)
    assert "crashed at t = 0.40 s at x = 1.0 m, y = 2.0 m" in text
    assert "diverged" not in text and "timestep" not in text and "gains" not in text


def test_a_numerical_fault_keeps_the_diverged_advice():
    from mjx_bird.physics import sim

    state = SimpleNamespace(fail=np.int32(sim.FAIL_QVEL), fail_time=np.float32(0.3))
    with pytest.raises(sim.SimulationDiverged) as e:
        sim.check_flight(state, {"time": np.zeros(3)}, "fly")
    assert not isinstance(e.value, sim.SimulationCrashed)
    assert "diverged at t = 0.3000 s" in str(e.value) and "timestep" in str(e.value)


def test_a_diverged_flight_keeps_its_steps_up_to_the_failure():
    """A numerical fault of a single flight carries its records as a crash does (up to the
    first step at or after the failure's time), with its time and reason."""
    from mjx_bird.physics import sim

    n = 10
    records = {"time": np.arange(n, dtype=np.float32) * 0.1, "com": np.ones((n, 3)) * [4, 5, 6]}
    state = SimpleNamespace(fail=np.int32(sim.FAIL_NAN), fail_time=np.float32(0.6))
    with pytest.raises(sim.SimulationDiverged) as e:
        sim.check_flight(state, records, "fly")
    d = e.value
    assert not isinstance(d, sim.SimulationCrashed)
    assert len(d.records["time"]) == 7 and d.records["time"][-1] == np.float32(0.6)
    assert d.time == pytest.approx(0.6) and d.place == (4.0, 5.0, 6.0)
    assert d.reason == sim.FAIL_REASON[sim.FAIL_NAN]
    assert "diverged at t = 0.6000 s" in str(d)


def test_a_batch_that_crashed_says_crashed_without_numerical_advice():
    from mjx_bird.physics import sim

    batch = SimpleNamespace(
        fail=np.asarray([0, sim.FAIL_GROUND], np.int32), fail_time=np.asarray([np.nan, 1.5])
    )
    with pytest.raises(sim.SimulationCrashed, match=r"crashed at t = 1\.5000 s") as e:
        sim.check(batch, "population")
    assert "timestep" not in str(e.value) and e.value.records is None


@pytest.fixture
def crashing_flight(monkeypatch, model_xml):
    """sim.simulate stubbed: a flight of 12 steps whose mass centre goes below the ground at
    step 7 (sim.check_flight does the rest, as after a real flight)."""
    from mjx_bird.physics import sim
    from mjx_bird.runs import flight

    mj, _ = model_xml

    def fake_simulate(bird, state, controller, cstate, seconds, **kw):
        n = 12
        rec = {
            "time": (np.arange(n) * bird.dt).astype(np.float32),
            "qpos": np.tile(mj.qpos0, (n, 1)).astype(np.float32),
            "qvel": np.zeros((n, mj.nv), np.float32),
            "ctrl": np.zeros((n, mj.nu), np.float32),
            "xfrc_applied": np.zeros((n, mj.nbody, 6), np.float32),
            "q_d": np.zeros((n, 15), np.float32),
            "theta": np.zeros(n, np.float32),
            "com": np.column_stack([np.arange(n), np.zeros(n), 10.0 - np.arange(n)]),
        }
        crash = SimpleNamespace(fail=np.int32(sim.FAIL_GROUND), fail_time=rec["time"][7])
        sim.check_flight(crash, rec, kw.get("desc", "flight"))

    monkeypatch.setattr(flight.sim, "simulate", fake_simulate)
    return fake_simulate


def test_a_flight_that_crashes_writes_its_record_and_exits_5(tmp_path, capsys, crashing_flight):
    from mjx_bird.io import record

    out = tmp_path / "o"
    rc, err = run_cli(["fly", "--seconds", "1", "--out", str(out), "--quiet"], capsys)
    line = one_error_line(err)
    assert rc == 5, err
    assert "fly crashed at t = " in line and "below the ground" in line
    assert f"the flight up to it is in {out}/ (summary.json crashed: true)" in line
    assert "diverged" not in line and "timestep" not in line
    s = json.loads((out / "summary.json").read_text())
    assert s["crashed"] is True and s["crash"]["reason"].startswith("the mass centre went below")
    assert s["crash"]["place_m"] == [7.0, 0.0, 3.0] and s["crash"]["time_s"] > 0
    assert sorted(s["files"]) == ["model.xml", "record.npz", "summary.json", "trajectory.csv"]
    rec, _ = record.load_record(str(out))  # a record render and ga can read
    assert len(rec["time"]) == 8


def test_a_tracked_flight_that_crashes_writes_its_outputs(tmp_path, capsys, crashing_flight):
    from mjx_bird.runs import tracking

    tracking.sim.simulate = crashing_flight  # the same module object as flight.sim
    out = tmp_path / "o"
    argv = ["track", "--path", "straight_climb", "--out", str(out), "--quiet", "--no-plot"]
    rc, err = run_cli(argv, capsys)
    assert rc == 5 and "track straight_climb crashed at t = " in one_error_line(err), err
    s = json.loads((out / "summary.json").read_text())
    assert s["crashed"] is True and "path.csv" in s["files"] and "record.npz" in s["files"]


# ---------------------------------------------------------------------------------------------
# 6. Interrupts: at any moment, ended within seconds, exit 130, the finished work kept
# ---------------------------------------------------------------------------------------------

#: A program that takes XLA seconds to compile (an unrolled loop): where the main thread sits
#: in C and Python runs no signal handler until the compile returns.
BIG_COMPILE = """
import os, signal, sys, time
import jax, jax.numpy as jnp
from mjx_bird import cli
from mjx_bird.cli import info
from mjx_bird.runtime import interrupts


def f(x):
    for i in range(3000):
        x = jnp.sin(x[::-1]) * 1.0001 + jnp.cos(x) * i
    return x


def run(args):
    lowered = jax.jit(f).lower(jnp.ones(1000))
    print("compiling", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    {compile}
    print(f"compiled in {{time.monotonic() - t0:.1f}} s", file=sys.stderr, flush=True)
    return 0


info.run = run
sys.argv = ["mjx-bird", "--no-cache", "info"]
sys.exit(cli.main())
"""


def _interrupt_child(script: str, signals: int = 1, after_s: float = 0.5, limit_s: float = 120):
    """Run ``script``, send ``signals`` SIGINTs ``after_s`` after it prints 'compiling';
    returns (exit code, seconds from the first signal to the exit, stderr)."""
    import signal
    import time

    env = {**os.environ, "PYTHONPATH": os.getcwd(), "MUJOCO_GL": "egl"}
    p = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE, text=True, env=env)
    lines = []
    try:
        for line in p.stderr:
            lines.append(line)
            if "compiling" in line:
                break
        time.sleep(after_s)
        t0 = time.monotonic()
        for _ in range(signals):
            p.send_signal(signal.SIGINT)
            time.sleep(0.3)
        lines += p.stderr.readlines()
        rc = p.wait(limit_s)
        return rc, time.monotonic() - t0, "".join(lines)
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_a_ctrl_c_during_a_compile_ends_the_run_at_once():
    script = BIG_COMPILE.format(compile="interrupts.call(lowered.compile)")
    rc, took, err = _interrupt_child(script, signals=3)
    assert rc == 130, err
    assert took < 3.0 + 0.6, (took, err)  # three signals 0.3 s apart, then at once
    line = one_error_line(err)
    assert line.startswith("mjx-bird info: error: interrupted") and "compiled in" not in err


STUCK_IN_C = """
import sys
import zlib

import numpy as np
from mjx_bird import cli
from mjx_bird.cli import info
from mjx_bird.runtime import interrupts


def run(args):
    data = np.random.default_rng(0).integers(0, 4, 10_000_000, dtype=np.uint8).tobytes()
    print("compiling", file=sys.stderr, flush=True)
    # seconds in one C call that lets other threads run (as an XLA compile or a wait on a
    # computation does) but runs no signal handler until it returns
    zlib.compress(data, 9)
    print("returned", file=sys.stderr, flush=True)
    return 0


info.run = run
interrupts.GRACE_S = 1.0
sys.argv = ["mjx-bird", "--no-cache", "info"]
sys.exit(cli.main())
"""


def test_a_run_stuck_in_c_is_ended_by_the_watchdog():
    rc, took, err = _interrupt_child(STUCK_IN_C)
    if "returned" in err:
        pytest.skip("the C call returned before the watchdog's second (a fast machine)")
    assert rc == 130, err
    assert took < 1.0 + 2.0, (took, err)
    assert "did not stop within 1 s" in one_error_line(err)


def test_later_signals_are_held_while_the_first_one_is_handled(monkeypatch):
    import signal
    import time

    from mjx_bird.runtime import interrupts

    monkeypatch.setattr(interrupts, "GRACE_S", 60.0)  # the watchdog must not end pytest
    # whatever the process had before (Python's default, or SIG_IGN in a pytest-xdist worker)
    before = signal.getsignal(signal.SIGINT)
    assert interrupts.install()
    try:
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(5)
        with interrupts.saving():  # the partial record being written: not cut short
            os.kill(os.getpid(), signal.SIGINT)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
        assert interrupts.requested()
    finally:
        interrupts.uninstall()
    assert signal.getsignal(signal.SIGINT) is before


def test_an_interrupt_swallowed_by_a_gc_callback_is_raised_again(monkeypatch, capsys):
    """The signal's KeyboardInterrupt raised inside a garbage-collector callback (JAX has one)
    is "ignored" by Python: it must still end the run, and print nothing."""
    import gc
    import signal
    import time

    from mjx_bird.runtime import interrupts

    def callback(phase, info):
        if phase == "start":
            gc.callbacks.remove(callback)
            os.kill(os.getpid(), signal.SIGINT)
            sum(range(10))  # bytecode: the handler runs here, inside the callback

    monkeypatch.setattr(interrupts, "GRACE_S", 60.0)
    hook = sys.unraisablehook
    assert interrupts.install()
    try:
        t0 = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            gc.callbacks.append(callback)
            gc.collect()
            time.sleep(5)
        assert time.monotonic() - t0 < 1.0
        assert interrupts._STATE["signals"] == 1
    finally:
        with contextlib.suppress(ValueError):
            gc.callbacks.remove(callback)
        interrupts.uninstall()
    assert "Exception ignored" not in capsys.readouterr().err
    assert sys.unraisablehook is hook


# ---------------------------------------------------------------------------------------------
# 7. Bounded work: a sweep estimates its memory and time and needs --force past fly's bounds
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec, match",
    [
        (
            {"parameters": {"k_v": [0.1]}, "steps_per_degree": 64, "seconds": 600},
            "needs 29.7 GiB of memory (limit 4 GiB, as fly's)",
        ),
        (
            {
                "parameters": {"k_v": {"low": 0, "high": 1}},
                "sample": "random",
                "samples": 1_000_000,
                "seconds": 600,
            },
            "1,000,000 cases x 324,000 steps is roughly 22,500 h of computing (limit 24 h)",
        ),
    ],
)
def test_a_sweep_past_the_bounds_needs_force(tmp_path, capsys, monkeypatch, spec, match):
    from mjx_bird.studies import sweep

    f = write(tmp_path / "s.json", json.dumps(spec))
    out = tmp_path / "o"
    rc, err = run_cli(["sweep", "--spec", f, "--out", str(out)], capsys)
    line = one_error_line(err)
    assert rc == 2 and match in line and "--force" in line, line
    assert not out.exists()

    def stop(*args, **kwargs):
        raise Built

    monkeypatch.setattr(sweep, "run_sweep", stop)
    with pytest.raises(Built):  # --force gets past the bound (and says what it will take)
        cli.main(["sweep", "--spec", f, "--out", str(out), "--force"])
    assert "roughly" in capsys.readouterr().err


def test_a_small_sweep_is_estimated_silently(tmp_path):
    from mjx_bird.studies import sweep

    spec = sweep.parse_spec({"parameters": {"k_v": [0.1, 0.2]}, "seconds": 2.0}, "s")
    est = sweep.estimate(spec)
    assert est["cases"] == 2 and est["steps_per_case"] == 1080  # 2 s at dt = 1.85 ms
    assert est["chunk_bytes"] == 64 * (1080 * sweep.CHUNK_BYTES_PER_STEP + 32 * 2**10)


# ---------------------------------------------------------------------------------------------
# 8. The environment: an unusable MJX_BIRD_CACHE warns once, a bad XLA_FLAGS is one line
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize("how", ["env", "flag"])
def test_an_unusable_cache_folder_is_one_warning_then_the_run(
    tmp_path, capsys, no_build, monkeypatch, how
):
    from mjx_bird.runtime import executables

    f = write(tmp_path / "file", "x")
    argv = ["fly", "--seconds", "1", "--out", str(tmp_path / "o")]
    if how == "env":  # conftest sets the suite's cache aside: the lookup of $MJX_BIRD_CACHE
        monkeypatch.setenv("MJX_BIRD_CACHE", f)
        monkeypatch.setattr(executables, "default_cache_dir", lambda: os.environ["MJX_BIRD_CACHE"])
    else:
        argv = ["--cache-dir", f, *argv]
    with pytest.raises(Built):
        cli.main(argv)
    err = capsys.readouterr().err
    warnings = [line for line in err.splitlines() if "warning:" in line]
    assert len(warnings) == 1 and "error" not in err, err
    source = "$MJX_BIRD_CACHE" if how == "env" else "--cache-dir"
    assert f"{source} {f} cannot hold the compilation cache (not a folder)" in warnings[0]


@pytest.mark.parametrize(
    "flags, match",
    [
        ("--xla_bogus_flag=1", "Unknown flag in XLA_FLAGS: --xla_bogus_flag=1"),
        ("xla_cpu_bogus", "flags must start with '--'"),
    ],
)
def test_a_bad_xla_flags_is_one_mjx_bird_line(flags, match):
    env = {**os.environ, "PYTHONPATH": os.getcwd(), "MUJOCO_GL": "egl", "XLA_FLAGS": flags}
    p = subprocess.run(
        [sys.executable, "-m", "mjx_bird.cli", "--no-cache", "info"],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("mjx-bird info: error: XLA refuses"), lines
    assert match in lines[0] and repr(flags) in lines[0]
    assert "mjx_bird adds " in lines[0]  # the package's own flags, named as such
    assert "--xla_force_host_platform_device_count=" in lines[0].split("mjx_bird adds ")[1]


def test_bad_ga_waypoints_fail_before_the_model_is_built(tmp_path, capsys, no_build):
    f = write(tmp_path / "w.csv", "x,y,z\n1,2,3\nnan,2,3\n")
    rc, err = run_cli(["ga", "--waypoints", f, "--out", str(tmp_path / "g")], capsys)
    assert rc == 2 and f"--waypoints {f}: row 3 column x = 'nan'" in one_error_line(err)


def test_a_predictive_flight_that_crashes_writes_its_outputs(
    tmp_path, capsys, model_xml, monkeypatch
):
    from mjx_bird.cosine import planner
    from mjx_bird.physics import sim

    mj, _ = model_xml

    def fake_track(bird, points, seconds, cfg, gains, fgains, air, progress, frequency=None):
        n = 12
        rec = {
            "time": (np.arange(n) * bird.dt).astype(np.float32),
            "qpos": np.tile(mj.qpos0, (n, 1)).astype(np.float32),
            "qvel": np.zeros((n, mj.nv), np.float32),
            "ctrl": np.zeros((n, mj.nu), np.float32),
            "xfrc_applied": np.zeros((n, mj.nbody, 6), np.float32),
            "theta": np.zeros(n, np.float32),
            "com": np.column_stack([np.arange(n), np.zeros(n), 10.0 - np.arange(n)]),
        }
        crash = SimpleNamespace(fail=np.int32(sim.FAIL_GROUND), fail_time=rec["time"][9])
        sim.check_flight(crash, rec, "planned flight")

    monkeypatch.setattr(planner, "track", fake_track)
    out = tmp_path / "o"
    argv = ["track", "--path", "straight_climb", "--turbulence", "moderate", "--wind-seed", "777"]
    rc, err = run_cli([*argv, "--out", str(out), "--quiet", "--no-plot"], capsys)
    line = one_error_line(err)
    assert rc == 5 and "planned flight crashed at t = " in line, err
    assert "diverged" not in line and "timestep" not in line
    s = json.loads((out / "summary.json").read_text())
    assert s["crashed"] is True and s["crash"]["place_m"] == [9.0, 0.0, 1.0]
    assert {"record.npz", "path.csv", "trajectory.csv"} <= set(s["files"])


def test_a_manifest_of_ours_holding_nan_is_still_ours(tmp_path, capsys, no_build):
    out = tmp_path / "o"
    out.mkdir()
    (out / "trajectory.csv").write_text("t\n0\n")
    files = ["summary.json", "trajectory.csv"]
    (out / "summary.json").write_text(
        '{"command": "fly", "stabilisation_time_s": NaN, "files": %s}' % json.dumps(files)
    )
    assert runfolder.read_manifest(str(out)) == ("fly", files)
    with pytest.raises(Built):  # the same command's rerun is not refused
        cli.main(["fly", "--seconds", "1", "--out", str(out)])


def test_a_per_degree_csv_beside_a_record_is_read_boundedly(tmp_path, capsys, model_xml):
    mj, xml = model_xml
    f = fake_record(tmp_path / "r", mj, xml)
    os.mkfifo(os.path.join(f, "per_degree.csv"))
    argv = ["render", "--record", f, "--no-video", "--out", str(tmp_path / "o")]
    rc, err = run_cli(argv, capsys)
    assert rc == 2 and "per_degree.csv" in one_error_line(err) and "not a regular file" in err
    os.unlink(os.path.join(f, "per_degree.csv"))
    write(os.path.join(f, "per_degree.csv"), "a,b\n1,2\n")
    rc, err = run_cli(argv, capsys)
    assert rc == 2 and "not a GA run's per_degree.csv" in one_error_line(err)
    assert not (tmp_path / "o").exists() or not os.listdir(tmp_path / "o")


def test_the_staging_folder_of_a_killed_run_is_cleared_by_the_next(tmp_path):
    out = tmp_path / "o"
    left = out / (runfolder.STAGING_PREFIX + "dead")
    left.mkdir(parents=True)
    (left / "trajectory.csv").write_text("half")
    folder = runfolder.RunFolder(str(out), "fly")
    assert not left.exists()
    folder.abort()
    assert os.listdir(out) == []


def test_a_ga_search_past_a_day_needs_force(tmp_path, capsys, no_build):
    out = str(tmp_path / "g")
    rc, err = run_cli(["ga", "--wingbeats", "1000", "--out", out], capsys)
    line = one_error_line(err)
    assert rc == 2 and "h of computing (limit 24 h)" in line and "--force" in line
    assert not os.path.exists(out)
    for argv in (["ga", "--out", out], ["ga", "--wingbeats", "1000", "--force", "--out", out]):
        with pytest.raises(Built):  # the default search, and a long one with --force
            cli.main(argv)
