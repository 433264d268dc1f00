"""Air the vehicle flies through: ``velocity(air, t, x)``, the air velocity (m/s, world frame) at
time t (s) and points x (m). Pure JAX: jittable, vmappable over an ``Air`` whose leaves carry a
population axis, differentiable in every parameter.

The aerodynamics evaluate it at the 9 surface centres (``aero.aero(..., air=...)``): the relative
air velocity of a surface is ``velocity(air, t, pos) - surface velocity``; nothing else of the
physics changes. Components, summed:

- **steady wind**, a vector (m/s).
- **discrete gusts, 1 - cosine** (MIL-F-8785C discrete gust, CS-25.341(a)): along a unit direction
  e, v = e U/2 (1 - cos(pi s / H)) for 0 <= s <= 2H, 0 outside; U the design gust velocity (the
  peak, reached at s = H), H the gradient distance (half the gust length), s the distance
  penetrated into the gust. Here s = (x - p0) . k + c (t - t0):
  *fixed in space* (k the unit direction of penetration, c = 0): the gust is a slab of air between
  the planes s = 0 and s = 2H; each surface meets it where it is, so a wing tip enters before the
  other in a turn. *In time* (k = 0, c a penetration speed): the gust starts at t0 everywhere and
  peaks at t0 + H / c, as if penetrated at c. (Both terms together: a front moving at c against k.)
- an **onset** of the steady wind and the turbulence (0 before it, a 1 - cosine ramp, then all
  of it): a vehicle released at rest into a wind, or flying into one after its take-off.
- **Dryden turbulence**, a frozen field (Taylor's hypothesis) carried by the steady wind:
  component i of the air velocity is component i of its own homogeneous, isotropic,
  incompressible random field of scale L_i and intensity sigma_i, a sum of random Fourier modes
  whose energy spectrum is the one whose 1-D spectra are Dryden's,
  E(k) = sigma^2 (8 L^5 k^4) / (pi (1 + L^2 k^2)^3):
  along any line, the component along the line has the longitudinal form
  Phi_u(Omega) = sigma^2 (2L/pi) / (1 + (L Omega)^2), a component across it the transverse form
  Phi_w(Omega) = sigma^2 (L/pi) (1 + 3 (L Omega)^2) / (1 + (L Omega)^2)^2 (one-sided, Omega in
  rad/m; MIL-F-8785C's Dryden forms, ``dryden_psd``). Flying along x the three components have
  exactly MIL-F-8785C's u, v, w spectra; w is transverse along every horizontal line, and at low
  altitude sigma_u = sigma_v, L_u = L_v, so a turning path sees the same variances.

  *Why a frozen field and not filtered noise at the mass centre.* The vehicle spans 2.2 m and the
  vertical scale at its 10 m altitude is L_w = 10 m: the vertical velocity differs between the
  wing tips by 0.76 sigma_w rms (the rolling gust p_g of MIL-F-8785C, which depends on b / L_w).
  A field evaluated at every surface centre gives that gradient, the tail's delay behind the
  wing and the wing's own vertical travel through the field; noise filtered in time at the mass
  centre gives one velocity for all surfaces and none of that. Taylor's hypothesis (the field
  does not evolve while the vehicle crosses it) is marginal here: the airspeed is ~8 m/s and
  sigma_u is 1.5-4.4 m/s, as for any small vehicle in these intensities.

  *Modes.* Per component, ``n_shells`` wavenumber shells log-spaced on [0.1 / L, k_max]
  (k_max = 30 rad/m, a wavelength of 0.21 m, below the surfaces' chords) with one wavenumber drawn
  in each shell, and two modes per shell of orthogonal random directions, each with its amplitude
  normal to its wave vector (incompressible) and a random phase; the amplitudes are then scaled
  so that the component's variance over the field is exactly sigma_i^2. E(k) grows as k^4 at low
  k: the energy below 0.1 / L is < 1e-5 of the variance, above k_max < 0.6 % at L = 10 m.
  Defaults: 128 shells, 256 modes per component, 768 cosines per point. Measured along 32 km
  lines at moderate intensity, 8 seeds (tests/test_wind.py): the variance along the line of one
  realisation is within 8 % of sigma^2, the mean of 8 within 2 %; the power in five bands between
  0.3 / L and 30 / L is within [0.29, 1.93] x Dryden's for one realisation (a finite sum of modes
  has a spiky spectrum: ~30 % rms per band; more shells narrow it slowly, as 1 / sqrt(n)) and
  within 18 % for the mean of 8. Across the span, the rms difference of w between points 2.2 m
  apart is Dryden's (the transverse correlation (1 - r / 2L) exp(-r / L)) within 15 %.

MIL-F-8785C low-altitude scales and intensities (h < 1000 ft; ``dryden_low_altitude``), h in ft:
L_w = h, L_u = L_v = h / (0.177 + 0.000823 h)^1.2, sigma_w = 0.1 W_20,
sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4, with W_20 the wind speed at 20 ft of the
intensity: light 15 kt, moderate 30 kt, severe 45 kt. At 10 m: L_w = 10 m, L_u = L_v = 67 m;
sigma_w = 0.77 / 1.54 / 2.32 m/s, sigma_u = sigma_v = 1.46 / 2.92 / 4.37 m/s. The mean wind W_20
that goes with an intensity is not part of the turbulence: give it as the steady wind.

``AirSpec`` is the plain description (JSON, command line, ``summary.json``); ``AirSpec.air()``
makes the ``Air`` pytree; ``population(specs)`` stacks several specs into one ``Air`` with a
leading member axis (absent components become zero-amplitude ones so the structures agree).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.physics import pytree

#: MIL-F-8785C low altitude: wind speed at 20 ft (knots) of each turbulence intensity.
W20_KNOTS = {"light": 15.0, "moderate": 30.0, "severe": 45.0}
KNOT = 0.514444  # m/s
FOOT = 0.3048  # m
#: Altitudes of MIL-F-8785C's low-altitude model: 10 ft to 1000 ft.
LOW_ALTITUDE_RANGE_M = (10.0 * FOOT, 1000.0 * FOOT)
#: Highest wavenumber of the turbulence modes, rad/m (wavelength 0.21 m).
K_MAX = 30.0
#: Lowest wavenumber of the modes of a component of scale L: K_MIN_L / L.
K_MIN_L = 0.1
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


@pytree.dataclass
class Gusts:
    """G discrete 1 - cosine gusts (leading axis G): s = (x - front) . normal + speed (t - start)."""

    amplitude: jax.Array  # (G,) m/s, U: the peak gust velocity
    direction: jax.Array  # (G, 3) unit vector of the gust velocity
    gradient_distance: jax.Array  # (G,) m, H
    normal: jax.Array  # (G, 3) unit penetration direction (fixed in space) or 0 (in time)
    front: jax.Array  # (G, 3) m, a point of the plane s = 0 at t = start
    speed: jax.Array  # (G,) m/s, rate of penetration in time (0 for a gust fixed in space)
    start: jax.Array  # (G,) s


@pytree.dataclass
class Turbulence:
    """Random Fourier modes of the three components: component i = sum_n a[i, n] cos(k[i, n] . x
    + phase[i, n]), x in the frame of the air mass."""

    wavevector: jax.Array  # (3, M, 3) rad/m
    amplitude: jax.Array  # (3, M) m/s
    phase: jax.Array  # (3, M) rad


@pytree.dataclass
class Onset:
    """When the steady wind and the turbulence begin: 0 before ``time``, ramped in as
    1/2 (1 - cos(pi (t - time) / ramp)) over ``ramp`` s, 1 after (a step if ramp = 0)."""

    time: jax.Array  # () s
    ramp: jax.Array  # () s


@pytree.dataclass
class Air:
    """The air: any of steady wind, gusts, turbulence, and an onset of the steady wind and the
    turbulence (None = absent, skipped at trace time)."""

    steady: jax.Array | None = None  # (3,) m/s
    gusts: Gusts | None = None
    turbulence: Turbulence | None = None
    onset: Onset | None = None


def one_minus_cosine(s: jax.Array, h: jax.Array) -> jax.Array:
    """The 1 - cosine profile: 1/2 (1 - cos(pi s / H)) for 0 <= s <= 2H, else 0 (peak 1 at H)."""
    inside = (s >= 0.0) & (s <= 2.0 * h)
    return jnp.where(inside, 0.5 * (1.0 - jnp.cos(jnp.pi * s / h)), 0.0)


def gust_velocity(g: Gusts, t: jax.Array, x: jax.Array) -> jax.Array:
    """Sum of the gusts' velocities at time t and points x (..., 3), m/s."""
    s = jnp.einsum("...j,gj->...g", x, g.normal) - jnp.sum(g.front * g.normal, -1)
    s = s + g.speed * (t - g.start)
    mag = g.amplitude * one_minus_cosine(s, g.gradient_distance)  # (..., G)
    return jnp.einsum("...g,gj->...j", mag, g.direction)


def turbulence_velocity(turb: Turbulence, x: jax.Array) -> jax.Array:
    """The frozen turbulence at points x (..., 3) of the air mass, m/s."""
    arg = jnp.einsum("...j,imj->...im", x, turb.wavevector) + turb.phase
    return jnp.sum(turb.amplitude * jnp.cos(arg), axis=-1)


def onset_factor(onset: Onset, t: jax.Array) -> jax.Array:
    """0 before the onset, a 1 - cosine ramp, then exactly 1 (from t = time + ramp on)."""
    r = jnp.clip((t - onset.time) / jnp.maximum(onset.ramp, 1e-9), 0.0, 1.0)
    return jnp.where(t >= onset.time + onset.ramp, 1.0, 0.5 * (1.0 - jnp.cos(jnp.pi * r)))


def velocity(air: Air, t: jax.Array, x: jax.Array) -> jax.Array:
    """Air velocity (m/s, world frame) at time t (s) and points x (..., 3) (m)."""
    x = jnp.asarray(x)
    v = jnp.zeros_like(x)
    if air.steady is not None:
        v = v + air.steady
    if air.turbulence is not None:
        # Frozen in the air mass, which the steady wind carries.
        x_air = x if air.steady is None else x - air.steady * t
        v = v + turbulence_velocity(air.turbulence, x_air)
    if air.onset is not None:
        v = v * onset_factor(air.onset, t)
    if air.gusts is not None:
        v = v + gust_velocity(air.gusts, t, x)
    return v


# ----------------------------------------------------------------------------------------------
# Dryden: scales, intensities, spectra, modes
# ----------------------------------------------------------------------------------------------


def dryden_low_altitude(altitude_m: float, intensity: str) -> tuple[tuple, tuple]:
    """MIL-F-8785C low-altitude (sigma_u, sigma_v, sigma_w) in m/s and (L_u, L_v, L_w) in m."""
    if intensity not in W20_KNOTS:
        raise ValueError(
            f"turbulence intensity must be one of {list(W20_KNOTS)}, got {intensity!r}"
        )
    h = altitude_m / FOOT
    base = 0.177 + 0.000823 * h
    lw = h * FOOT
    lu = h / base**1.2 * FOOT
    sw = 0.1 * W20_KNOTS[intensity] * KNOT
    su = sw / base**0.4
    return (su, su, sw), (lu, lu, lw)


def dryden_psd(omega, sigma, scale, form: str):
    """Dryden's one-sided spatial PSD, (m/s)^2 / (rad/m), at omega (rad/m): ``form``
    "longitudinal" (u along the path) or "transverse" (v, w); integrates to sigma^2."""
    x = scale * np.asarray(omega)
    if form == "longitudinal":
        return sigma**2 * (2.0 * scale / math.pi) / (1.0 + x**2)
    if form == "transverse":
        return sigma**2 * (scale / math.pi) * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    raise ValueError(f"form must be 'longitudinal' or 'transverse', got {form!r}")


def _unit(v: jax.Array) -> jax.Array:
    return v / jnp.linalg.norm(v, axis=-1, keepdims=True)


def _component_modes(key, sigma, scale, component: int, n_shells: int, k_max: float):
    """Modes of one component: (wavevector (2S, 3), amplitude (2S,), phase (2S,))."""
    kk, kd, ka, kp = jax.random.split(key, 4)
    edges = jnp.exp(jnp.linspace(jnp.log(K_MIN_L / scale), jnp.log(k_max), n_shells + 1))
    u = jax.random.uniform(kk, (n_shells,))
    k = jnp.exp(jnp.log(edges[:-1]) + u * (jnp.log(edges[1:]) - jnp.log(edges[:-1])))
    x = scale * k
    energy = (8.0 * scale / jnp.pi) * x**4 / (1.0 + x**2) ** 3 * jnp.diff(edges)  # E dk, sigma 1
    # Two orthogonal random directions per shell.
    r = jax.random.normal(kd, (2, n_shells, 3))
    d1 = _unit(r[0])
    d2 = _unit(jnp.cross(d1, r[1]))
    dirs = jnp.concatenate([d1, d2])  # (2S, 3)
    # Amplitude normal to the wave vector: 1/2 sum |a|^2 = E dk over a shell's two modes.
    a_dir = _unit(jnp.cross(dirs, jax.random.normal(ka, (2 * n_shells, 3))))
    amp = jnp.sqrt(2.0 * jnp.concatenate([energy, energy])) * a_dir[:, component]
    amp = amp * sigma / jnp.sqrt(0.5 * jnp.sum(amp**2))  # variance over the field = sigma^2
    wavevector = jnp.concatenate([k, k])[:, None] * dirs
    phase = jax.random.uniform(kp, (2 * n_shells,), maxval=2.0 * jnp.pi)
    return wavevector, amp, phase


def turbulence_modes(key, sigma, scale, n_shells: int = 128, k_max: float = K_MAX) -> Turbulence:
    """Dryden turbulence of intensities ``sigma`` (3,) m/s and scales ``scale`` (3,) m from a JAX
    key (``n_shells`` static); vmap over keys (and sigma, scale) for a population."""
    sigma = jnp.asarray(sigma)
    scale = jnp.asarray(scale)
    keys = jax.random.split(key, 3)
    parts = [_component_modes(keys[i], sigma[i], scale[i], i, n_shells, k_max) for i in range(3)]
    return Turbulence(*(jnp.stack(p) for p in zip(*parts)))


# ----------------------------------------------------------------------------------------------
# Specs: plain, validated, JSON-able descriptions
# ----------------------------------------------------------------------------------------------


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
