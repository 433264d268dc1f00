"""Indicial lag of the circulation: Wagner (the strip's own motion) and Kuessner (the air it
meets: gusts, turbulence) as two-pole exponential forms in the reduced time s = 2 U t / c.

An indicial function phi(s) = 1 - A1 e^(-b1 s) - A2 e^(-b2 s) is the response to a unit step of
its input x (the quasi-steady circulation). Its state-space form has two first-order lags X_i of
the input, dX_i/ds = b_i (x - X_i), and the output

    y = (1 - A1 - A2) x + A1 X1 + A2 X2,

whose step response is phi(s) (X_i = 1 - e^(-b_i s)). Over a time step h the reduced time advances
by ds = 2 U h / c, U the strip's current airspeed (m/s), c its chord (m); with the input held
over the step the lags update exactly, X_i <- x + (X_i - x) e^(-b_i ds): unconditionally stable for
any U and h, frozen at U = 0. The held value is the mean of the step's two end inputs (the exact
update for a trapezoidal rule of the input), which centres the update in time: a hold of the old
input would lag the response by h/2, 4.5 deg of phase at k = 1 and the vehicle's h = 1.85 ms.

Coefficients:

- ``WAGNER``: a two-pole fit to Theodorsen's C(k) (least squares of the relative complex error on
  60 log-spaced k in [0.03, 1.5], phi(0) = 1/2 held), within 1.2 % in magnitude and 0.8 deg in
  phase of C(k) over k = 0.1-1; phi(10) = 0.876 (Jones: 0.879).
- ``WAGNER_JONES``: R. T. Jones (NACA Report 681, 1940), A = (0.165, 0.335), b = (0.0455, 0.3);
  2.1 % low in |C| at k = 1, which is why the fit above is the default.
- ``KUESSNER``: Sears & Sparks (1941), A = (0.5, 0.5), b = (0.13, 1.0); s counted from the
  moment the gust front reaches the point where the caller samples the air (the leading edge for
  Kuessner's exact timing).

Both lags see two-dimensional (infinite-span) wake dynamics; the finite-span steady part comes
from the lattice (``lattice.py``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from mjx_bird.physics import pytree

_EPS_C = 1e-6  # m: chord guard


@pytree.dataclass
class Lag:
    """Two-pole indicial function phi(s) = 1 - A1 e^(-b1 s) - A2 e^(-b2 s), s = 2 U t / c."""

    A1: float = pytree.field(pytree_node=False)
    b1: float = pytree.field(pytree_node=False)
    A2: float = pytree.field(pytree_node=False)
    b2: float = pytree.field(pytree_node=False)


WAGNER = Lag(A1=0.2287, b1=0.06758, A2=0.2713, b2=0.3613)
WAGNER_JONES = Lag(A1=0.165, b1=0.0455, A2=0.335, b2=0.3)
KUESSNER = Lag(A1=0.5, b1=0.13, A2=0.5, b2=1.0)


def indicial(lag: Lag, s: jax.Array) -> jax.Array:
    """phi(s), the closed form."""
    return 1.0 - lag.A1 * jnp.exp(-lag.b1 * s) - lag.A2 * jnp.exp(-lag.b2 * s)


def transfer(lag: Lag, k):
    """The lag's frequency response at reduced frequency k = omega c / (2 U) (complex, NumPy or
    JAX): for Wagner, its approximation of Theodorsen's C(k)."""
    ik = 1j * k
    return 1.0 - lag.A1 * ik / (ik + lag.b1) - lag.A2 * ik / (ik + lag.b2)


def initial(x: jax.Array) -> jax.Array:
    """Lag states (..., 2) of the fully developed response to a held input x (...,)."""
    return jnp.stack([x, x], axis=-1)


def output(lag: Lag, X: jax.Array, x: jax.Array) -> jax.Array:
    """y = (1 - A1 - A2) x + A1 X1 + A2 X2."""
    return (1.0 - lag.A1 - lag.A2) * x + lag.A1 * X[..., 0] + lag.A2 * X[..., 1]


def advance(lag: Lag, X, x_prev, x, speed, chord, h: float):
    """One step of h s: the lags advanced from the previous input ``x_prev`` to ``x`` and the output.

    Args:
      X: (..., 2) lag states at the previous step; x_prev, x: (...,) the inputs then and now.
      speed: (...,) airspeed U, m/s (>= 0); chord: (...,) c, m; h: step, s.
    Returns:
      (y, X_new): the lagged output now (...,), the states now (..., 2).
    """
    ds = 2.0 * speed * h / (chord + _EPS_C)
    held = 0.5 * (x_prev + x)[..., None]
    b = jnp.asarray([lag.b1, lag.b2], dtype=X.dtype)
    X_new = held + (X - held) * jnp.exp(-b * ds[..., None])
    return output(lag, X_new, x), X_new
