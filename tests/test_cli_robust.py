"""Output folders under stress: a lock per --out, --overwrite that never takes a run's inputs or
files of no mjx-bird run, reruns that fail leaving the folder as it was. Every flight stubbed:
seconds, not minutes."""

from __future__ import annotations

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
    folder = runfolder.RunFolder(str(out), "fly", overwrite=True)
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
    from mjx_bird.runs import flight

    out = tmp_path / "o"
    out.mkdir()
    for name in ("trajectory.csv", "record.npz", "model.xml"):
        (out / name).write_text(f"old {name}")
    files = ["model.xml", "record.npz", "summary.json", "trajectory.csv"]
    (out / "summary.json").write_text(json.dumps({"command": "fly", "files": files}))
    before = snapshot(out)

    def fake_fly(bird, seconds=60.0, out_dir=None, **kw):
        open(out_dir.file("trajectory.csv"), "w").write("new")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("mjx_bird.cli.fly.build_model", lambda args: SimpleNamespace(bird=BIRD))
    monkeypatch.setattr(flight, "fly", fake_fly)
    rc, err = run_cli(["fly", "--seconds", "2", "--out", str(out), "--quiet"], capsys)
    assert rc == 4 and "No space left on device" in one_error_line(err), err
    assert "Errno" not in err
    assert snapshot(out) == before and sorted(os.listdir(out)) == sorted(before)


def test_a_rerun_that_finishes_replaces_every_file(tmp_path):
    out = tmp_path / "o"
    folder = runfolder.RunFolder(str(out), "fly")
    np.savez(folder.file("record.npz"), a=np.zeros(2))
    assert os.listdir(out) != ["record.npz"]  # staged, not in place yet
    folder.finish({"n": 1})
    assert sorted(os.listdir(out)) == ["record.npz", "summary.json"]
