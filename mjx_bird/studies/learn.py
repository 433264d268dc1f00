"""Evolved guidance: the residual policy of ``cosine.policy`` trained by neuroevolution.

Any evosax strategy by name (``ga.config.canonical_optimizer``) searches the policy's flat
weights from zero (the cascade). Each generation draws K episodes (``learn_episodes``: random
way-point paths from cruise, random air, training seeds only) from the run's seed and the
generation's number; every member of the population, the strategy's current mean and the zero
policy (the cascade) fly all K in one vmapped batch (members x episodes flattened), and a
member's fitness is its mean score over the K. The mean's and the cascade's scores on the same
episodes make the training curve. A checkpoint (the strategy's state, the curve) is written
atomically every ``checkpoint_every`` generations; every random draw derives from (seed,
generation), so a resumed run ends exactly as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax
from evosax.algorithms import algorithms as EVOSAX_ALGORITHMS

from mjx_bird.cosine import policy as PL
from mjx_bird.ga.config import canonical_optimizer
from mjx_bird.io import policy_file, writers
from mjx_bird.studies import learn_episodes as E

#: The curve's columns (one row per generation).
CURVE = (
    "generation",
    "best",
    "median",
    "mean_policy",
    "cascade",
    "mean_policy_crashes",
    "cascade_crashes",
    "mean_policy_distance_m",
    "cascade_distance_m",
    "wall_s",
)
CHECKPOINT_VERSION = 1
#: The files a training writes into its folder.
OUTPUTS = ("checkpoint.npz", "curve.csv", "curve.png", "policy.npz", "policy.json")
LIMITS = {
    "population": (4, 512),
    "generations": (1, 10_000),
    "episodes": (1, 256),
    "episode_s": (0.1, 60.0),
}


@dataclasses.dataclass(frozen=True)
class LearnConfig:
    """A training run's settings (all but ``generations`` must match to resume)."""

    strategy: str = "Open_ES"
    population: int = 32
    generations: int = 60
    episodes: int = 4
    episode_s: float = 5.0
    seed: int = 0
    sigma: float = 0.03  # the strategy's first search step, in weight units
    learning_rate: float = 0.01  # of the gradient-based strategies' optimiser (Adam)
    hidden: tuple = (32, 32)
    shells: int = 32  # turbulence wavenumber shells of the training air
    checkpoint_every: int = 2
    fixed_episodes: bool = False  # every generation flies generation 0's episodes
    aero: str = "paper"
    morphology: str = "seagull_vehicle"

    def validate(self) -> LearnConfig:
        canonical_optimizer(self.strategy)
        if self.strategy == "paper_ga":
            raise ValueError("strategy must be an evosax algorithm, not paper_ga")
        for name, (lo, hi) in LIMITS.items():
            v = getattr(self, name)
            if not (lo <= v <= hi):
                raise ValueError(f"{name} must be in [{lo:g}, {hi:g}], got {v}")
        if canonical_optimizer(self.strategy) == "Open_ES" and self.population % 2:
            raise ValueError(f"population must be even for Open_ES, got {self.population}")
        if not 0.0 < self.sigma <= 1.0:
            raise ValueError(f"sigma must be in (0, 1], got {self.sigma}")
        PL.PolicySpec(tuple(self.hidden)).validate()
        return self

    @property
    def spec(self) -> PL.PolicySpec:
        return PL.PolicySpec(tuple(self.hidden))

    def fingerprint(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("generations")
        d["hidden"] = list(self.hidden)
        d["strategy"] = canonical_optimizer(self.strategy)
        return {"version": CHECKPOINT_VERSION, "config": d}


def make_strategy(config: LearnConfig):
    """(algorithm, its params) of ``config.strategy`` over the policy's weights, from zero."""
    name = canonical_optimizer(config.strategy)
    cls = EVOSAX_ALGORITHMS[name]
    sol = jnp.zeros(config.spec.n_params)
    import inspect

    kw = {}
    if "optimizer" in inspect.signature(cls.__init__).parameters:
        kw["optimizer"] = optax.adam(config.learning_rate)
    if "std_schedule" in inspect.signature(cls.__init__).parameters:
        kw["std_schedule"] = optax.constant_schedule(config.sigma)
    algo = cls(config.population, sol, **kw)
    params = algo.default_params
    if hasattr(params, "std_init"):
        params = params.replace(std_init=jnp.asarray(config.sigma))
    return algo, params


def _init(algo, key, config: LearnConfig, params):
    """The strategy's first state: a distribution at zero (the cascade), or for a
    population-based one a population drawn about zero with spread ``sigma``, unevaluated."""
    from evosax.algorithms.population_based.base import PopulationBasedAlgorithm

    n = config.spec.n_params
    if isinstance(algo, PopulationBasedAlgorithm):
        pop = config.sigma * jax.random.normal(key, (config.population, n))
        return algo.init(key, pop, jnp.full((config.population,), jnp.inf), params)
    return algo.init(key, jnp.zeros(n), params)


def _mean(state):
    if hasattr(state, "mean"):
        return state.mean
    return state.best_solution


class Trainer:
    """One training run: ``step(g)`` flies generation g; ``state`` the strategy's."""

    def __init__(self, bird, config: LearnConfig):
        self.bird, self.config = bird, config.validate()
        self.algo, self.params = make_strategy(config)
        self.key = jax.random.key(config.seed)
        k_init = jax.random.fold_in(self.key, 2**20)
        self.state = _init(self.algo, k_init, config, self.params)
        self.starts = E.start_states(bird, config.morphology)
        n = int(round(config.episode_s / bird.dt))
        self.program = E.batch_program(bird, config.spec, n)
        self.curve: list[dict] = []

    def episodes(self, g: int):
        rng = np.random.default_rng([self.config.seed, 0 if self.config.fixed_episodes else g])
        c = self.config
        return E.sample_episodes(
            self.bird, rng, self.starts, c.episodes, c.episode_s, c.morphology, c.shells
        )

    def step(self, g: int) -> dict:
        """Generation g: ask, fly the population, the mean and the cascade, tell."""
        t0 = time.time()
        c = self.config
        k = jax.random.fold_in(self.key, g)
        k_ask, k_tell = jax.random.split(k)
        x, st = self.algo.ask(k_ask, self.state, self.params)
        members = jnp.concatenate([x, _mean(self.state)[None], jnp.zeros((1, x.shape[1]))])
        ep, _ = self.episodes(g)
        w, e = E.flatten(members, ep)
        score, dist, failed, _, _ = jax.device_get(self.program(w, e))
        shape = (members.shape[0], c.episodes)
        score, dist, failed = (np.asarray(a).reshape(shape) for a in (score, dist, failed))
        fit = score.mean(1)
        self.state, _ = self.algo.tell(k_tell, x, jnp.asarray(fit[: c.population]), st, self.params)
        row = {
            "generation": g,
            "best": float(fit[: c.population].min()),
            "median": float(np.median(fit[: c.population])),
            "mean_policy": float(fit[-2]),
            "cascade": float(fit[-1]),
            "mean_policy_crashes": int(failed[-2].sum()),
            "cascade_crashes": int(failed[-1].sum()),
            "mean_policy_distance_m": float(dist[-2].mean()),
            "cascade_distance_m": float(dist[-1].mean()),
            "wall_s": time.time() - t0,
        }
        self.curve.append(row)
        return row

    @property
    def weights(self) -> np.ndarray:
        return np.asarray(_mean(self.state), np.float32)

    # -- checkpoints --------------------------------------------------------------------------

    def save(self, path: str, done: int) -> None:
        leaves = jax.tree.leaves(self.state)
        arrays = {f"leaf_{i:04d}": np.asarray(x) for i, x in enumerate(leaves)}
        arrays["fingerprint"] = np.asarray(json.dumps(self.config.fingerprint(), sort_keys=True))
        arrays["done"] = np.asarray(done, np.int64)
        arrays["curve"] = np.asarray([[r[k] for k in CURVE] for r in self.curve], np.float64)
        arrays["curve"] = arrays["curve"].reshape(len(self.curve), len(CURVE))
        writers.write_npz(path, arrays)

    def load(self, path: str, data: dict | None = None) -> int:
        """Restore the checkpoint at ``path`` (``data``: its arrays, already read by
        ``read_checkpoint``); returns the generations it has done."""
        if data is None:
            data = read_checkpoint(path, self.config)
        leaves_t, treedef = jax.tree.flatten(self.state)
        leaves = []
        for i, t in enumerate(leaves_t):
            a = data.get(f"leaf_{i:04d}")
            if a is None or a.shape != t.shape or a.dtype != t.dtype:
                raise ValueError(f"{path}: strategy state array {i} does not match")
            leaves.append(jnp.asarray(a))
        self.state = jax.tree.unflatten(treedef, leaves)
        self.curve = [
            {k: (int(v) if k in _INT_COLUMNS else float(v)) for k, v in zip(CURVE, row)}
            for row in data["curve"]
        ]
        return int(data["done"])


def read_checkpoint(path: str, config: LearnConfig) -> dict:
    """The arrays of the learn checkpoint at ``path``, refused (ValueError, one line) if it is
    not one or holds a run of other settings than ``config``: checked before anything flies."""
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
        fp = json.loads(str(data["fingerprint"]))
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ValueError(f"{path} is not a readable learn checkpoint ({e})") from None
    if fp != config.fingerprint():
        raise ValueError(f"{path} is a checkpoint of other settings: {fp.get('config')}")
    return data


_INT_COLUMNS = ("generation", "mean_policy_crashes", "cascade_crashes")


def train(bird, config: LearnConfig, out: str, resume: bool = False, progress=True, meta=None):
    """Train into ``out``: checkpoint.npz (every ``checkpoint_every`` generations and at the
    end), curve.csv, curve.png, policy.npz + policy.json (the final mean). Returns the summary
    dict. With ``resume``, continue from out/checkpoint.npz."""
    os.makedirs(out, exist_ok=True)
    ckpt = os.path.join(out, "checkpoint.npz")
    t_start = time.time()
    data = read_checkpoint(ckpt, config) if resume else None
    tr = Trainer(bird, config)
    done = tr.load(ckpt, data) if resume else 0
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=config.generations, initial=done, unit="gen", desc="learn")
        bar.set_postfix_str("compiling the batch (~1-3 min)")
    for g in range(done, config.generations):
        row = tr.step(g)
        if bar is not None:
            bar.set_postfix_str(f"mean {row['mean_policy']:.3f} cascade {row['cascade']:.3f}")
            bar.update(1)
        if (g + 1) % config.checkpoint_every == 0 or g + 1 == config.generations:
            tr.save(ckpt, g + 1)
            write_results(out, tr, config, time.time() - t_start, meta or {}, plot=False)
    if bar is not None:
        bar.close()
    return write_results(out, tr, config, time.time() - t_start, meta or {})


def write_results(out, tr: Trainer, config: LearnConfig, wall: float, meta: dict, plot=True):
    """curve.csv (and with ``plot`` curve.png), policy.npz + policy.json of the strategy's mean
    now; returns the summary."""
    writers.write_dicts(os.path.join(out, "curve.csv"), tr.curve, "%.6g")
    if plot:
        _plot_curve(os.path.join(out, "curve.png"), tr.curve)
    policy_meta = {
        "architecture": config.spec.to_dict(),
        "aero": config.aero,
        "morphology": config.morphology,
        "design": "residual on the cascade (cosine.policy)",
        "training": {**dataclasses.asdict(config), "hidden": list(config.hidden), **meta},
    }
    policy_file.write_policy(os.path.join(out, "policy.npz"), tr.weights, policy_meta)
    last = tr.curve[-1] if tr.curve else {}
    return {
        "generations": len(tr.curve),
        "wall_time_s": wall,
        "generations_wall_s": float(sum(r["wall_s"] for r in tr.curve)),
        "last": last,
        "n_params": config.spec.n_params,
        "files": list(OUTPUTS),
    }


def _plot_curve(path: str, curve: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = [r["generation"] for r in curve]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(g, [r["cascade"] for r in curve], "k-", label="cascade (zero policy)")
    ax.plot(g, [r["mean_policy"] for r in curve], "C0-", label="policy (strategy mean)")
    ax.plot(g, [r["best"] for r in curve], "C1:", label="best member")
    ax.set_xlabel("generation")
    ax.set_ylabel("score on the generation's episodes (lower is better)")
    ax.set_yscale("log")
    ax.legend()
    fig.tight_layout()
    with writers.atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
