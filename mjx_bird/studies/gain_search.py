"""Guidance gains for a vehicle and aerodynamic model: CMA-ES (evosax) over batched flights from
the perch.

Each generation is one vmapped population of free flights (``envelope.fly_population``), every
member released at rest from the perch under the cosine generator and the guidance law holding
the perch altitude, with its own gains. A member's cost (``flight_cost``) is its mean altitude
error over the flight after ``settle_s`` plus the time it spent outside the band, and a crash
costs more than any flight that lasts: ``CRASH_COST`` plus the seconds it did not fly. Only the
search's own gains vary; every other gain is the base's.

The gains a search returns are the best member it flew (a state the simulation produced); they
are checked by flying them, ``mjx-bird fly --aero MODEL --seconds 60``.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.studies import envelope

#: Cost of a crash, above any flight that lasts (mean errors of metres).
CRASH_COST = 100.0

#: The gains searched by default: the trim and the longitudinal loops.
SEARCH_GAINS = (
    "delta_trim",
    "delta_max",
    "k_v",
    "k_z",
    "k_vz",
    "v_ref",
    "v_flap",
    "theta_trim",
    "theta_dive",
    "tau_theta",
    "k_zt",
    "k_vzt",
    "k_tb",
    "k_q",
    "k_sw",
    "twist_trim",
    "spread_trim",
)


@dataclasses.dataclass(frozen=True)
class SearchConfig:
    """A gain search: which gains, how far (``spread`` of each as a fraction of its base value,
    at least ``floor``), population, generations, flight length and the altitude band."""

    names: tuple[str, ...] = SEARCH_GAINS
    spread: float = 0.25
    floor: float = 0.02
    population: int = 16
    generations: int = 12
    seconds: float = 24.0
    settle_s: float = 15.0
    band_m: tuple[float, float] = (-1.0, 2.0)
    seed: int = 0

    def validate(self) -> "SearchConfig":
        unknown = [n for n in self.names if n not in G.traced_fields(G.GuidanceGains)]
        if unknown:
            raise ValueError(f"unknown guidance gains: {', '.join(unknown)}")
        if self.population < 4 or self.generations < 1:
            raise ValueError("population must be >= 4 and generations >= 1")
        if not 0 < self.settle_s < self.seconds:
            raise ValueError(
                f"settle_s must be in (0, seconds = {self.seconds:g}), got {self.settle_s}"
            )
        return self


def scales(base: G.GuidanceGains, cfg: SearchConfig) -> np.ndarray:
    """Each searched gain's step for x = 1: ``spread`` times |base|, at least ``floor``."""
    return np.array([max(abs(float(getattr(base, n))) * cfg.spread, cfg.floor) for n in cfg.names])


def gains_of(base: G.GuidanceGains, cfg: SearchConfig, x) -> G.GuidanceGains:
    """The gains at search point(s) x (..., len(names)): base + scale x, with a member axis if x
    has one."""
    x = jnp.asarray(x, jnp.float32)
    s = jnp.asarray(scales(base, cfg), jnp.float32)
    lead = x.shape[:-1]
    g = jax.tree.map(lambda v: jnp.full(lead, v, jnp.float32), base)
    return g.replace(
        **{
            n: jnp.asarray(getattr(base, n), jnp.float32) + s[i] * x[..., i]
            for i, n in enumerate(cfg.names)
        }
    )


def flight_cost(
    z, t, fail, fail_time, z_ref: float, seconds: float, cfg: SearchConfig
) -> np.ndarray:
    """Per member: mean |z - z_ref| (m) after ``settle_s`` plus the fraction of that time spent
    outside ``band_m`` (times 10); a crash: ``CRASH_COST`` plus the seconds not flown."""
    after = t >= cfg.settle_s
    err = np.abs(z[:, after] - z_ref)
    lo, hi = cfg.band_m
    out = (z[:, after] - z_ref < lo) | (z[:, after] - z_ref > hi)
    cost = err.mean(axis=1) + 10.0 * out.mean(axis=1)
    crashed = (fail != 0) | ~np.isfinite(cost)
    ft = np.where(np.isfinite(fail_time), fail_time, 0.0)
    return np.where(crashed, CRASH_COST + (seconds - ft), cost)


def evaluate(bird, base: G.GuidanceGains, cfg: SearchConfig, x) -> tuple[np.ndarray, dict]:
    """Fly the members x (P, len(names)); returns (costs (P,), the population's flight)."""
    n = int(np.shape(x)[0])
    ecfg = envelope.EnvelopeConfig(speeds=(base.v_ref,) * n, seconds=cfg.seconds)
    flown = envelope.fly_population(bird, ecfg, gains=gains_of(base, cfg, x))
    z = flown["com"][..., 2]
    cost = flight_cost(
        z,
        flown["time"],
        flown["fail"],
        flown["fail_time"],
        bird.morph.perch_height,
        cfg.seconds,
        cfg,
    )
    return cost, flown


def cma_search(dim: int, population: int, generations: int, seed: int, evaluate, log=None):
    """CMA-ES (evosax) over x in R^dim from x = 0 (unit initial step), ``evaluate(x (P, dim))
    -> costs (P,)`` one batched population per generation; x = 0 itself is flown in the first.
    Returns (best cost, best x (dim,), history: per generation best and median cost, crashes
    (costs >= ``CRASH_COST``) and the best so far)."""
    from evosax.algorithms import CMA_ES

    algo = CMA_ES(population, jnp.zeros(dim))
    params = algo.default_params.replace(std_init=jnp.asarray(1.0, jnp.float32))
    key = jax.random.PRNGKey(seed)
    es = algo.init(jax.random.fold_in(key, 0), jnp.zeros(dim), params)
    ask = jax.jit(lambda k, es: algo.ask(k, es, params))
    tell = jax.jit(lambda k, x, f, es: algo.tell(k, x, f, es, params))
    best = (np.inf, np.zeros(dim))
    history = []
    for g in range(generations):
        k1, k2 = jax.random.split(jax.random.fold_in(key, g + 1))
        x, es = ask(k1, es)
        if g == 0:
            x = x.at[0].set(0.0)  # the base itself is flown in the first generation
        cost = np.asarray(evaluate(np.asarray(x)), np.float64)
        es, _ = tell(k2, x, jnp.asarray(np.minimum(cost, 1e6), jnp.float32), es)
        i = int(np.argmin(cost))
        if cost[i] < best[0]:
            best = (float(cost[i]), np.asarray(x[i]))
        row = {
            "generation": g,
            "best": float(cost[i]),
            "median": float(np.median(cost)),
            "crashed": int(np.sum(cost >= CRASH_COST)),
            "best_so_far": best[0],
        }
        history.append(row)
        if log is not None:
            log(row)
    return best[0], best[1], history


def search(bird, base: G.GuidanceGains | None = None, cfg: SearchConfig = SearchConfig(), log=None):
    """CMA-ES over ``cfg.names`` about ``base`` (default: the guidance's defaults). Returns a dict:
    ``gains`` (the best member's GuidanceGains), ``cost``, ``history`` (per generation: best and
    median cost, crashes)."""
    cfg.validate()
    base = base or G.GuidanceGains()
    cost, x, history = cma_search(
        len(cfg.names),
        cfg.population,
        cfg.generations,
        cfg.seed,
        lambda x: evaluate(bird, base, cfg, x)[0],
        log,
    )
    g = gains_of(base, cfg, x)
    gains = base.replace(**{n: round(float(getattr(g, n)), 4) for n in cfg.names})
    return {"gains": gains, "cost": cost, "x": x.tolist(), "history": history}
