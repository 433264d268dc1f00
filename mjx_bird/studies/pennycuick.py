"""Pennycuick's flight-mechanics power curve: mechanical power of steady level flight against speed.

The model of Pennycuick (2008), *Modelling the Flying Bird*, Ch. 3 (the "Flight" program's
mechanical power), with m the all-up mass (kg), b the span (m), S the wing area (m^2), V the true
airspeed (m/s), rho the air density (kg/m^3) and g gravity (m/s^2):

- induced power      P_ind = 2 k (m g)^2 / (V pi b^2 rho)          (actuator disc of diameter b)
- parasite power     P_par = rho V^3 S_b C_Db / 2,  S_b = 0.00813 m^0.666  (body frontal area, m^2)
- absolute minimum   P_am  = min_V (P_ind + P_par), reached at
                     V_mp  = (4 / (3 pi))^(1/4) k^(1/4) (m g)^(1/2) / (rho^(1/2) b^(1/2) (S_b C_Db)^(1/4))
                     (Pennycuick rounds (4 / 3 pi)^(1/4) = 0.8071 to 0.807 and
                     P_am = (4/3) P_ind(V_mp) to 1.05 k^(3/4) (m g)^(3/2) (S_b C_Db)^(1/4) / (rho^(1/2) b^(3/2)))
- profile power      P_pro = X1 P_am,  X1 = C_pro / A,  A = b^2 / S the aspect ratio,
                     C_pro = 8.4 the program's default profile power constant; constant in V.

P = P_ind + P_par + P_pro. Its minimum is at V_mp (P_pro does not depend on V); the maximum-range
speed V_mr minimises P / V (work per metre). Mechanical power only: no basal metabolism or
conversion efficiency (the program's chemical power), which would move V_mr.

Defaults: k = 1.2 (induced power factor), C_Db = 0.1 (body drag coefficient), rho = 1.225 kg/m^3
(ISA sea level), g = 9.81 m/s^2. NumPy, float64.
"""

from __future__ import annotations

import math

import numpy as np

#: Pennycuick's induced power factor k (dimensionless).
INDUCED_FACTOR = 1.2
#: Body drag coefficient C_Db referred to the frontal area S_b (dimensionless).
BODY_DRAG_COEFFICIENT = 0.1
#: Profile power constant C_pro of the Flight program (X1 = C_pro / aspect ratio).
PROFILE_CONSTANT = 8.4
#: (4 / (3 pi))^(1/4): V_mp's constant, printed by Pennycuick as 0.807.
VMP_CONSTANT = (4.0 / (3.0 * math.pi)) ** 0.25


def body_frontal_area(mass: float) -> float:
    """S_b = 0.00813 m^0.666 (m^2, mass m in kg): Pennycuick's body frontal area."""
    return 0.00813 * mass**0.666


def induced_power(speed, mass, span, k=INDUCED_FACTOR, rho=1.225, g=9.81):
    """P_ind = 2 k (m g)^2 / (V pi b^2 rho), W (speed in m/s, mass kg, span m)."""
    v = np.asarray(speed, float)
    return 2.0 * k * (mass * g) ** 2 / (v * math.pi * span**2 * rho)


def parasite_power(speed, mass, body_drag=BODY_DRAG_COEFFICIENT, rho=1.225):
    """P_par = rho V^3 S_b C_Db / 2, W."""
    v = np.asarray(speed, float)
    return 0.5 * rho * v**3 * body_frontal_area(mass) * body_drag


def minimum_power_speed(
    mass, span, k=INDUCED_FACTOR, body_drag=BODY_DRAG_COEFFICIENT, rho=1.225, g=9.81
) -> float:
    """V_mp (m/s): the speed where dP/dV = 0, i.e. P_par = P_ind / 3 (see module docstring)."""
    sb = body_frontal_area(mass)
    return (
        VMP_CONSTANT
        * k**0.25
        * math.sqrt(mass * g)
        / (math.sqrt(rho * span) * (sb * body_drag) ** 0.25)
    )


def absolute_minimum_power(
    mass, span, k=INDUCED_FACTOR, body_drag=BODY_DRAG_COEFFICIENT, rho=1.225, g=9.81
) -> float:
    """P_am = P_ind(V_mp) + P_par(V_mp), W: the least induced + parasite power."""
    v = minimum_power_speed(mass, span, k, body_drag, rho, g)
    return float(induced_power(v, mass, span, k, rho, g) + parasite_power(v, mass, body_drag, rho))


def profile_power(
    mass,
    span,
    area,
    k=INDUCED_FACTOR,
    body_drag=BODY_DRAG_COEFFICIENT,
    profile_constant=PROFILE_CONSTANT,
    rho=1.225,
    g=9.81,
) -> float:
    """P_pro = X1 P_am with X1 = C_pro / (b^2 / S), W; the same at every speed."""
    x1 = profile_constant / (span**2 / area)
    return x1 * absolute_minimum_power(mass, span, k, body_drag, rho, g)


def power_curve(
    speed,
    mass,
    span,
    area,
    k=INDUCED_FACTOR,
    body_drag=BODY_DRAG_COEFFICIENT,
    profile_constant=PROFILE_CONSTANT,
    rho=1.225,
    g=9.81,
) -> dict:
    """The mechanical power of level flight at each speed (m/s): a dict of arrays (W) ``induced``,
    ``parasite``, ``profile`` and their sum ``total``."""
    v = np.asarray(speed, float)
    p_ind = induced_power(v, mass, span, k, rho, g)
    p_par = parasite_power(v, mass, body_drag, rho)
    p_pro = np.full_like(v, profile_power(mass, span, area, k, body_drag, profile_constant, rho, g))
    return {"induced": p_ind, "parasite": p_par, "profile": p_pro, "total": p_ind + p_par + p_pro}


def maximum_range_speed(
    mass,
    span,
    area,
    k=INDUCED_FACTOR,
    body_drag=BODY_DRAG_COEFFICIENT,
    profile_constant=PROFILE_CONSTANT,
    rho=1.225,
    g=9.81,
) -> float:
    """V_mr (m/s): the speed minimising P / V.

    With P = a / V + c V^3 + p (a = 2 k (m g)^2 / (pi b^2 rho), c = rho S_b C_Db / 2, p = P_pro),
    d(P / V)/dV = 0 is the quartic 2 c V^4 - p V - 2 a = 0, which has one positive root.
    """
    a = 2.0 * k * (mass * g) ** 2 / (math.pi * span**2 * rho)
    c = 0.5 * rho * body_frontal_area(mass) * body_drag
    p = profile_power(mass, span, area, k, body_drag, profile_constant, rho, g)
    roots = np.roots([2.0 * c, 0.0, 0.0, -p, -2.0 * a])
    real = roots[(abs(roots.imag) < 1e-9 * abs(roots)) & (roots.real > 0)].real
    return float(real.max())
