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

The plain, validated, JSON-able descriptions (``AirSpec``, ``GustSpec``, ``TurbulenceSpec``)
that make an ``Air`` are in ``mjx_bird.physics.wind``.
"""

from __future__ import annotations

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
