"""A ``mjx-bird ga`` process killed with SIGKILL and resumed from its folder ends as an
uninterrupted run (in a file of its own, so that pytest-xdist runs it beside tests/test_ga.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np

from mjx_bird.ga import checkpoint
from mjx_bird.io import record

P, G = 8, 3  # as tests/test_ga.py
#: The targets: the perch height, straight ahead at the start speed of ``mjx-bird ga`` (7 m/s),
#: one per degree (1/540 s at 1.5 Hz). The test compares two runs of the same search; any
#: reachable targets serve, and these need no compilation in the test process.
SPEED, DT, Z0 = 7.0, 1.0 / 540.0, 10.0


def test_sigkill_then_resume_equals_uninterrupted(tmp_path):
    """A run killed with SIGKILL mid-search and resumed from its folder ends with the same
    per-degree results and the same committed record as an uninterrupted run."""
    n = 40
    wp = tmp_path / "wp.csv"
    k = np.arange(1, n + 1)
    pos = np.stack([SPEED * DT * k, np.zeros(n), np.full(n, Z0)], axis=1)
    np.savetxt(wp, pos, delimiter=",", header="x,y,z")
    flags = [
        "--population",
        str(P),
        "--generations",
        str(G),
        "--seed",
        "5",
        "--waypoints",
        str(wp),
        "--no-progress",
        "--literal",
        "--elitism",
        "0",
    ]
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "mjx_bird.cli", "ga", *flags, "--out", str(killed)],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    ckpt = killed / "checkpoint.npz"
    t_end, degree = time.time() + 600, -1
    try:
        while time.time() < t_end and proc.poll() is None:
            time.sleep(0.02)
            try:
                degree = int(checkpoint.load_checkpoint(str(ckpt))["degree"])
            except (FileNotFoundError, ValueError):
                continue
            if degree >= 3:
                break
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=60)
    assert 3 <= degree < n, f"not killed mid-run (degree {degree})"
    assert int(checkpoint.load_checkpoint(str(ckpt))["degree"]) < n
    assert not (killed / "summary.json").exists()
    # The resumed and the whole run are command-line processes too: they load the degree the
    # killed one compiled from the session's compilation cache (tests/conftest.py).
    whole = tmp_path / "whole"
    for args in (["--resume", str(killed), "--no-progress"], [*flags, "--out", str(whole)]):
        run = subprocess.run(
            [sys.executable, "-m", "mjx_bird.cli", "ga", *args],
            env=env,
            capture_output=True,
            text=True,
            timeout=900,
        )
        assert run.returncode == 0, run.stderr[-3000:]
    for f in ("per_degree.csv", "trajectory.csv"):
        assert (killed / f).read_bytes() == (whole / f).read_bytes(), f
    a, _ = record.load_record(str(killed))
    b, _ = record.load_record(str(whole))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
