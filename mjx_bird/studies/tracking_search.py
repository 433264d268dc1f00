"""Guidance gains for path tracking: CMA-ES (evosax) over batched tracking flights of the paper's
three paths (Tables 4-6), each generation one vmapped population per path.

Every member flies each path from the perch as ``mjx-bird track`` does (``robustness.fly_airs``,
still air), with the search's gains over the base's. A member's cost on a path is the largest 3D
error at the paper's tabled points (``tabled_max_error``) divided by a reference figure of that
path (the paper model's, so 1.5 is the resolve of the unsteady model's tracking); its cost is the
largest over the paths plus a tenth of their mean. A member that crashes, misses a point or
passes a joint's stops on any path costs ``gain_search.CRASH_COST`` plus its mean 3D distance
from the path (m), so that failed members are ranked too.

The gains a search returns are the best member it flew (a state the simulation produced); they
are checked by flying them, ``python experiments/tracking.py --aero MODEL``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.runs import tracking
from mjx_bird.studies import gain_search, robustness

#: The gains searched by default: the take-off dive's pitch, the altitude and pitch loops, the
#: heading and bank loops and the turn and climb feed-forwards (not ``v_flap``: on the unsteady
#: model 6 % more of it leaves the vehicle below the paths' first point 30 s after release).
TRACK_GAINS = (
    "theta_dive",
    "delta_trim",
    "k_z",
    "k_vz",
    "theta_trim",
    "k_zt",
    "k_vzt",
    "k_psi",
    "k_phi",
    "k_ff",
    "k_ffg",
)

#: Steps of gains whose base may be 0 (x = 1 moves them this far).
STEPS = {"k_ff": 0.1, "k_ffg": 0.1, "k_ffz": 0.05, "k_zi": 0.005, "k_bank": 0.05}

PATHS = ("straight_climb", "turn_right", "turn_left")


@dataclasses.dataclass(frozen=True)
class TrackSearchConfig:
    """A tracking gain search: which gains, how far (``spread`` of each as a fraction of its
    base value, at least ``floor``; ``STEPS`` for gains whose base may be 0), population,
    generations, the paths."""

    names: tuple[str, ...] = TRACK_GAINS
    spread: float = 0.25
    floor: float = 0.02
    population: int = 10
    generations: int = 10
    paths: tuple[str, ...] = PATHS
    seed: int = 0

    def validate(self) -> "TrackSearchConfig":
        unknown = [n for n in self.names if n not in G.traced_fields(G.GuidanceGains)]
        if unknown:
            raise ValueError(f"unknown guidance gains: {', '.join(unknown)}")
        tabled = set(tracking.paper_table())
        bad = [p for p in self.paths if p not in tabled]
        if bad:
            raise ValueError(f"paths without tabled points: {bad}; choose from {sorted(tabled)}")
        if self.population < 4 or self.generations < 1:
            raise ValueError("population must be >= 4 and generations >= 1")
        return self


def scales(base: G.GuidanceGains, cfg: TrackSearchConfig) -> np.ndarray:
    """Each searched gain's step for x = 1."""
    return np.array(
        [STEPS.get(n, max(abs(float(getattr(base, n))) * cfg.spread, cfg.floor)) for n in cfg.names]
    )


def variants_of(base: G.GuidanceGains, cfg: TrackSearchConfig, x) -> list[dict]:
    """One gain variant (``robustness.fly_airs``) per row of x (P, len(names)): the base's
    fields that differ from the defaults, the searched ones at base + scale x."""
    fields = presets.changed_fields(base, G.GuidanceGains())
    s = scales(base, cfg)
    return [
        {
            **fields,
            **{n: float(getattr(base, n)) + float(s[i] * row[i]) for i, n in enumerate(cfg.names)},
        }
        for row in np.asarray(x, np.float64)
    ]


def tabled_max_error(name: str, metrics: dict) -> float:
    """The largest 3D error (m) at the paper's tabled points of path ``name``."""
    return tracking.tabled_max_error_3d(tracking.compare_with_paper(name, metrics))


def member_cost(name: str, result: dict, reference: dict) -> float:
    """One member's cost on path ``name`` from its ``robustness.case_metrics`` ``result``."""
    if not result["ok"]:
        err = result["mean_error_3d_m"]
        return gain_search.CRASH_COST + (float(err) if np.isfinite(err) else 100.0)
    return tabled_max_error(name, result["_metrics"]) / reference[name]


def evaluate(bird, jobs: dict, base, cfg: TrackSearchConfig, x, reference: dict):
    """Fly the members x (P, len(names)) on every path of ``jobs`` (name -> points). Returns
    (costs (P,), per path the members' costs (P,))."""
    variants = variants_of(base, cfg, x)
    per = {}
    for name, pts in jobs.items():
        res = robustness.gain_trials(bird, pts, variants)
        per[name] = np.array([member_cost(name, r, reference) for r in res])
    c = np.stack(list(per.values()))
    return c.max(axis=0) + 0.1 * c.mean(axis=0), per


def search(bird, base: G.GuidanceGains, reference: dict, cfg=TrackSearchConfig(), log=None):
    """CMA-ES over ``cfg.names`` about ``base``; ``reference``: path name -> the tabled error (m)
    a cost of 1 stands for. Returns a dict: ``gains`` (the best member's GuidanceGains),
    ``cost``, ``per_path`` (the best member's cost on each path), ``history``."""
    cfg.validate()
    jobs = dict(paths.report_paths(bird.morph.perch_height, list(cfg.paths), False))
    best = {"cost": np.inf, "per_path": None}  # the best member's costs, as cma_search picks it

    def cost_of(x):
        total, per = evaluate(bird, jobs, base, cfg, x, reference)
        i = int(np.argmin(total))
        if total[i] < best["cost"]:
            best.update(cost=float(total[i]), per_path={k: float(v[i]) for k, v in per.items()})
        return total

    cost, x, history = gain_search.cma_search(
        len(cfg.names), cfg.population, cfg.generations, cfg.seed, cost_of, log
    )
    v = variants_of(base, cfg, x[None])[0]
    gains = base.replace(**{n: round(v[n], 4) for n in cfg.names})
    return {
        "gains": gains,
        "cost": cost,
        "x": x.tolist(),
        "per_path": best["per_path"],
        "history": history,
    }
