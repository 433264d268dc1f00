"""Bad input, bad files, unwritable or reused output folders, interrupts and huge inputs: each
fails fast, before anything is simulated, with one line and a documented exit code, and leaves
nothing half-written in --out."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest
from records import fake_record

from mjx_bird import cli
from mjx_bird.cli import common
from mjx_bird.cosine import paths
from mjx_bird.io import record, runfolder, writers
from mjx_bird.physics import sim


class Built(BaseException):
    """Raised in place of building the model: the input got past every validation."""


@pytest.fixture
def no_build(monkeypatch):
    """Stop each command where it would compile the model (nothing is simulated)."""

    def refuse(*args, **kwargs):
        raise Built

    # the subcommand modules first: one imported while common's is patched would keep the
    # stand-in as its own build_model after the test
    for mod in ("fly", "track", "info"):
        monkeypatch.setattr(f"mjx_bird.cli.{mod}.build_model", refuse)
    monkeypatch.setattr(common, "build_model", refuse)
    monkeypatch.setattr("mjx_bird.physics.model.build", refuse)


def run_cli(argv, capsys):
    """(exit code, stderr) of ``mjx-bird argv``; argparse's exit is its code."""
    try:
        rc = cli.main(argv)
    except SystemExit as e:
        rc = e.code
    return rc, capsys.readouterr().err


def one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if "error:" in line]
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


def write(path, text: str | bytes):
    mode = "wb" if isinstance(text, bytes) else "w"
    with open(path, mode) as f:
        f.write(text)
    return str(path)


# ---------------------------------------------------------------------------------------------
# Bad values
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "argv, match",
    [
        (["fly", "--seconds", "1e-6"], "--seconds must be in"),
        (["fly", "--seconds", "inf"], "--seconds must be in"),
        (["fly", "--seconds", "3601"], "--seconds must be in"),
        (["fly", "--morphology", "pigeon"], "invalid choice"),
        (["fly", "--steps-per-degree", "1e9"], "--steps-per-degree must be"),
        (["optimize", "--seed", str(2**63)], "--seed must be in"),
        (["optimize", "--seed", "-1"], "--seed must be in"),
        (["optimize", "--delta", "5"], "--delta must be"),
        (["optimize", "--delta", "nan"], "--delta must be"),
        (["optimize", "--start-speed", "inf"], "--start-speed must be"),
        (["optimize", "--clip-norm", "inf"], "--clip-norm must be"),
        (["optimize", "--cma-population", "1000000000"], "--cma-population must be"),
        (["optimize", "--ga-settings", "1000000000x5"], "P in [2, 4096]"),
        (["optimize", "--memory-wingbeats", "a"], "--memory-wingbeats must look like"),
        (["render", "--record", "r", "--fps", "0"], "--fps must be"),
        (["render", "--record", "r", "--width", "100000"], "--width must be"),
        (["render", "--record", "r", "--start", "nan"], "--start must be"),
        (["render", "--record", "r", "--duration", "-1"], "--duration must be"),
    ],
)
def test_bad_values_fail_in_one_line_before_any_work(argv, match, capsys, no_build, tmp_path):
    os.chdir(tmp_path)
    rc, err = run_cli(argv, capsys)
    assert rc == 2
    assert match in one_error_line(err)
    assert os.listdir(tmp_path) == []


def test_a_record_too_big_for_memory_needs_force(capsys, no_build, tmp_path):
    argv = ["fly", "--seconds", "3600", "--steps-per-degree", "64"]
    rc, err = run_cli([*argv, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "GiB of memory" in one_error_line(err) and "--force" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(Built):  # --force gets past the bound (stopped where it would build)
        cli.main([*argv, "--out", str(tmp_path / "o"), "--force", "--quiet"])


# ---------------------------------------------------------------------------------------------
# Bad files
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "content, match",
    [
        ("", "empty file"),
        ("x,y,z\n100,0,10\n1e9,0,10\n", "farther than"),
        ("x,y,z\n100,0,10\n200,0,-5\n", "below the ground"),
        ("x,y,z\n-19000,0,10\n19000,0,10\n", "more than 3600 s"),
        (b"x,y,z\n\x00\xff\xfe,1,2\n", "not a UTF-8 text file"),
        ("x,y\n1,2\n", "lacks column"),
        ("x,y,z\n1,2\n", "row 1 has 2 fields"),
    ],
)
def test_bad_path_files_are_refused(tmp_path, capsys, no_build, content, match):
    f = write(tmp_path / "p.csv", content)
    rc, err = run_cli(["track", "--path", f, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and match in one_error_line(err)
    assert not (tmp_path / "o").exists()


def test_a_folder_as_path_file_is_refused(tmp_path, capsys, no_build):
    rc, err = run_cli(["track", "--path", str(tmp_path), "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and "is a folder" in one_error_line(err)


def test_a_long_path_flies_with_an_explicit_duration(tmp_path, no_build):
    f = write(tmp_path / "p.csv", "x,y,z\n-19000,0,10\n19000,0,10\n")
    with pytest.raises(Built):
        cli.main(["track", "--path", f, "--seconds", "10", "--out", str(tmp_path / "o")])


def test_a_byte_order_mark_is_accepted(tmp_path):
    f = write(tmp_path / "p.csv", "\ufeffx,y,z\n100,0,10\n200,0,10\n".encode())
    np.testing.assert_array_equal(paths.load_csv(f), [[100, 0, 10], [200, 0, 10]])


@pytest.mark.parametrize("what", ["points", "bytes"])
def test_huge_path_files_are_refused_fast(tmp_path, capsys, no_build, what):
    n = paths.MAX_POINTS + 1 if what == "points" else 2_100_000
    x = np.linspace(100.0, 5000.0, n)
    rows = "\n".join(f"{v:.4f},0,10" for v in x[: paths.MAX_POINTS + 1]) if what == "points" else ""
    if what == "bytes":
        rows = "100.0000000000,0.0000000000,10.0000000000\n" * (paths.MAX_FILE_BYTES // 40)
    f = write(tmp_path / "p.csv", "x,y,z\n" + rows + "\n")
    t0 = time.monotonic()
    rc, err = run_cli(["track", "--path", f, "--out", str(tmp_path / "o")], capsys)
    assert rc == 2 and ("more than the" in err or "MiB" in err), err
    assert time.monotonic() - t0 < 10.0
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def model_xml(tmp_path_factory):
    from mjx_bird.physics import model

    mj, xml = model.compile_mj()
    return mj, xml


@pytest.mark.parametrize("case", ["empty", "truncated", "nan", "shape", "pickled"])
def test_bad_records_are_refused_before_render_writes(tmp_path, capsys, model_xml, case):
    mj, xml = model_xml
    folder = tmp_path / "rec"
    if case == "nan":
        qpos = np.tile(mj.qpos0, (5, 1))
        qpos[3, 2] = np.nan
        fake_record(folder, mj, xml, qpos=qpos)
        match = "qpos is not finite from step 3"
    elif case == "shape":
        fake_record(folder, mj, xml, qvel=np.zeros((5, 3)))
        match = "'qvel' has shape (5, 3)"
    else:
        good = fake_record(folder, mj, xml)
        data = open(os.path.join(good, "record.npz"), "rb").read()
        if case == "empty":
            data = b""
        elif case == "truncated":
            data = data[: len(data) // 2]
        else:
            import pickle

            np.savez(folder / "record.npz", time=np.array([{"a": 1}], dtype=object))
            data = open(folder / "record.npz", "rb").read()
            del pickle
        write(folder / "record.npz", data)
        match = "not a readable flight record"
    rc, err = run_cli(["render", "--record", str(folder), "--no-video"], capsys)
    assert rc == 2 and match in one_error_line(err)
    assert not (folder / "render").exists()


def test_render_default_window_fits_a_short_record(model_xml, tmp_path):
    from mjx_bird.cli.render import _window

    mj, xml = model_xml
    rec = {"time": np.arange(0.0, 2.0, 0.01)}
    win = _window(rec, None, 8.0)  # the last 8 s of a 2 s record: all of it
    assert len(win["time"]) == len(rec["time"])


# ---------------------------------------------------------------------------------------------
# Unwritable or reused output folders
# ---------------------------------------------------------------------------------------------


def test_out_a_file_exits_4_before_simulating(tmp_path, capsys, no_build):
    f = write(tmp_path / "f", "x\n")
    rc, err = run_cli(["fly", "--seconds", "2", "--out", f], capsys)
    assert rc == 4 and "is not a folder" in one_error_line(err)
    assert open(f).read() == "x\n"


def test_unwritable_out_exits_4_before_simulating(tmp_path, capsys, no_build, monkeypatch):
    # Tests may run as root, for whom a read-only folder is writable: fail the probe instead.
    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(runfolder.tempfile, "mkstemp", denied)
    for argv in (["fly"], ["track", "--path", "straight_climb"], ["optimize"]):
        rc, err = run_cli([*argv, "--out", str(tmp_path / "o")], capsys)
        assert rc == 4 and "is not writable (Permission denied)" in one_error_line(err), argv


def _run_folder(path, command, files, extra=()):
    os.makedirs(path, exist_ok=True)
    for name in (*files, *extra):
        write(os.path.join(path, name), name)
    if "summary.json" in files:
        write(os.path.join(path, "summary.json"), json.dumps({"command": command, "files": files}))
    return str(path)


def test_a_folder_of_another_run_is_refused_then_overwritten(tmp_path, capsys, no_build):
    out = _run_folder(
        tmp_path / "o",
        "track",
        ["path.csv", "path_points.csv", "record.npz", "summary.json"],
        extra=("notes.txt",),
    )
    rc, err = run_cli(["fly", "--seconds", "2", "--out", out], capsys)
    assert rc == 2 and "holds a track run" in one_error_line(err) and "--overwrite" in err
    assert sorted(os.listdir(out)) == sorted(
        ["path.csv", "path_points.csv", "record.npz", "summary.json", "notes.txt"]
    )
    before = sorted(os.listdir(out))
    with pytest.raises(Built):
        cli.main(["fly", "--seconds", "2", "--out", out, "--overwrite"])
    assert sorted(os.listdir(out)) == before  # a run that failed removed nothing
    folder = runfolder.RunFolder(out, "fly", overwrite=True)
    write(folder.file("trajectory.csv"), "t\n")
    folder.finish({})
    # only what the track run wrote is gone, once the new run finished
    assert sorted(os.listdir(out)) == ["notes.txt", "summary.json", "trajectory.csv"]


def test_files_of_no_run_are_refused_and_kept(tmp_path, capsys, no_build):
    out = _run_folder(tmp_path / "o", None, [], extra=("thesis.tex",))
    rc, err = run_cli(["fly", "--out", out], capsys)
    assert rc == 2 and "files of no mjx-bird run" in one_error_line(err)
    with pytest.raises(Built):
        cli.main(["fly", "--out", out, "--overwrite"])
    assert os.listdir(out) == ["thesis.tex"]


def test_a_rerun_removes_the_stale_files_of_the_previous_run(tmp_path):
    out = _run_folder(tmp_path / "o", "track", ["path.csv", "path_3d.png", "summary.json"])
    render = _run_folder(tmp_path / "o" / "render", "render", [], extra=("time_series.png",))
    write(os.path.join(render, "render.json"), json.dumps({"command": "render"}))
    folder = runfolder.RunFolder(out, "track")
    write(folder.file("path.csv"), "x,y,z\n")
    folder.finish({"path": "p"})
    assert sorted(os.listdir(out)) == ["path.csv", "summary.json"]
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["files"] == ["path.csv", "summary.json"] and s["command"] == "track"


def test_render_traces_only_a_path_its_record_s_run_wrote(tmp_path, model_xml):
    from types import SimpleNamespace

    from mjx_bird.cli.render import _desired_path

    mj, xml = model_xml
    folder = fake_record(tmp_path / "r", mj, xml)
    writers.write_path_csv(os.path.join(folder, "path.csv"), [[100, 0, 10], [200, 0, 10]])
    args = SimpleNamespace(path=None)
    write(os.path.join(folder, "summary.json"), json.dumps({"command": "fly", "files": ["a"]}))
    assert _desired_path(args, folder) is None  # a stale path.csv of an earlier track
    write(os.path.join(folder, "summary.json"), json.dumps({"files": ["path.csv"]}))
    assert _desired_path(args, folder).shape == (2, 3)


def test_a_failed_write_leaves_no_half_file(tmp_path, monkeypatch):
    from mjx_bird.io import writers

    target = tmp_path / "record.npz"
    write(target, b"previous")

    def full_disk(path, **arrays):
        open(path, "wb").write(b"half")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(writers.np, "savez_compressed", full_disk)
    with pytest.raises(OSError, match="No space"):
        writers.write_npz(str(target), {"a": np.zeros(3)})
    assert os.listdir(tmp_path) == ["record.npz"] and target.read_bytes() == b"previous"


# ---------------------------------------------------------------------------------------------
# Interrupts
# ---------------------------------------------------------------------------------------------


def test_sigterm_exits_130_in_one_line(capsys, monkeypatch):
    from mjx_bird.cli import info

    def terminated(args):
        os.kill(os.getpid(), signal.SIGTERM)
        time.sleep(5.0)
        return 0

    monkeypatch.setattr(info, "run", terminated)
    rc, err = run_cli(["info"], capsys)
    assert rc == 130 and "terminated (SIGTERM)" in one_error_line(err)
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL


def test_simulate_keeps_the_whole_chunks_on_ctrl_c(monkeypatch):
    """Chunk 1 done, Ctrl-C during chunk 2: the records and state of chunk 1 come back."""
    from types import SimpleNamespace

    calls = []

    def chunk(bird, state, cstate):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        n = 20  # chunk_seconds (2 s) / dt
        t = state.t + np.arange(n) * 0.1
        return SimpleNamespace(t=t[-1] + 0.1, fail=0), cstate + 1, {"time": t}

    monkeypatch.setattr(sim, "_chunk_fn", lambda *a: chunk)
    # the chunk is called as it is (no compiling of a Python stand-in)
    monkeypatch.setattr(sim, "compiled", lambda fn, static, *a, name=None: (fn, 0.0))
    bird = SimpleNamespace(dt=0.1)
    with pytest.raises(sim.SimulationInterrupted, match="interrupted after 2.00 of 3.00 s") as e:
        sim.simulate(bird, SimpleNamespace(t=0.0, fail=0), None, 0, 3.0, progress=False)
    assert isinstance(e.value, KeyboardInterrupt)
    np.testing.assert_allclose(e.value.records["time"], np.arange(20) * 0.1)
    assert e.value.cstate == 1 and e.value.state.t == pytest.approx(2.0)


def test_simulate_ends_at_the_seconds_asked_for(monkeypatch):
    """2.5 s in 1 s chunks: two whole chunks and a last chunk of 0.5 s, a program of its own
    length, so the state returned is the state at 2.5 s (not after a third whole chunk)."""
    from types import SimpleNamespace

    lengths = []

    def chunk_fn(bird, key, controller, n):
        def chunk(bird, state, cstate):
            lengths.append(n)
            t = state.t + np.arange(n) * 0.1
            return SimpleNamespace(t=t[-1] + 0.1, fail=0, data=data), cstate + 1, {"time": t}

        return chunk

    data = SimpleNamespace(qpos=np.zeros(3), qvel=np.zeros(3))  # finite: sim.check passes

    monkeypatch.setattr(sim, "_chunk_fn", chunk_fn)
    monkeypatch.setattr(sim, "compiled", lambda fn, static, *a, name=None: (fn, 0.0))
    bird = SimpleNamespace(dt=0.1)
    state, cstate, rec = sim.simulate(
        bird,
        SimpleNamespace(t=0.0, fail=0, data=data),
        None,
        0,
        2.5,
        chunk_seconds=1.0,
        progress=False,
    )
    assert lengths == [10, 10, 5]
    assert state.t == pytest.approx(2.5) and cstate == 3
    np.testing.assert_allclose(rec["time"], np.arange(25) * 0.1)


def test_ctrl_c_in_fly_saves_a_valid_partial_record(tmp_path, capsys, monkeypatch):
    """One real flight (one compile): Ctrl-C in the second 2 s chunk of a 4 s flight."""
    real = sim._chunk_fn

    def interrupted_in_chunk_2(*args):
        fn, calls = real(*args), []

        def call(*a):
            calls.append(1)
            if len(calls) == 2:
                raise KeyboardInterrupt
            return fn(*a)

        return call

    monkeypatch.setattr(sim, "_chunk_fn", interrupted_in_chunk_2)
    # the wrapper is called as it is; it calls the real jitted chunk
    monkeypatch.setattr(sim, "compiled", lambda fn, static, *a, name=None: (fn, 0.0))
    out = str(tmp_path / "o")
    rc, err = run_cli(["fly", "--seconds", "4", "--out", out, "--quiet"], capsys)
    line = one_error_line(err)
    assert rc == 130 and "interrupted after 2.00 of 4.00 s" in line and "partial record" in line
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["partial"] is True and s["simulated_s"] == pytest.approx(2.0, abs=0.01)
    assert s["files"] == sorted(os.listdir(out))  # no temporary file left behind
    rec, mj = record.load_record(out)
    assert len(rec["time"]) == round(2.0 / mj.opt.timestep)
