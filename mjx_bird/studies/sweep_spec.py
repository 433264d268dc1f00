"""The spec of a parameter sweep (``mjx_bird.studies.sweep``): what to vary and how, checked;
its cases; its chunks; its fingerprint; its memory and time, estimated before anything is built
(``estimate``).

A spec (JSON) names the parameters to vary and how: a full grid, or a seeded random sample.
Every *case* is one flight from the perch under the cosine generator, the guidance law and the
path follower (as ``mjx-bird track`` flies), for ``seconds`` of simulated time.

Parameters (``parameter_names()``): every field of ``guidance.GuidanceGains`` and
``follower.FollowerGains`` (traced: cases differing only in them share one compiled program),
``start_speed`` (m/s, forward, at release), ``path`` (a built-in path or a CSV file, relative to
the spec's folder) and ``frequency_hz`` (the flapping frequency: a model setting, it fixes the
timestep, so each value is its own model).

Batches (``plan``): cases that share a model and a path form a group; a group is cut into chunks
of ``chunk_size`` cases, each chunk one population. Different paths are not batched together: the
follower's segment count is a static size and its way-points are baked into the program; padding
paths to one length would change how the follower extrapolates past a path's end.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os

import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine.follower import FollowerGains
from mjx_bird.io import readers
from mjx_bird.physics import mjcf
from mjx_bird.runtime import parallel

#: Spec keys and their defaults (``seconds`` in s of simulated time per case).
SPEC_DEFAULTS = {
    "sample": "grid",
    "samples": None,
    "seed": 0,
    "seconds": 1.0,
    "chunk_size": 64,
    "morphology": "seagull_vehicle",
    "steps_per_degree": 1,
    "eq5": "range",
    "aero": "paper",
    "parameters": None,
}
SAMPLINGS = ("grid", "random")
#: Bounds of a spec: cases per sweep, seconds per case, cases per chunk.
MAX_CASES = 1_000_000
MAX_SECONDS = 600.0
MAX_CHUNK = 100_000
#: start_speed bounds, m/s (cruise is about 6-8 m/s).
MAX_START_SPEED = 30.0
_GUIDANCE = G.traced_fields(G.GuidanceGains)
_FOLLOWER = tuple(f.name for f in dataclasses.fields(FollowerGains))
_MODEL = ("frequency_hz",)
_OTHER = ("start_speed", "path")


def parameter_names() -> tuple[str, ...]:
    return (*_OTHER, *_MODEL, *_GUIDANCE, *_FOLLOWER)


# ---------------------------------------------------------------------------------------------
# The spec
# ---------------------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Spec:
    """A checked sweep spec: ``parameters`` maps a name to a list of values (grid: the axis;
    random: values to draw from) or to ``(low, high)`` (random) / ``(low, high, num)`` (grid)."""

    parameters: dict
    sample: str = "grid"
    samples: int | None = None
    seed: int = 0
    seconds: float = 1.0
    chunk_size: int = 64
    morphology: str = "seagull_vehicle"
    steps_per_degree: int = 1
    eq5: str = "range"
    aero: str = "paper"  # aerodynamic model of every case (mjcf.AERO_MODELS)
    folder: str = "."  # where relative path files are looked up

    def as_json(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("folder")
        return d


def _bad(source: str, what: str) -> ValueError:
    return ValueError(f"{source}: {what}")


def _number(source, where, v, lo=-math.inf, hi=math.inf, integer=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise _bad(source, f"{where} must be a number, got {json.dumps(v)}")
    if integer and int(v) != v:
        raise _bad(source, f"{where} must be an integer, got {v}")
    if not (math.isfinite(v) and lo <= v <= hi):
        raise _bad(source, f"{where} must be in [{lo:g}, {hi:g}], got {v}")
    return int(v) if integer else float(v)


def _values(source, name, raw, sample):
    """A parameter's values (list) or range ({"low", "high"[, "num"]}) -> list or tuple."""
    where = f"parameters.{name}"
    if name == "path":
        raw = [raw] if isinstance(raw, str) else raw
        if not isinstance(raw, list) or not raw or not all(isinstance(p, str) for p in raw):
            raise _bad(source, f"{where} must be a path name or a list of them")
        return list(raw)
    lo, hi = (0.0, MAX_START_SPEED) if name == "start_speed" else (-math.inf, math.inf)
    if name == "frequency_hz":
        lo, hi = 0.05, 20.0
    if isinstance(raw, list):
        if not raw:
            raise _bad(source, f"{where} is an empty list")
        return [_number(source, f"{where}[{i}]", v, lo, hi) for i, v in enumerate(raw)]
    if isinstance(raw, dict):
        keys = {"low", "high", "num"} if sample == "grid" else {"low", "high"}
        if set(raw) != keys:
            need = "low, high and num" if sample == "grid" else "low and high"
            raise _bad(source, f"{where} needs {need} for {sample} sampling, got {sorted(raw)}")
        low = _number(source, f"{where}.low", raw["low"], lo, hi)
        high = _number(source, f"{where}.high", raw["high"], lo, hi)
        if not low <= high:
            raise _bad(source, f"{where}: low ({low:g}) is above high ({high:g})")
        if sample == "grid":
            num = _number(source, f"{where}.num", raw["num"], 1, MAX_CASES, integer=True)
            return [float(v) for v in np.linspace(low, high, num)]
        return (low, high)
    raise _bad(source, f"{where} must be a list of values or {{low, high[, num]}}")


def parse_spec(obj, source: str = "spec", folder: str = ".") -> Spec:
    """A ``Spec`` from a decoded JSON object; ValueError naming the first problem."""
    if not isinstance(obj, dict):
        raise _bad(source, "the spec must be a JSON object")
    unknown = sorted(set(obj) - set(SPEC_DEFAULTS))
    if unknown:
        raise _bad(source, f"unknown key {unknown[0]!r}; keys are {', '.join(SPEC_DEFAULTS)}")
    s = {**SPEC_DEFAULTS, **obj}
    if s["sample"] not in SAMPLINGS:
        raise _bad(source, f"sample must be one of {', '.join(SAMPLINGS)}, got {s['sample']!r}")
    params = s["parameters"]
    if not isinstance(params, dict) or not params:
        raise _bad(source, "parameters must be an object naming at least one parameter")
    known = parameter_names()
    for name in params:
        if name not in known:
            raise _bad(source, f"unknown parameter {name!r}; parameters are {', '.join(known)}")
    values = {k: _values(source, k, v, s["sample"]) for k, v in params.items()}
    if s["sample"] == "random":
        samples = _number(source, "samples", s["samples"], 1, MAX_CASES, integer=True)
    elif s["samples"] is not None:
        raise _bad(source, "samples is for random sampling (a grid has every combination)")
    else:
        samples = None
        n = math.prod(len(v) for v in values.values())
        if n > MAX_CASES:
            raise _bad(source, f"the grid has {n:,} cases, more than {MAX_CASES:,}")
    if s["eq5"] not in ("range", "printed"):
        raise _bad(source, f"eq5 must be range or printed, got {s['eq5']!r}")
    if s["aero"] not in mjcf.AERO_MODELS:
        raise _bad(source, f"aero must be one of {', '.join(mjcf.AERO_MODELS)}, got {s['aero']!r}")
    from mjx_bird.presets import FLYING_PRESETS

    if s["morphology"] not in FLYING_PRESETS:
        raise _bad(
            source,
            f"morphology must be one of {', '.join(FLYING_PRESETS)}, got {s['morphology']!r}",
        )
    spec = Spec(
        parameters=values,
        sample=s["sample"],
        samples=samples,
        seed=_number(source, "seed", s["seed"], 0, 2**32 - 1, integer=True),
        seconds=_number(source, "seconds", s["seconds"], 0.01, MAX_SECONDS),
        chunk_size=_number(source, "chunk_size", s["chunk_size"], 1, MAX_CHUNK, integer=True),
        morphology=s["morphology"],
        steps_per_degree=_number(source, "steps_per_degree", s["steps_per_degree"], 1, 64, True),
        eq5=s["eq5"],
        aero=s["aero"],
        folder=folder,
    )
    for p in spec.parameters.get("path", ["straight_climb"]):
        load_path(spec, p, source)  # a bad path file fails before anything is simulated
    return spec


def load_spec(path: str, aero: str | None = None) -> Spec:
    """The spec in the JSON file ``path``, on the aerodynamic model ``aero`` where given (None:
    the spec's ``aero``; a spec naming another is refused); ValueError (FileNotFoundError)
    naming the problem."""
    # a regular file of at most 4 MiB (a spec names ranges, not cases), strict JSON: no NaN or
    # Infinity, nesting bounded, numbers within float32's range, each refusal naming the key
    obj = readers.read_json(path, "spec", limit=4 * 2**20)
    if aero is not None and isinstance(obj, dict):
        if obj.get("aero", aero) != aero:
            raise _bad(path, f"the spec's aero is {obj['aero']!r}, --aero {aero}: give one")
        obj = {**obj, "aero": aero}
    return parse_spec(obj, path, os.path.dirname(os.path.abspath(path)))


#: Estimated wall time beyond which a sweep needs ``force``, s (a day: a sweep is meant to be long,
#: a longer one is asked for explicitly).
MAX_WALL_S = 24 * 3600.0
#: Bytes a chunk holds per member and step: the mass centre (3 float32) on the device and its
#: copy on the host (and per member, its state: ``flight.MEMBER_BYTES``).
CHUNK_BYTES_PER_STEP = 2 * 3 * 4


def n_cases(spec: Spec) -> int:
    """How many cases ``spec`` has (without listing them)."""
    if spec.sample == "random":
        return int(spec.samples)
    return math.prod(len(v) for v in spec.parameters.values())


def estimate(spec: Spec, force: bool = False) -> dict:
    """Cases, steps per case (at the highest frequency the spec flies: the smallest step), the
    memory of one chunk (bytes) and a rough wall time (s, at ``flight.STEPS_PER_WALL_SECOND``
    member-steps per second); raises ValueError where a chunk needs more than
    ``flight.MAX_RECORD_BYTES`` (the bound of one ``fly``) or the sweep more than ``MAX_WALL_S``,
    unless ``force``."""
    from mjx_bird.runs import flight

    freq = spec.parameters.get("frequency_hz", [_default_frequency()])
    f_max = max(freq) if not isinstance(freq, tuple) else freq[1]
    dt = mjcf.Physics(flap_frequency_hz=float(f_max), steps_per_degree=spec.steps_per_degree)
    steps = max(1, int(round(spec.seconds / dt.timestep)))
    cases_n = n_cases(spec)
    members = parallel.padded_size(spec.chunk_size)  # a chunk is padded to chunk_size (run_chunk)
    chunk_bytes = members * (steps * CHUNK_BYTES_PER_STEP + flight.MEMBER_BYTES)
    wall = cases_n * steps / flight.STEPS_PER_WALL_SECOND
    est = {"cases": cases_n, "steps_per_case": steps, "chunk_bytes": chunk_bytes, "wall_s": wall}
    if force:
        return est
    if chunk_bytes > flight.MAX_RECORD_BYTES:
        raise ValueError(
            f"a chunk of {members} cases x {steps:,} steps ({spec.seconds:g} s at dt = "
            f"{dt.timestep * 1e3:.3g} ms) needs {chunk_bytes / 2**30:.1f} GiB of memory (limit "
            f"{flight.MAX_RECORD_BYTES / 2**30:.0f} GiB, as fly's); lower chunk_size, seconds "
            "or steps_per_degree, or pass --force"
        )
    if wall > MAX_WALL_S:
        raise ValueError(
            f"{cases_n:,} cases x {steps:,} steps is roughly {wall / 3600:,.0f} h of computing "
            f"(limit {MAX_WALL_S / 3600:.0f} h); fewer cases or seconds, or pass --force"
        )
    return est


def load_path(spec: Spec, name: str, source: str = "spec") -> tuple[str, np.ndarray]:
    """(name, way-points) of a built-in path or a CSV file (relative to the spec's folder)."""
    from mjx_bird.physics.morphology import preset

    perch = preset(spec.morphology).perch_height
    if name in paths.BUILTIN:
        return paths.get_path(name, perch)
    file = name if os.path.isabs(name) else os.path.join(spec.folder, name)
    try:
        return name, paths.load_csv(file)
    except FileNotFoundError:
        raise _bad(
            source,
            f"path {name!r} is neither a built-in path ({', '.join(paths.BUILTIN)}) nor a CSV file",
        ) from None


# ---------------------------------------------------------------------------------------------
# Cases and chunks
# ---------------------------------------------------------------------------------------------


def cases(spec: Spec) -> list[dict]:
    """Every case's parameters (name -> value), in case order: the grid's product (the last
    parameter varying fastest) or ``samples`` seeded draws (each parameter, in spec order, drawn
    for every case: uniform in a range, uniform among listed values)."""
    names = list(spec.parameters)
    if spec.sample == "grid":
        combos = itertools.product(*(spec.parameters[n] for n in names))
        return [dict(zip(names, c)) for c in combos]
    rng = np.random.default_rng(spec.seed)
    cols = {}
    for n in names:
        v = spec.parameters[n]
        if isinstance(v, tuple):
            cols[n] = [float(x) for x in rng.uniform(v[0], v[1], spec.samples)]
        else:
            cols[n] = [v[i] for i in rng.integers(0, len(v), spec.samples)]
    return [{n: cols[n][i] for n in names} for i in range(spec.samples)]


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Cases (ids) of one batch: one model (``frequency_hz``) and one path."""

    index: int
    frequency_hz: float
    path: str
    case_ids: tuple[int, ...]

    @property
    def file(self) -> str:
        return f"chunk_{self.index:05d}.json"


def plan(spec: Spec, table: list[dict]) -> list[Chunk]:
    """Groups (model, path) in order of their first case, each cut into chunks of
    ``spec.chunk_size`` cases."""
    groups: dict = {}
    for i, c in enumerate(table):
        key = (c.get("frequency_hz", _default_frequency()), c.get("path", "straight_climb"))
        groups.setdefault(key, []).append(i)
    chunks = []
    for (f, p), ids in groups.items():
        for k in range(0, len(ids), spec.chunk_size):
            chunks.append(Chunk(len(chunks), f, p, tuple(ids[k : k + spec.chunk_size])))
    return chunks


def _default_frequency() -> float:
    return mjcf.Physics().flap_frequency_hz


def fingerprint(spec: Spec, table: list[dict]) -> str:
    """SHA-256 of the spec, its cases, the way-points of its paths and the package version."""
    from mjx_bird import __version__

    d = spec.as_json()
    if d["aero"] == "paper":  # a sweep begun before the model was a spec key resumes
        d.pop("aero")
    h = hashlib.sha256()
    h.update(json.dumps([d, table, __version__], sort_keys=True).encode())
    for p in sorted({c.get("path", "straight_climb") for c in table}):
        h.update(np.ascontiguousarray(load_path(spec, p)[1], np.float64).tobytes())
    return h.hexdigest()
