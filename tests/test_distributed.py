"""Two processes, one CPU device each (``parallel.initialize_distributed`` on 127.0.0.1), give
the single-process results bit for bit: a sharded population rollout and one GA degree whose
generations are split across both processes' devices (tests/distributed_worker.py).

The reference is one process with two CPU devices, the same split of the population (four
vehicles per device). One device holding all eight is not bit-identical: XLA compiles the
batch-8 program differently from the batch-4 one and float32 rounding differs (measured after
20 steps: qvel within 1.2e-6, qpos 3e-8; the GA degree picked the same genes and committed the
same flight, its fitness 3.9e-9 m^2 apart); test_sim's batch-1000 test bounds that split.

The three processes run at once, each bounded by one deadline: on timeout all are killed
(SIGKILL: JAX's coordination service outlives SIGTERM) and the test fails with their logs.
"""

from __future__ import annotations

import os
import pathlib
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from mjx_bird.runtime import parallel

WORKER = pathlib.Path(__file__).with_name("distributed_worker.py")
#: From launch. About 1.5 min on an idle 2-core machine (imports, two compilations per process:
#: 14 s and 30 s idle); generous because a machine shared with other jobs compiles up to 10x
#: slower (measured: 13 min for the GA degree's compilation at a load of 15 on 2 cores).
TIMEOUT_S = 1500.0


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(tmp_path, name, args, devices_here):
    env = {
        **os.environ,
        "XLA_FLAGS": f"--xla_force_host_platform_device_count={devices_here}",
        "JAX_PLATFORMS": "cpu",
    }
    for var in ("JAX_COORDINATOR_ADDRESS", parallel.ENV_NUM_PROCESSES, parallel.ENV_PROCESS_ID):
        env.pop(var, None)
    log = open(tmp_path / f"{name}.log", "w")
    proc = subprocess.Popen(
        [sys.executable, str(WORKER), *args], stdout=log, stderr=subprocess.STDOUT, env=env
    )
    return name, proc, log


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("distributed")
    port = str(_free_port())
    dist, single = tmp / "two.npz", tmp / "one.npz"
    job = ["--processes", "2", "--devices", "2", "--port", port, "--out", str(dist)]
    procs = [_launch(tmp, f"process{i}", [*job, "--process-id", str(i)], 1) for i in range(2)]
    one = ["--processes", "1", "--devices", "2", "--out", str(single)]
    procs.append(_launch(tmp, "single", one, 2))
    deadline = time.monotonic() + TIMEOUT_S
    failed = None
    try:
        for name, proc, _ in procs:
            try:
                rc = proc.wait(timeout=max(1.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                failed = f"{name} still running after {TIMEOUT_S:.0f} s"
                break
            if rc != 0:
                failed = f"{name} exited with {rc}"
                break
    finally:
        for _, proc, log in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            log.close()
    if failed:
        logs = "\n".join(
            f"--- {name}\n{(tmp / f'{name}.log').read_text()[-3000:]}" for name, _, _ in procs
        )
        pytest.fail(f"{failed}\n{logs}")
    return dict(np.load(dist)), dict(np.load(single))


def test_sharded_rollout_over_two_processes_is_the_single_process_rollout(results):
    two, one = results
    for key in ("qpos", "qvel", "com"):
        assert two[key].shape == one[key].shape
        np.testing.assert_array_equal(two[key], one[key], err_msg=key)


def test_ga_degree_over_two_processes_is_the_single_process_degree(results):
    two, one = results
    ga = sorted(k for k in one if k.startswith("ga_"))
    assert "ga_qpos" in ga and "ga_genes" in ga
    for key in ga:
        np.testing.assert_array_equal(two[key], one[key], err_msg=key)


def test_single_process_needs_no_coordinator(monkeypatch):
    for var in ("JAX_COORDINATOR_ADDRESS", parallel.ENV_NUM_PROCESSES, parallel.ENV_PROCESS_ID):
        monkeypatch.delenv(var, raising=False)
    if parallel.cluster_detected():
        pytest.skip("running inside a cluster job")
    assert parallel.initialize_distributed() is False
    monkeypatch.setenv(parallel.ENV_NUM_PROCESSES, "1")
    assert parallel.initialize_distributed() is False


def test_several_processes_need_an_address(monkeypatch):
    monkeypatch.delenv("JAX_COORDINATOR_ADDRESS", raising=False)
    if parallel.cluster_detected():
        pytest.skip("running inside a cluster job")
    with pytest.raises(ValueError, match="coordinator address"):
        parallel.initialize_distributed(num_processes=2, process_id=0)
    with pytest.raises(ValueError, match="process id"):
        parallel.initialize_distributed("127.0.0.1:1", num_processes=2, process_id=2)
