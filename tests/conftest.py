"""Session-wide model and compiled functions for the foundation tests.

Compiling an MJX step takes ~10 s on CPU, so every jitted function the tests share is built once
per session here; the tests call them with different inputs, never with different static
arguments.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile
import textwrap
import time
from types import SimpleNamespace

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_bird.cosine.generator import CosineParams, cosine_controller
from mjx_bird.physics import model, sim
from mjx_bird.physics.aero.paper import aero

# Every process of the session shares one persistent compilation cache, in a fresh temporary
# folder (removed at exit; with pytest-xdist the main process makes it and its workers, started
# after with its environment, share it): a program one test module or worker compiled is loaded,
# not compiled again, by a later module, by the other worker, and by the command-line
# subprocesses the tests start (which also keep whole executables there, as the command line does
# for a user). The test processes use JAX's cache only, never the executable store
# (``_release_compiled_programs``): a program is written once, by the process that compiled it.
# tests/test_cli.py and tests/test_executable_store.py check both in folders of their own.
_SESSION_CACHE = os.environ.get("MJX_BIRD_TEST_CACHE")
if not _SESSION_CACHE:
    _SESSION_CACHE = tempfile.mkdtemp(prefix="mjx_bird_test_xla_")
    os.environ["MJX_BIRD_TEST_CACHE"] = _SESSION_CACHE
    atexit.register(shutil.rmtree, _SESSION_CACHE, True)
os.environ["MJX_BIRD_CACHE"] = _SESSION_CACHE
# Before the first compilation: JAX decides once per process whether it uses the cache.
jax.config.update("jax_compilation_cache_dir", _SESSION_CACHE)
#: What the cache saved the test processes: one line per hit, "seconds" (``jax.monitoring``),
#: summed in the terminal summary.
_SAVED_LOG = os.path.join(_SESSION_CACHE, f"saved-{os.getpid()}.txt")


def _log_saved_compile_time(event: str, seconds: float, **_) -> None:
    if event == "/jax/compilation_cache/compile_time_saved_sec":
        with open(_SAVED_LOG, "a") as f:
            f.write(f"{seconds:.3f}\n")


jax.monitoring.register_event_duration_secs_listener(_log_saved_compile_time)

#: Set ``MJX_BIRD_TEST_COMPILE_LOG`` to a folder to log every XLA compilation the test processes
#: make, one JSON line each (the test, the jitted function, seconds, the wall clock at its end),
#: and one line per finished test (``tests-*.jsonl``), in a file per process: where the
#: suite's time goes (``python experiments/suite_compiles.py FOLDER`` sums it).
_COMPILE_LOG = os.environ.get("MJX_BIRD_TEST_COMPILE_LOG")
_CURRENT_TEST = ["collection"]


def _log_compile(event: str, seconds: float, fun_name: str | None = None, **_) -> None:
    if event == "/jax/core/compile/backend_compile_duration":
        row = {"test": _CURRENT_TEST[0], "function": fun_name, "seconds": round(seconds, 3)}
        _write_compile_log(row)


def _write_compile_log(row: dict, kind: str = "compiles") -> None:
    row["t"] = round(time.time(), 2)
    with open(os.path.join(_COMPILE_LOG, f"{kind}-{os.getpid()}.jsonl"), "a") as f:
        f.write(json.dumps(row) + "\n")


if _COMPILE_LOG:
    os.makedirs(_COMPILE_LOG, exist_ok=True)
    jax.monitoring.register_event_duration_secs_listener(_log_compile)


def pytest_runtest_setup(item):
    _CURRENT_TEST[0] = item.nodeid


def pytest_runtest_logreport(report):
    # in the process that ran the test (pytest-xdist's controller, which only receives the
    # report, knows its worker as ``report.node``)
    if _COMPILE_LOG and report.when == "teardown" and not hasattr(report, "node"):
        _write_compile_log({"test": report.nodeid, "worker": os.getpid()}, kind="tests")


#: Steps of the aero-off PD rollout (tests 1, 5, 12): 300 steps = 0.56 s at dt = 1/540 s.
N_HOLD = 300
#: Forward speed (m/s) the flapping runs start from: a little below the vehicle's cruise.
V0 = 6.0
#: Wingbeat amplitude scale Delta of the symmetric runs (the guidance's cruise trim).
DELTA_CRUISE = 0.45


def n_wingbeat(bird) -> int:
    """Physics steps in one wingbeat: 360 deg x steps_per_degree (360 at the default 1.5 Hz)."""
    return int(round(360 * bird.physics.steps_per_degree))


def hold_controller(bird, state, q_target):
    """Fixed joint targets with zero target rate."""
    return (q_target, jnp.zeros_like(q_target)), q_target


def forward_velocity_state(bird, speed: float = V0) -> sim.State:
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    return sim.init(bird, qvel=qvel)


@pytest.fixture(autouse=True, scope="module")
def _release_compiled_programs(request):
    """After each test module, drop the module's compiled programs (each XLA CPU executable
    holds dozens of memory maps; a whole session kept them all and crossed the kernel's default
    limit of 65,530 maps, which aborts XLA in the middle of a compile); a later module loads
    them from the session's cache. The command line run in-process finds no cache folder of its
    own: its programs go through JAX's session cache, not the executable store."""
    from mjx_bird.runtime import executables

    executables.use_persistent_cache(None)
    patch = pytest.MonkeyPatch()
    patch.setattr(executables, "default_cache_dir", lambda: None)
    if hasattr(request.module, BATCH_TEST) and request.config.stash.get(_BATCH_KEY, None) is None:
        _start_batch_run(request.config)
    yield
    patch.undo()
    import gc

    executables.clear()
    gc.collect()


@pytest.fixture(scope="session")
def compiled() -> model.Compiled:
    return model.build()


@pytest.fixture(scope="session")
def bird(compiled):
    return compiled.bird


@pytest.fixture(scope="session")
def mj(compiled) -> mujoco.MjModel:
    return compiled.mj


def committed(fn):
    """Call ``fn`` with every input array committed to the default device.

    ``sim.init`` returns a State whose leaves mix committed arrays (from ``mjx.make_data``) and
    uncommitted ones (qpos/qvel given by the caller, theta, fail), and the mix depends on which
    arguments were passed; jit keys its cache on commitment, so each mix would recompile the
    whole rollout (~30 s). Committing everything gives one compiled function per fixture.
    """
    device = jax.devices()[0]

    def call(*args):
        return fn(*jax.device_put(args, device))

    return call


@pytest.fixture(scope="session")
def hold_rollout(bird):
    """jit: (state0, q_target (15,)) -> (final_state, records) over N_HOLD steps, aero off."""

    @jax.jit
    def run(state0, q_target):
        s, _, recs = sim.rollout(bird, state0, hold_controller, q_target, N_HOLD, aero_on=False)
        return s, recs

    return committed(run)


@pytest.fixture(scope="session")
def wingbeat_fn(bird):
    """(state0, CosineParams) -> (final_state, records) over one wingbeat, aero on (not jitted)."""
    n = n_wingbeat(bird)

    def run(state0, params):
        s, _, recs = sim.rollout(bird, state0, cosine_controller, params, n, aero_on=True)
        return s, recs

    return run


@pytest.fixture(scope="session")
def wingbeat_jvp(bird, wingbeat_fn):
    """jit: (state0, params, d_params) -> (primal, tangent) of one wingbeat, forward mode.

    primal = (final_state, records, mass centre after the wingbeat (3,)); tangent = their
    derivatives along d_params. The cruise flight, the replay and symmetry tests and the gradient
    test all run this one compiled function (a zero tangent for plain rollouts), which saves a
    ~30 s compile of the bare rollout.
    """

    def run(state0, params, d_params):
        def f(p):
            s, recs = wingbeat_fn(state0, p)
            return s, recs, sim.mass_centre_of(bird, s.data)

        return jax.jvp(f, (params,), (d_params,))

    return committed(jax.jit(run))


@pytest.fixture(scope="session")
def wingbeat_rollout(wingbeat_jvp):
    """(state0, params) -> (final_state, records) of one wingbeat (the primal of wingbeat_jvp)."""

    def run(state0, params):
        primal, _ = wingbeat_jvp(state0, params, jax.tree.map(jnp.zeros_like, params))
        return primal[0], primal[1]

    return run


@pytest.fixture(scope="session")
def cruise_flight(bird, wingbeat_rollout):
    """One symmetric wingbeat (Delta = 0.45) from V0 forward: (final_state, records as NumPy)."""
    s, recs = wingbeat_rollout(forward_velocity_state(bird), CosineParams.make(DELTA_CRUISE))
    return s, {k: np.asarray(v) for k, v in recs.items()}


@pytest.fixture(scope="session")
def forward_aero(bird):
    """jit: (qpos, qvel, wind (3,)) -> aero dict of that state (kinematics by MJX)."""

    @jax.jit
    def run(qpos, qvel, wind):
        d = mjx.make_data(bird.mx, impl="jax").replace(qpos=qpos, qvel=qvel)
        d = mjx.fwd_position(bird.mx, d)
        d = mjx.fwd_velocity(bird.mx, d)
        return aero(bird, d, wind)

    return committed(run)


def random_state(bird, mj, rng: np.random.Generator, height: float = 10.0):
    """A random but plausible flight state, rounded to float32 so both sides see the same input.

    Joint angles uniform within their limits, a random attitude, trunk speed ~5 m/s per axis,
    angular and joint rates ~2 rad/s.
    """
    qpos = mj.qpos0.copy()
    qpos[:3] = rng.normal(size=3) + (0.0, 0.0, height)
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    lo, hi = np.asarray(bird.q_min, float), np.asarray(bird.q_max, float)
    qpos[list(bird.qpos_adr)] = rng.uniform(lo, hi)
    qvel = 2.0 * rng.normal(size=mj.nv)
    qvel[:3] = 5.0 * rng.normal(size=3)
    return qpos.astype(np.float32).astype(float), qvel.astype(np.float32).astype(float)


def omega(bird) -> float:
    """Wingbeat angular rate dTheta/dt, rad/s."""
    return 2.0 * math.pi * bird.physics.flap_frequency_hz


@pytest.fixture(scope="session")
def helpers():
    """The plain helpers and constants above, for the test modules (conftest is not imported)."""
    return SimpleNamespace(
        N_HOLD=N_HOLD,
        V0=V0,
        DELTA_CRUISE=DELTA_CRUISE,
        n_wingbeat=n_wingbeat,
        cosine_controller=cosine_controller,
        hold_controller=hold_controller,
        forward_velocity_state=forward_velocity_state,
        random_state=random_state,
        omega=omega,
    )


# ---------------------------------------------------------------------------------------------
# Batch-1000 step in a subprocess (BATCH_TEST), started in the background as soon as collection
# selects the test, so that its import and compilation overlap the rest of the suite. A hang
# (the known jaxlib LAPACK hang on 2 cores) then fails the test at the timeout, never the suite.
# ---------------------------------------------------------------------------------------------

BATCH_TEST = "test_jitted_vmapped_step_batch_1000_completes"
BATCH_SIZE = 1000
BATCH_STEPS = 5
BATCH_TIMEOUT_S = 300.0  # from launch; a healthy run takes 20-60 s on a busy 2-core machine
BATCH_SCRIPT = textwrap.dedent(
    """
    from mjx_bird.runtime import parallel
    parallel.use_all_cores()  # as the command line does: one CPU device per core
    import jax, jax.numpy as jnp, numpy as np
    from mjx_bird.physics import model
    from mjx_bird.physics import sim
    bird = model.build().bird
    n, n_steps = {n}, {steps}
    qvel = np.zeros((n, bird.mx.nv), np.float32)
    qvel[:, 0] = np.linspace(3.0, 9.0, n)
    states = jax.vmap(lambda v: sim.init(bird, qvel=v))(jnp.asarray(qvel))
    q_d = jnp.zeros((n, 15), jnp.float32)
    step = jax.jit(jax.vmap(lambda s, q, r: sim.step(bird, s, q, r, True)[0]))
    # on device 0 (one core), then split across every device (the shipped configuration)
    out = []
    for label, (s, q) in (("one", jax.device_put((states, q_d), jax.devices()[0])),
                          ("all", parallel.shard((states, q_d)))):
        for _ in range(n_steps):
            s = step(s, q, q)
        jax.block_until_ready(s)
        ok = bool(np.all(np.isfinite(np.asarray(s.data.qpos))))
        print("BATCH_DONE", label, ok, int(np.sum(np.asarray(s.fail) != 0)),
              float(np.asarray(s.data.time)[0]), parallel.n_devices(),
              len(s.data.qpos.sharding.device_set), flush=True)
        out.append(np.asarray(s.data.qvel))
    print("BATCH_DIFF", float(np.abs(out[0] - out[1]).max()))
    """
)


def _start_batch_run(config) -> None:
    script = BATCH_SCRIPT.format(n=BATCH_SIZE, steps=BATCH_STEPS)
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    config.stash[_BATCH_KEY] = (proc, time.monotonic())


#: Test files by their worker time in a full run under two workers, longest first (measured with
#: ``--durations``; the rest follow in name order). pytest-xdist hands whole files to its
#: workers in collection order (``--no-loadscope-reorder``): the long files start at once and the
#: short ones fill the end, where otherwise one worker would finish minutes before the other.
LONGEST_FIRST = (
    "test_ga.py",
    "test_aero_vehicle.py",
    "test_aero_unsteady_numpy.py",
    "test_ga_resume.py",
    "test_ga_polish.py",
    "test_distributed.py",
    "test_grad.py",
    "test_bench.py",
    "test_sim.py",
    "test_planner.py",
    "test_wind.py",
    "test_flight.py",
    "test_sweep.py",
    "test_dynamics.py",
    "test_cli.py",
    "test_air_guidance.py",
    "test_render.py",
    "test_readme.py",
    "test_power.py",
    "test_frequency.py",
    "test_executable_store.py",
    "test_tracking.py",
    "test_robustness.py",
    "test_contact.py",
)


#: The quick tier (``python -m pytest -m "not slow"``) leaves out these files: the GA, gradient,
#: distributed, planner, training and whole-flight files whose compiles and flights take most of
#: the full suite's time.
SLOW_FILES = frozenset(
    {
        "test_ga.py",
        "test_ga_resume.py",
        "test_ga_polish.py",
        "test_distributed.py",
        "test_grad.py",
        "test_bench.py",
        "test_planner.py",
        "test_flight.py",
        "test_sweep.py",
        "test_air_guidance.py",
        "test_robustness.py",
        "test_contact.py",
        "test_render.py",
        "test_wind.py",
        "test_dynamics.py",
        "test_interrupts.py",
        "test_aero_vehicle.py",
        "test_aero_unsteady_numpy.py",
        "test_learn.py",
    }
)


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SLOW_FILES:
            item.add_marker(pytest.mark.slow)
    rank = {name: i for i, name in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # stable: file order kept


def pytest_collection_finish(session):
    # Under pytest-xdist every worker collects every test, and only one runs it: there the run
    # starts with the module that holds it instead (``_release_compiled_programs``), so that it
    # overlaps the module's other tests.
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    if any(item.name == BATCH_TEST for item in session.items):
        _start_batch_run(session.config)


def pytest_sessionfinish(session):
    entry = session.config.stash.get(_BATCH_KEY, None)
    if entry is not None and entry[0].poll() is None:
        entry[0].kill()  # only the subprocess this conftest started
        entry[0].communicate()


_BATCH_KEY = pytest.StashKey[tuple]()


def pytest_terminal_summary(terminalreporter):
    """How many compilations the session's cache spared the test processes, and their time."""
    import glob

    saved = []
    for path in glob.glob(os.path.join(_SESSION_CACHE, "saved-*.txt")):
        with open(path) as f:
            saved += [float(line) for line in f if line.strip()]
    if saved:
        terminalreporter.write_line(
            f"compilation cache: {len(saved)} programs loaded in the test processes, "
            f"{sum(saved):.0f} s of compilation saved"
        )


@pytest.fixture
def batch_step_run(request):
    """(returncode, stdout, stderr) of the background batch run; fails the test on a hang."""
    entry = request.config.stash.get(_BATCH_KEY, None)
    if entry is None:
        pytest.fail("the batch subprocess was not started at collection")
    proc, t0 = entry
    try:
        out, err = proc.communicate(timeout=max(1.0, BATCH_TIMEOUT_S - (time.monotonic() - t0)))
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(
            f"jit(vmap(step)) at batch {BATCH_SIZE} did not finish {BATCH_TIMEOUT_S} s "
            "after launch (hang?)"
        )
    return SimpleNamespace(
        returncode=proc.returncode, stdout=out, stderr=err, n=BATCH_SIZE, steps=BATCH_STEPS
    )
