"""Ctrl-C of real runs, as a user sends it: during the compile (fly, sweep), three times in a
row during a flight. Each run is a subprocess given SIGINT; every wait is bounded. A run ends
within seconds of the signal with exit 130 and one line, never a segfault; what it had finished
is kept. (The mechanism on its own, in seconds: tests/test_cli_robust.py.)"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

#: Seconds a run may take to end after the (last) signal.
END_S = 4.0


class Run:
    """``mjx-bird ARGS`` in a subprocess, its stderr read line by line as it comes."""

    def __init__(self, args, cwd, cache):
        env = {
            **os.environ,
            "PYTHONPATH": os.getcwd(),
            "MUJOCO_GL": "egl",
            "MJX_BIRD_TIMELINE": "1",
        }
        self.p = subprocess.Popen(
            [sys.executable, "-m", "mjx_bird.cli", "--cache-dir", str(cache), *args],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
            env=env,
        )
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.p.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, limit_s: float = 300.0) -> None:
        t0 = time.monotonic()
        while not any(text in line for line in self.lines):
            assert self.p.poll() is None, f"ended before {text!r}: {self.lines}"
            assert time.monotonic() - t0 < limit_s, f"no {text!r} in {limit_s:g} s: {self.lines}"
            time.sleep(0.05)

    def interrupt(self, times: int = 1, gap_s: float = 0.3) -> tuple[int, float]:
        """Send SIGINT ``times`` times ``gap_s`` apart; (exit code, seconds after the last)."""
        for i in range(times):
            if i:
                time.sleep(gap_s)
            self.p.send_signal(signal.SIGINT)
        t0 = time.monotonic()
        try:
            rc = self.p.wait(60)
        except subprocess.TimeoutExpired:
            self.p.kill()
            self.p.wait()
            rc = "hang"
        self._reader.join(5)
        return rc, time.monotonic() - t0

    def error_line(self) -> str:
        errors = [line for line in self.lines if "error:" in line]
        assert len(errors) == 1, self.lines
        assert not any("Traceback" in line for line in self.lines), self.lines
        return errors[0]


def test_fly_interrupted_while_it_compiles_ends_at_once_leaving_the_folder_as_it_was(tmp_path):
    out = tmp_path / "f"
    out.mkdir()
    (out / "trajectory.csv").write_text("t\n0\n")
    (out / "summary.json").write_text(
        json.dumps({"command": "fly", "files": ["summary.json", "trajectory.csv"]})
    )
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    run = Run(["fly", "--seconds", "4", "--quiet", "--out", str(out)], tmp_path, tmp_path / "c")
    run.wait_for("compiling the MJX step")
    time.sleep(4.0)  # tracing and compiling: the main thread in XLA
    rc, took = run.interrupt()
    assert rc == 130 and took < END_S, (rc, took, run.lines)
    assert "nothing was simulated, nothing written" in run.error_line()
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # no lock, no staging


def test_three_ctrl_cs_during_a_flight_keep_its_partial_record(tmp_path):
    out = tmp_path / "f"
    run = Run(["fly", "--seconds", "60", "--quiet", "--out", str(out)], tmp_path, tmp_path / "c")
    run.wait_for("first step starts")
    time.sleep(3.0)  # a few 2 s chunks flown
    rc, took = run.interrupt(times=3)
    assert rc == 130 and took < END_S, (rc, took, run.lines)
    assert "partial record written" in run.error_line()
    s = json.loads((out / "summary.json").read_text())
    assert s["partial"] is True and s["simulated_s"] >= 1.9
    assert sorted(s["files"]) == ["model.xml", "record.npz", "summary.json", "trajectory.csv"]
    assert sorted(p.name for p in out.iterdir()) == sorted(s["files"])


@pytest.mark.parametrize("times", [1, 3])
def test_a_sweep_interrupted_while_it_compiles_ends_at_once(tmp_path, times):
    spec = tmp_path / "s.json"
    spec.write_text(json.dumps({"parameters": {"k_v": [0.1, 0.2]}, "chunk_size": 1}))
    out = tmp_path / "o"
    run = Run(["sweep", "--spec", str(spec), "--out", str(out)], tmp_path, tmp_path / "c")
    run.wait_for("already done")
    time.sleep(6.0)  # building the model, tracing, compiling the batch
    rc, took = run.interrupt(times=times)
    assert rc == 130 and took < END_S, (rc, took, run.lines)  # never 139 (a segfault)
    assert "the same command resumes" in run.error_line()
    assert sorted(p.name for p in out.iterdir()) == ["sweep.json"]
