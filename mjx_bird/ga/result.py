"""What a per-degree search produced: ``SearchResult`` (per-degree results, counters, the
committed flight's records) and its filling from a checkpoint.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from mjx_bird.ga import checkpoint as ckpt
from mjx_bird.ga.config import SearchConfig

#: Per-step arrays of the committed flight kept by a search (``sim.rollout``'s records).
RECORD_FIELDS = ("time", "qpos", "qvel", "theta", "com", "ctrl", "xfrc_applied", "q_d")


@dataclasses.dataclass
class SearchResult:
    """Per-degree results (rows 0..degrees_done-1 valid) and counters of a search.

    fitness (n,) m^2; genes (n, n_genes) rad; com (n, 3) m, mass centre of the committed vehicle
    after each degree; times (n,) s, simulation time then; desired (m >= n, 3) m, the desired
    positions (those past degree n only feed the last horizons); evaluations (n,) in each
    degree's generations; population_evaluations (n,) of the initial (degree 0) or re-evaluated
    population; degrees (n,) simulated by each degree's evaluations; generations (n,) run in each
    degree; polish_steps (n,) gradient steps of the memetic step in each degree
    (``SearchConfig.polish``; not evaluations); failed (diverged evaluations, +inf fitness);
    records: the committed flight, per physics step (``RECORD_FIELDS``, n x steps_per_degree
    rows; the format of ``record.npz``).
    Wall times (s, summed over resumed sessions): compile_s (XLA compilation), run_s (the
    degrees' computation), checkpoint_s (writing).
    """

    config: SearchConfig
    seed: int
    degrees_done: int
    fitness: np.ndarray
    genes: np.ndarray
    com: np.ndarray
    times: np.ndarray
    desired: np.ndarray
    evaluations: np.ndarray
    population_evaluations: np.ndarray
    degrees: np.ndarray
    generations: np.ndarray
    polish_steps: np.ndarray
    records: dict
    failed: int
    compile_s: float
    run_s: float
    checkpoint_s: float
    sessions: int
    final_state: Any = None
    opt_state: Any = None

    @property
    def n_degrees(self) -> int:
        return len(self.fitness)

    @property
    def complete(self) -> bool:
        return self.degrees_done == self.n_degrees

    @property
    def generation_evaluations(self) -> int:
        """Evaluations in generations: the paper's P x G x degrees."""
        return int(np.sum(self.evaluations[: self.degrees_done]))

    @property
    def init_evaluations(self) -> int:
        """Evaluations of the initial population (Algorithm 5.1 lines 2-5), P."""
        return int(self.population_evaluations[0]) if self.degrees_done else 0

    @property
    def reevaluations(self) -> int:
        """Evaluations of the carried population on later degrees (``reevaluate``)."""
        return int(np.sum(self.population_evaluations[1 : self.degrees_done]))

    @property
    def ga_evaluations(self) -> int:
        """All evaluations: initial population + generations (+ re-evaluations)."""
        return self.generation_evaluations + int(
            np.sum(self.population_evaluations[: self.degrees_done])
        )

    @property
    def gradient_steps(self) -> int:
        """Gradient steps of the memetic step (``SearchConfig.polish``), all degrees."""
        return int(np.sum(self.polish_steps[: self.degrees_done]))

    @property
    def polish_degrees(self) -> int:
        """Degrees the memetic step simulated forward: H per gradient step, and H for the
        polished genes' last score in each degree that polished (each gradient step also runs
        its reverse pass)."""
        h = self.config.horizon_degrees
        polished = int(np.sum(self.polish_steps[: self.degrees_done] > 0))
        return h * (self.gradient_steps + polished)

    @property
    def simulated_degrees(self) -> int:
        """Degrees simulated: H per evaluation, plus each committed degree once."""
        return int(np.sum(self.degrees[: self.degrees_done])) + self.degrees_done

    def flight(self) -> dict:
        """The committed flight's records up to the degrees done (``record.npz`` fields)."""
        spd = len(self.records["time"]) // max(self.n_degrees, 1)
        return {k: v[: self.degrees_done * spd] for k, v in self.records.items()}


def empty_result(config, seed, desired, n, spd, start) -> SearchResult:
    steps = n * spd
    d = start.data
    shapes = {
        "time": (d.time, ()),
        "qpos": (d.qpos, d.qpos.shape),
        "qvel": (d.qvel, d.qvel.shape),
        "theta": (start.theta, ()),
        "com": (d.qpos, (3,)),
        "ctrl": (d.ctrl, d.ctrl.shape),
        "xfrc_applied": (d.xfrc_applied, d.xfrc_applied.shape),
        "q_d": (d.ctrl, d.ctrl.shape),
    }
    records = {
        k: np.full((steps,) + shape, np.nan, np.asarray(like).dtype)
        for k, (like, shape) in shapes.items()
    }
    return SearchResult(
        config=config,
        seed=int(seed),
        degrees_done=0,
        fitness=np.full(n, np.nan, np.float32),
        genes=np.full((n, config.n_genes), np.nan, np.float32),
        com=np.full((n, 3), np.nan, np.float32),
        times=np.full(n, np.nan, np.float32),
        desired=desired,
        evaluations=np.zeros(n, np.int64),
        population_evaluations=np.zeros(n, np.int64),
        degrees=np.zeros(n, np.int64),
        generations=np.zeros(n, np.int64),
        polish_steps=np.zeros(n, np.int64),
        records=records,
        failed=0,
        compile_s=0.0,
        run_s=0.0,
        checkpoint_s=0.0,
        sessions=1,
    )


def resume_into(res: SearchResult, data: dict, checkpoint: str, fp: dict) -> int:
    if data["fingerprint"] != fp:
        diff = sorted(k for k in fp if data["fingerprint"].get(k) != fp[k])
        raise ValueError(
            f"checkpoint {checkpoint!r} was written with different {', '.join(diff)}; "
            "resume with the settings it was started with"
        )
    for k in ckpt.RESULT_ARRAYS:
        if k in data:  # a checkpoint from before the memetic step has no polish_steps: zeros
            getattr(res, k)[:] = data[k]
    for k in res.records:
        res.records[k][:] = data[f"record_{k}"]
    res.failed = int(data["failed"])
    res.compile_s = float(data["compile_s"])
    res.run_s = float(data["run_s"])
    res.checkpoint_s = float(data["checkpoint_s"])
    res.sessions = int(data["sessions"]) + 1
    res.degrees_done = int(data["degree"])
    return res.degrees_done
