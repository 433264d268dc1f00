"""The settings of ``mjx-bird ga`` (``mjx_bird.cli.ga``): their defaults (``DEFAULTS``) and what
--literal sets (``LITERAL``), their types and ranges checked (``check_types``, ``check_settings``),
the search they make (``search_config``, ``param_overrides``) and its cost estimated before any
folder is made (``estimate``).
"""

from __future__ import annotations

import json
import math

from mjx_bird.ga.algorithm import GENE_LAYOUTS, STEP_ADAPTATIONS
from mjx_bird.ga.config import PLANS, SearchConfig, canonical_optimizer
from mjx_bird.ga.evaluate import SCORES
from mjx_bird.ga.polish import POLISH_MODES
from mjx_bird.ga.reference import ALIGNMENTS
from mjx_bird.physics.mjcf import AERO_MODELS

_TRACE = SearchConfig()
#: Defaults of the settings (None on the command line = not given, so --resume can tell).
DEFAULTS = {
    "wingbeats": 1,  # or "all" on the command line: --reference's whole wingbeats
    "population": _TRACE.population_size,
    "generations": _TRACE.generations,
    "seed": 0,
    "optimizer": _TRACE.optimizer,
    "elitism": _TRACE.elitism,
    "horizon": _TRACE.horizon_degrees,
    "score": _TRACE.score,
    "step": _TRACE.step,
    "genes": _TRACE.genes,
    "reevaluate": _TRACE.reevaluate,
    "wingbeat_horizon": _TRACE.wingbeat_horizon,
    "plan": _TRACE.plan,
    "terminal": _TRACE.terminal,
    "polish": _TRACE.polish,
    "polish_mode": _TRACE.polish_mode,
    "polish_rate": _TRACE.polish_rate,
    "wingbeat_generations": _TRACE.wingbeat_generations,
    "tolerance": _TRACE.tolerance,
    "min_generations": _TRACE.min_generations,
    "literal": False,
    "crossover_rate": None,  # None: the optimiser's default (PaperGA: 0.8)
    "mutation_rate": None,  # PaperGA: 1/18
    "mutation_scale": None,  # PaperGA: 0.1 of the range (the first step when self-adaptive)
    "selection_pressure": None,  # PaperGA: 1.5
    "start_speed": 7.0,  # m/s, forward speed of the start state
    "start": None,  # npz with qpos, qvel (and theta) of the start state
    "delta": 0.3,  # cosine reference: Delta of both wings
    "delta_tail": 0.0,  # cosine reference: Delta of the tail
    "waypoints": None,  # csv/npy (n, 3) m, desired positions instead of the reference
    "reference": None,  # record.npz of a cosine flight: start state and desired positions
    "start_time": None,  # s, where the GA starts in --reference (default: its first step)
    "align": "degree",  # --reference: start at a degree boundary or at a wingbeat's start
    "aero": "paper",  # aerodynamic model (mjcf.AERO_MODELS); --reference: the record's own
}
_OPT_PARAMS = ("crossover_rate", "mutation_rate", "mutation_scale", "selection_pressure")
#: What --literal sets (Algorithm 5.1 as printed), from ``SearchConfig.literal``.
_LITERAL = SearchConfig.literal()
LITERAL = {
    "genes": _LITERAL.genes,
    "horizon": _LITERAL.horizon_degrees,
    "score": _LITERAL.score,
    "step": _LITERAL.step,
    "elitism": _LITERAL.elitism,
    "reevaluate": _LITERAL.reevaluate,
    "wingbeat_horizon": _LITERAL.wingbeat_horizon,
    "plan": _LITERAL.plan,
    "terminal": _LITERAL.terminal,
    "polish": _LITERAL.polish,
    "wingbeat_generations": _LITERAL.wingbeat_generations,
    "tolerance": _LITERAL.tolerance,
    "min_generations": _LITERAL.min_generations,
}


#: A search estimated to take longer than this (s) needs --force (as a sweep does).
MAX_WALL_S = 24 * 3600.0


def estimate(settings: dict, force: bool = False) -> dict:
    """Simulated member-steps of a new search (degrees x generations x population x horizon
    degrees x steps per degree) and a rough wall time (s, at ``flight.STEPS_PER_WALL_SECOND``);
    ValueError past ``MAX_WALL_S`` unless ``force``."""
    from mjx_bird.physics.model import Physics
    from mjx_bird.runs import flight

    degrees = 360 * settings["wingbeats"]
    steps = (
        degrees
        * settings["generations"]
        * settings["population"]
        * settings["horizon"]
        * Physics().steps_per_degree
    )
    wall = steps / flight.STEPS_PER_WALL_SECOND
    if wall > MAX_WALL_S and not force:
        raise ValueError(
            f"{degrees:,} degrees x {settings['generations']:,} generations x "
            f"{settings['population']:,} individuals x {settings['horizon']} degrees of horizon "
            f"is roughly {wall / 3600:,.0f} h of computing (limit {MAX_WALL_S / 3600:.0f} h); "
            "fewer wingbeats, generations or individuals, or pass --force"
        )
    return {"member_steps": steps, "wall_s": wall}


#: The type of every setting (settings.json of a resumed run is checked against it):
#: int, float, bool, str, or "path" (a file name or null); a float setting may be null where its
#: default is.
_TYPES = {
    **{k: int for k in ("wingbeats", "population", "generations", "seed", "elitism", "horizon")},
    **{k: int for k in ("wingbeat_generations", "min_generations", "polish")},
    **{k: float for k in ("tolerance", "terminal", "start_speed", "delta", "delta_tail")},
    **{k: float for k in ("polish_rate", "start_time", *_OPT_PARAMS)},
    **{k: bool for k in ("reevaluate", "wingbeat_horizon", "literal")},
    **{k: str for k in ("optimizer", "score", "step", "genes", "plan", "polish_mode")},
    **{k: str for k in ("align", "aero")},
    **{k: "path" for k in ("start", "waypoints", "reference")},
}
_CHOICES = {
    "score": SCORES,
    "step": STEP_ADAPTATIONS,
    "genes": GENE_LAYOUTS,
    "plan": PLANS,
    "polish_mode": POLISH_MODES,
    "align": ALIGNMENTS,
    "aero": AERO_MODELS,
}


def check_types(settings: dict, source: str) -> None:
    """ValueError (one line naming ``source`` and the key) unless every setting has its type
    (``_TYPES``) and every choice is one of its values."""
    for k, kind in _TYPES.items():
        v = settings.get(k)
        nullable = kind == "path" or (kind is float and DEFAULTS[k] is None)
        if v is None and nullable:
            continue
        if kind == "path":
            ok, want = isinstance(v, str), "a file name or null"
        elif kind is bool:
            ok, want = isinstance(v, bool), "true or false"
        elif kind is int:
            ok, want = isinstance(v, int) and not isinstance(v, bool), "an integer"
        elif kind is float:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            want = "a finite number" + (" or null" if nullable else "")
        else:
            ok, want = isinstance(v, str), "a string"
        if ok and k in _CHOICES and v not in _CHOICES[k]:
            ok, want = False, "one of " + ", ".join(_CHOICES[k])
        if not ok:
            raise ValueError(f"{source}: {k} must be {want}, got {json.dumps(v)}")


def physics(settings: dict):
    """The ``mjcf.Physics`` the search flies: the vehicle's on the settings' aerodynamic model,
    at that model's preset wingbeat frequency (which sets the physics step, as ``fly`` and
    ``track`` have it: a record of either is traced on its own step)."""
    from mjx_bird import presets

    return presets.physics("seagull_vehicle", settings["aero"])


def reference_aero(settings: dict, given: dict) -> dict:
    """``settings`` with --reference's record on the model that flew it: ``aero`` the record's
    own (``record.aero_model``) where --aero is left out; ValueError (one line naming both) where
    --aero names another."""
    if not settings.get("reference"):
        return settings
    from mjx_bird.io.record import aero_model

    flown = aero_model(settings["reference"])
    if given.get("aero", flown) != flown:
        raise ValueError(
            f"--aero {given['aero']}: {settings['reference']} was flown on the {flown} model; "
            f"the GA traces a record on its own model: leave --aero out or give --aero {flown}"
        )
    return {**settings, "aero": flown}


def whole_wingbeats(settings: dict) -> int:
    """``--wingbeats all``: the whole wingbeats --reference's record holds after --start-time
    (its first step by default) on the settings' physics step; ValueError without --reference
    or where it holds none."""
    if not settings.get("reference"):
        raise ValueError("--wingbeats all traces a recorded flight to its end: give --reference")
    from mjx_bird.ga.reference import start_step
    from mjx_bird.io.record import read_record

    t = read_record(settings["reference"])[0]["time"]
    t0 = float(t[0]) if settings.get("start_time") is None else settings["start_time"]
    ph = physics(settings)
    _, available = start_step(t, t0, ph.steps_per_degree, ph.timestep, settings["align"])
    if available < 360:
        raise ValueError(
            f"--wingbeats all: {settings['reference']} holds {available} degrees after "
            f"t = {t0:g} s, less than one wingbeat"
        )
    return available // 360


def search_config(settings: dict) -> SearchConfig:
    return SearchConfig(
        population_size=settings["population"],
        generations=settings["generations"],
        optimizer=settings["optimizer"],
        elitism=settings["elitism"] if settings["optimizer"] == "paper_ga" else 0,
        horizon_degrees=settings["horizon"],
        score=settings["score"],
        step=settings["step"],
        genes=settings["genes"],
        reevaluate=bool(settings["reevaluate"]),
        wingbeat_horizon=bool(settings["wingbeat_horizon"]),
        plan=settings["plan"],
        terminal=float(settings["terminal"]),
        polish=settings["polish"],
        polish_mode=settings["polish_mode"],
        polish_rate=float(settings["polish_rate"]),
        wingbeat_generations=settings["wingbeat_generations"],
        tolerance=float(settings["tolerance"]),
        min_generations=settings["min_generations"],
    )


def param_overrides(settings: dict) -> dict:
    return {k: settings[k] for k in _OPT_PARAMS if settings.get(k) is not None}


def _finite(settings: dict, key: str, lo: float, hi: float, lo_open=False) -> None:
    v = settings.get(key)
    if v is None:
        return
    ok = math.isfinite(v) and (lo < v if lo_open else lo <= v) and v <= hi
    if not ok:
        left = "(" if lo_open else "["
        raise ValueError(f"--{key.replace('_', '-')} must be in {left}{lo:g}, {hi:g}], got {v}")


def check_settings(settings: dict) -> None:
    """Raise ValueError (naming the allowed range) for a bad setting, before anything is built."""
    canonical_optimizer(settings["optimizer"])
    if settings["population"] < 2 or settings["population"] > 100_000:
        raise ValueError(f"--population must be in [2, 100000], got {settings['population']}")
    if settings["generations"] < 1 or settings["generations"] > 100_000:
        raise ValueError(f"--generations must be in [1, 100000], got {settings['generations']}")
    if not 0 <= settings["min_generations"] <= settings["generations"]:
        raise ValueError(
            f"--min-generations must be in [0, --generations = {settings['generations']}], "
            f"got {settings['min_generations']}"
        )
    if not 1 <= settings["wingbeats"] <= 1000:
        raise ValueError(f"--wingbeats must be in [1, 1000], got {settings['wingbeats']}")
    if not 0 <= settings["seed"] < 2**31:
        raise ValueError(f"--seed must be in [0, 2**31), got {settings['seed']}")
    for k in ("crossover_rate", "mutation_rate", "mutation_scale"):
        _finite(settings, k, 0.0, 1.0)
    _finite(settings, "selection_pressure", 1.0, 2.0)
    _finite(settings, "delta", 0.0, 1.0, lo_open=True)
    _finite(settings, "delta_tail", 0.0, 1.0)
    _finite(settings, "start_speed", 0.0, 30.0)
    _finite(settings, "tolerance", 0.0, 10.0)
    _finite(settings, "terminal", 0.0, 100.0)
    _finite(settings, "polish_rate", 0.0, 1.0, lo_open=True)
    if not 0 <= settings["polish"] <= 1000:
        raise ValueError(f"--polish must be in [0, 1000], got {settings['polish']}")
    _finite(settings, "start_time", 0.0, 3600.0)
    if settings["optimizer"] != "paper_ga":
        bad = [
            k
            for k in ("mutation_rate", "mutation_scale", "selection_pressure")
            if settings.get(k) is not None
        ]
        if bad:
            raise ValueError(f"--{bad[0].replace('_', '-')} applies to paper_ga only")
    if settings.get("reference"):
        if settings.get("waypoints") or settings.get("start"):
            raise ValueError(
                "--reference gives the start and the desired positions: leave out "
                "--waypoints and --start"
            )
    elif settings.get("start_time") is not None or settings.get("align") != "degree":
        raise ValueError("--start-time and --align apply to --reference only")
    search_config(settings).validate()
