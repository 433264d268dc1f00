"""The air as a plain description: ``AirSpec`` (steady wind, ``GustSpec`` 1 - cosine gusts,
``TurbulenceSpec`` Dryden turbulence, their onset), validated against the bounds below, read from
and written to JSON (command line, ``summary.json``).

``AirSpec.air()`` makes the ``Air`` pytree of ``mjx_bird.physics.airfield`` (the JAX field: the
air velocity at time t and points x, the Dryden modes; its docstring gives the physics);
``population(specs)`` stacks several specs into one ``Air`` with a leading member axis (absent
components become zero-amplitude ones so the structures agree).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics.airfield import (
    LOW_ALTITUDE_RANGE_M,
    W20_KNOTS,
    Air,
    Gusts,
    Onset,
    Turbulence,
    dryden_low_altitude,
    turbulence_modes,
)

GUST_CONVENTION = (
    "gust v = U/2 (1 - cos(pi s/H)) for 0 <= s <= 2H (MIL-F-8785C, CS-25.341), s = distance "
    "penetrated = (x - front_point) . front_normal, or speed (t - start_time) for a gust in time"
)
#: Penetration speed of a gust given by its start time, m/s: the vehicle's cruise (README).
CRUISE_SPEED = 7.85

# Bounds of a spec (checked by ``AirSpec.validate``): the vehicle cruises at ~8 m/s.
MAX_WIND = 20.0  # m/s per component of the steady wind
MAX_GUST = 15.0  # m/s, gust amplitude U
GUST_H_RANGE = (0.5, 500.0)  # m, gradient distance (CS-25.341: 30-350 ft for aeroplanes)
MAX_GUST_SPEED = 50.0  # m/s, penetration speed of a gust in time
MAX_TIME = 3600.0  # s
MAX_EXTENT = 20_000.0  # m, |coordinate| of a gust front (paths.MAX_EXTENT_M)
MAX_GUSTS = 8
SHELLS_RANGE = (8, 2048)
MAX_SEED = 2**32 - 1
MAX_SIGMA = 10.0  # m/s
SCALE_RANGE = (0.5, 2000.0)  # m


def _vec(v, name: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(x) for x in v)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be 3 numbers, got {v!r}") from None
    if len(out) != 3:
        raise ValueError(f"{name} must be 3 numbers, got {len(out)}")
    if not all(math.isfinite(x) for x in out):
        raise ValueError(f"{name} must be finite, got {v!r}")
    return out


def _in(value, lo, hi, name: str, unit: str = "") -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ValueError(f"{name} must be in [{lo:g}, {hi:g}]{unit}, got {value!r}")
    return v


@dataclasses.dataclass(frozen=True)
class GustSpec:
    """A 1 - cosine gust: either in time (``start_time``, penetrated at ``speed``) or fixed in
    space (``front_point``, ``front_normal``: the plane where it begins and the direction the
    vehicle penetrates it)."""

    amplitude: float  # m/s, U (peak)
    gradient_distance: float = 25.0  # m, H
    direction: tuple[float, float, float] = (0.0, 0.0, 1.0)  # of the gust velocity (normalised)
    start_time: float | None = 0.0  # s
    speed: float = CRUISE_SPEED  # m/s, penetration speed of a gust in time
    front_point: tuple[float, float, float] | None = None  # m
    front_normal: tuple[float, float, float] | None = None

    def validate(self, name: str = "gust") -> GustSpec:
        _in(self.amplitude, -MAX_GUST, MAX_GUST, f"{name} amplitude", " m/s")
        _in(self.gradient_distance, *GUST_H_RANGE, f"{name} gradient distance H", " m")
        d = _vec(self.direction, f"{name} direction")
        if math.hypot(*d) < 1e-9:
            raise ValueError(f"{name} direction must be a nonzero vector")
        if self.front_point is None:
            if self.start_time is None:
                raise ValueError(f"{name}: give start_time (s) or front_point (m)")
            _in(self.start_time, 0.0, MAX_TIME, f"{name} start time", " s")
            _in(self.speed, 1e-3, MAX_GUST_SPEED, f"{name} speed", " m/s")
        else:
            p = _vec(self.front_point, f"{name} front_point")
            if max(abs(c) for c in p) > MAX_EXTENT:
                raise ValueError(f"{name} front_point must be within {MAX_EXTENT:g} m, got {p}")
            n = _vec(self.front_normal or (1.0, 0.0, 0.0), f"{name} front_normal")
            if math.hypot(*n) < 1e-9:
                raise ValueError(f"{name} front_normal must be a nonzero vector")
        return self

    @property
    def fixed_in_space(self) -> bool:
        return self.front_point is not None

    def arrays(self) -> dict:
        d = np.asarray(self.direction, float)
        if self.fixed_in_space:
            n = np.asarray(self.front_normal or (1.0, 0.0, 0.0), float)
            n, p, c, t0 = n / np.linalg.norm(n), np.asarray(self.front_point, float), 0.0, 0.0
        else:
            n, p, c, t0 = np.zeros(3), np.zeros(3), float(self.speed), float(self.start_time)
        return {
            "amplitude": float(self.amplitude),
            "direction": d / np.linalg.norm(d),
            "gradient_distance": float(self.gradient_distance),
            "normal": n,
            "front": p,
            "speed": c,
            "start": t0,
        }

    def to_dict(self) -> dict:
        """The JSON form (``AirSpec.from_dict``): m/s, m, s."""
        out = {
            "amplitude": self.amplitude,
            "gradient_distance": self.gradient_distance,
            "direction": list(self.direction),
        }
        if self.fixed_in_space:
            out["front_point"] = list(self.front_point)
            out["front_normal"] = list(self.front_normal or (1.0, 0.0, 0.0))
        else:
            out["start_time"] = self.start_time
            out["speed"] = self.speed
        return out


@dataclasses.dataclass(frozen=True)
class TurbulenceSpec:
    """Dryden turbulence: MIL-F-8785C low altitude at ``altitude`` for ``intensity``, or explicit
    ``sigma`` (m/s) and ``scale`` (m) per component (u, v, w along world x, y, z)."""

    intensity: str = "light"  # light | moderate | severe (ignored if sigma and scale are given)
    seed: int = 0
    altitude: float = 10.0  # m, the flight altitude the scales are taken at
    n_shells: int = 128  # wavenumber shells per component (2 modes each)
    sigma: tuple[float, float, float] | None = None
    scale: tuple[float, float, float] | None = None

    def validate(self) -> TurbulenceSpec:
        if (self.sigma is None) != (self.scale is None):
            raise ValueError("turbulence: give both sigma and scale, or neither")
        if self.sigma is None:
            if self.intensity not in W20_KNOTS:
                raise ValueError(
                    f"turbulence intensity must be one of {', '.join(W20_KNOTS)}, "
                    f"got {self.intensity!r}"
                )
            lo, hi = LOW_ALTITUDE_RANGE_M
            _in(self.altitude, lo, hi, "turbulence altitude", " m (MIL-F-8785C low altitude)")
        else:
            for s in _vec(self.sigma, "turbulence sigma"):
                _in(s, 0.0, MAX_SIGMA, "turbulence sigma", " m/s")
            for s in _vec(self.scale, "turbulence scale"):
                _in(s, *SCALE_RANGE, "turbulence scale", " m")
        if isinstance(self.seed, bool) or int(self.seed) != self.seed:
            raise ValueError(f"turbulence seed must be an integer, got {self.seed!r}")
        _in(self.seed, 0, MAX_SEED, "turbulence seed")
        n = self.n_shells
        if isinstance(n, bool) or int(n) != n or not SHELLS_RANGE[0] <= n <= SHELLS_RANGE[1]:
            raise ValueError(f"turbulence n_shells must be an integer in {list(SHELLS_RANGE)}")
        return self

    def parameters(self) -> tuple[tuple, tuple]:
        """(sigma (3,) m/s, scale (3,) m)."""
        if self.sigma is not None:
            return tuple(self.sigma), tuple(self.scale)
        return dryden_low_altitude(self.altitude, self.intensity)

    def modes(self) -> Turbulence:
        sigma, scale = self.parameters()
        return _modes_fn(int(self.n_shells))(
            jax.random.key(int(self.seed)), jnp.asarray(sigma), jnp.asarray(scale)
        )

    def to_dict(self) -> dict:
        """The JSON form (``AirSpec.from_dict``): m/s, m."""
        out = {"seed": int(self.seed), "n_shells": int(self.n_shells)}
        if self.sigma is None:
            out.update(intensity=self.intensity, altitude=self.altitude)
        else:
            out.update(sigma=list(self.sigma), scale=list(self.scale))
        return out


_MODES_FNS: dict = {}


def _modes_fn(n_shells: int):
    # Jitted once per size: op-by-op, the mode draw costs seconds.
    if n_shells not in _MODES_FNS:
        _MODES_FNS[n_shells] = jax.jit(lambda k, s, l: turbulence_modes(k, s, l, n_shells))
    return _MODES_FNS[n_shells]


@dataclasses.dataclass(frozen=True)
class AirSpec:
    """Steady wind (m/s) + gusts + turbulence; the default is still air."""

    steady: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gusts: tuple[GustSpec, ...] = ()
    turbulence: TurbulenceSpec | None = None
    onset: float = 0.0  # s: the steady wind and the turbulence begin then (gusts have their own)
    ramp: float = 0.0  # s over which they ramp in (1 - cosine); 0: a step

    def validate(self) -> AirSpec:
        for c in _vec(self.steady, "steady wind"):
            _in(c, -MAX_WIND, MAX_WIND, "steady wind component", " m/s")
        _in(self.onset, 0.0, MAX_TIME, "wind onset", " s")
        _in(self.ramp, 0.0, MAX_TIME, "wind ramp", " s")
        if len(self.gusts) > MAX_GUSTS:
            raise ValueError(f"at most {MAX_GUSTS} gusts, got {len(self.gusts)}")
        for i, g in enumerate(self.gusts):
            g.validate(f"gust {i + 1}")
        if self.turbulence is not None:
            self.turbulence.validate()
        return self

    @property
    def still(self) -> bool:
        return not any(self.steady) and not self.gusts and self.turbulence is None

    def air(self) -> Air | None:
        """The ``Air`` of this spec (None for still air: the aerodynamics skip the wind)."""
        if self.still:
            return None
        return Air(
            steady=jnp.asarray(np.asarray(self.steady, float)) if any(self.steady) else None,
            gusts=_gusts([g.arrays() for g in self.gusts]) if self.gusts else None,
            turbulence=self.turbulence.modes() if self.turbulence is not None else None,
            onset=_onset(self.onset, self.ramp) if self.onset or self.ramp else None,
        )

    def to_dict(self) -> dict:
        """The JSON form (``from_dict`` reads it back), plus the Dryden intensities and scales
        the turbulence has (``dryden``) and the gust convention, for the reader."""
        out = {
            "steady": list(self.steady),
            "gusts": [g.to_dict() for g in self.gusts],
            "turbulence": None if self.turbulence is None else self.turbulence.to_dict(),
            "onset": self.onset,
            "ramp": self.ramp,
            "convention": GUST_CONVENTION,
        }
        if self.turbulence is not None:
            sigma, scale = self.turbulence.parameters()
            out["dryden"] = {"sigma_m_s": list(sigma), "scale_m": list(scale)}
        return out

    @classmethod
    def from_dict(cls, d: dict) -> AirSpec:
        """From the JSON form: {"steady": [vx, vy, vz], "gusts": [{"amplitude", "gradient_distance",
        "direction", "start_time", "speed" | "front_point", "front_normal"}], "turbulence":
        {"intensity", "seed", "altitude", "n_shells" | "sigma", "scale"}, "onset": s, "ramp": s};
        unknown keys refused."""
        if not isinstance(d, dict):
            raise ValueError("air spec must be a JSON object")
        # "convention" and "dryden" are what to_dict adds for the reader; they are derived.
        keys = ("steady", "gusts", "turbulence", "onset", "ramp", "convention", "dryden")
        _known(d, keys, "air spec")
        gusts = []
        for i, g in enumerate(d.get("gusts") or []):
            if not isinstance(g, dict):
                raise ValueError(f"gust {i + 1} must be a JSON object")
            _known(g, [f.name for f in dataclasses.fields(GustSpec)], f"gust {i + 1}")
            if "amplitude" not in g:
                raise ValueError(f"gust {i + 1} needs an amplitude (m/s)")
            kw = dict(g)
            if "front_point" in kw:
                kw.setdefault("start_time", None)
            for k in ("direction", "front_point", "front_normal"):
                if kw.get(k) is not None:
                    kw[k] = _vec(kw[k], f"gust {i + 1} {k}")
            gusts.append(GustSpec(**kw))
        turb = d.get("turbulence")
        if turb is not None:
            if not isinstance(turb, dict):
                raise ValueError("turbulence must be a JSON object")
            _known(turb, [f.name for f in dataclasses.fields(TurbulenceSpec)], "turbulence")
            kw = dict(turb)
            for k in ("sigma", "scale"):
                if kw.get(k) is not None:
                    kw[k] = _vec(kw[k], f"turbulence {k}")
            turb = TurbulenceSpec(**kw)
        steady = _vec(d.get("steady", (0.0, 0.0, 0.0)), "steady wind")
        onset, ramp = d.get("onset", 0.0), d.get("ramp", 0.0)
        return cls(steady, tuple(gusts), turb, onset, ramp).validate()


def _known(d: dict, keys, what: str) -> None:
    extra = sorted(set(d) - set(keys))
    if extra:
        raise ValueError(f"{what}: unknown key(s) {extra}; allowed: {sorted(keys)}")


def _onset(time: float, ramp: float) -> Onset:
    return Onset(time=jnp.asarray(float(time)), ramp=jnp.asarray(float(ramp)))


def _gusts(rows: list[dict]) -> Gusts:
    return Gusts(**{k: jnp.asarray(np.array([r[k] for r in rows])) for k in rows[0]})


def population(specs) -> Air:
    """One ``Air`` for a population: each leaf with a leading member axis. Every member gets the
    components any member has (a missing one with zero amplitude), so one program flies all."""
    specs = list(specs)
    n_gusts = max(len(s.gusts) for s in specs)
    turb = [s.turbulence for s in specs if s.turbulence is not None]
    shells = {int(t.n_shells) for t in turb}
    any_onset = any(s.onset or s.ramp for s in specs)
    if len(shells) > 1:
        raise ValueError(f"population: all turbulence needs one n_shells, got {sorted(shells)}")
    members = []
    for s in specs:
        rows = [g.arrays() for g in s.gusts]
        rows += [GustSpec(0.0).arrays()] * (n_gusts - len(rows))
        if s.turbulence is not None:
            t = s.turbulence.modes()
        elif turb:
            t = TurbulenceSpec(sigma=(0.0,) * 3, scale=(1.0,) * 3, n_shells=min(shells)).modes()
        else:
            t = None
        members.append(
            Air(
                steady=jnp.asarray(np.asarray(s.steady, float)),
                gusts=_gusts(rows) if n_gusts else None,
                turbulence=t,
                onset=_onset(s.onset, s.ramp) if any_onset else None,
            )
        )
    return jax.tree.map(lambda *x: jnp.stack(x), *members)
