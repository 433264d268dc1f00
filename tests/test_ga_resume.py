"""A ``mjx-bird ga`` run killed with SIGKILL and resumed from its folder ends as an
uninterrupted run (in a file of its own, so that pytest-xdist runs it beside tests/test_ga.py)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mjx_bird import cli, model, record, sim
from mjx_bird.cosine.generator import CosineParams
from mjx_bird.executables import compiled
from mjx_bird.ga import checkpoint, search

P, G, N_DEG = 8, 3, 4  # as tests/test_ga.py
DELTA = 0.3


@pytest.fixture(scope="module")
def bird():
    return model.build().bird


@pytest.fixture(scope="module")
def reference(bird):
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    start = sim.init(bird, qvel=qvel)
    exe, _ = compiled(search.reference, {"n_degrees": N_DEG}, bird, start, CosineParams.make(DELTA))
    return exe(bird, start, CosineParams.make(DELTA))


def test_sigkill_then_resume_equals_uninterrupted(tmp_path, reference, bird):
    """A run killed with SIGKILL mid-search and resumed from its folder ends with the same
    per-degree results and the same committed record as an uninterrupted run."""
    n = 300
    wp = tmp_path / "wp.csv"
    pos = np.asarray(reference.positions)
    np.savetxt(wp, np.repeat(pos, n // N_DEG, axis=0), delimiter=",", header="x,y,z")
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
    assert cli.main(["ga", "--resume", str(killed), "--no-progress"]) == 0
    whole = tmp_path / "whole"
    assert cli.main(["ga", *flags, "--out", str(whole)]) == 0
    for f in ("per_degree.csv", "trajectory.csv"):
        assert (killed / f).read_bytes() == (whole / f).read_bytes(), f
    a, _ = record.load_record(str(killed))
    b, _ = record.load_record(str(whole))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
