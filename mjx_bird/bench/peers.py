"""The C MuJoCo peers the batched MJX evaluation is measured against (``mjx-bird bench``).

Each peer is timed in repetitions (``rep``) that ``bench`` interleaves with the MJX repetitions
it is compared with, since this machine's speed drifts by up to 2x over minutes; a ratio is then
the median MJX rate over the median peer rate of the repetitions taken at the same times.

- ``CBaseline`` (in ``bench``): one ``MjData`` stepped ``mj_step(..., nstep=n)``, one core, aero
  off, ctrl 0.
- ``CRollout``: ``mujoco.rollout``'s persistent thread pool, one thread per core, stepping a
  population of vehicles (one ``MjData`` per thread), aero off, ctrl 0, open loop: C MuJoCo on
  every core.
- ``CNumpyAero``: one vehicle, C MuJoCo's step split in two (``mj_step1``: kinematics and
  velocities; ``mj_step2``: actuation, acceleration, integration) with the 9-surface
  aerodynamics computed in NumPy in between (``numpy_aero``, float64) and written to
  ``xfrc_applied``: what a C simulator with a Python aerodynamics callback costs per step. The
  aerodynamics come from the state the step starts from, as in ``sim.step``. ctrl 0.

Floor 3 (runs and reports).
"""

from __future__ import annotations

import os
import statistics
import time

import mujoco
import numpy as np


def median_rate(steps: int, times: list[float], start: int = 0, count: int | None = None) -> float:
    """``steps`` over the median of ``times[start:start + count]`` (steps/s)."""
    stop = None if count is None else start + count
    return steps / statistics.median(times[start:stop])


def start_states(mj: mujoco.MjModel, n: int, seed: int = 0) -> np.ndarray:
    """(n, nstate) full physics states at the perch pose, 6 +- 1 m/s forward (as
    ``bench.make_population``)."""
    rng = np.random.default_rng(seed)
    d = mujoco.MjData(mj)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    out = np.empty((n, mujoco.mj_stateSize(mj, spec)))
    for i, v in enumerate(6.0 + rng.uniform(-1, 1, n)):
        mujoco.mj_resetData(mj, d)
        d.qvel[0] = v
        mujoco.mj_getState(mj, d, out[i], spec)
    return out


class CRollout:
    """``n_vehicles`` vehicles x ``n_steps`` steps of ``mujoco.rollout`` on ``nthread`` threads
    (default: one per core). Use as a context manager (or call ``close``): the pool's threads
    live until then."""

    def __init__(
        self, mj: mujoco.MjModel, n_vehicles: int, n_steps: int, nthread: int | None = None
    ):
        from mujoco import rollout

        self.nthread = int(nthread or os.cpu_count() or 1)
        self.mj, self.n_vehicles, self.n_steps = mj, int(n_vehicles), int(n_steps)
        self.data = [mujoco.MjData(mj) for _ in range(self.nthread)]
        self.state0 = start_states(mj, self.n_vehicles)
        self.control = np.zeros((self.n_vehicles, self.n_steps, mj.nu))
        self.out = np.empty((self.n_vehicles, self.n_steps, self.state0.shape[1]))
        self.pool = rollout.Rollout(nthread=self.nthread)
        self.times: list[float] = []

    def run(self) -> np.ndarray:
        """One rollout; the (n_vehicles, n_steps, nstate) states after each step."""
        self.pool.rollout(
            [self.mj] * self.n_vehicles,
            self.data,
            self.state0,
            self.control,
            nstep=self.n_steps,
            state=self.out,
            skip_checks=True,
        )
        return self.out

    def rep(self) -> None:
        t0 = time.perf_counter()
        self.run()
        self.times.append(time.perf_counter() - t0)

    def steps_per_s(self, start: int = 0, count: int | None = None) -> float:
        return median_rate(self.n_vehicles * self.n_steps, self.times, start, count)

    def close(self) -> None:
        self.pool.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class CNumpyAero:
    """One vehicle, ``n_steps`` C MuJoCo steps with NumPy aerodynamics between ``mj_step1`` and
    ``mj_step2``."""

    def __init__(self, mj: mujoco.MjModel, morph, air_density: float, n_steps: int):
        self.mj, self.morph, self.rho, self.n_steps = mj, morph, float(air_density), int(n_steps)
        self.d = mujoco.MjData(mj)
        self.state0 = start_states(mj, 1)[0]
        self.times: list[float] = []

    def run(self) -> np.ndarray:
        """One flight of ``n_steps`` from the start state; its final qpos."""
        from mjx_bird.physics.aero import paper_numpy as numpy_aero

        mj, d = self.mj, self.d
        mujoco.mj_setState(mj, d, self.state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        for _ in range(self.n_steps):
            mujoco.mj_step1(mj, d)
            d.xfrc_applied[:] = numpy_aero.aero(mj, d, self.morph, self.rho)[3]
            mujoco.mj_step2(mj, d)
        return d.qpos.copy()

    def rep(self) -> None:
        t0 = time.perf_counter()
        self.run()
        self.times.append(time.perf_counter() - t0)

    def steps_per_s(self, start: int = 0, count: int | None = None) -> float:
        return median_rate(self.n_steps, self.times, start, count)
