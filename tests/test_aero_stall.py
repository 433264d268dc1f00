"""Oye dynamic stall in the strip model: back on the static polar at alpha-dot = 0, hysteresis
when pitching through stall."""

import math

import numpy as np
from aero_strips import C, H, U, rollout, strip

from mjx_bird.physics.aero import stall, unsteady

CFG = unsteady.Config(finite_span=False, added_mass=False, profile_drag=False)
P = stall.StallParams()


def _coefficients(out, speed=U, chord=C):
    q = 0.5 * CFG.rho * speed**2 * chord  # per metre of span
    return np.asarray(out["lift"][:, 0, 2]) / q, np.asarray(out["drag"][:, 0, 0]) / -q


def _pitched(alpha):
    return strip(np.array([-U, 0.0, 0.0]), pitch=alpha)


def test_returns_to_static_polar():
    for deg in (8.0, 25.0, 40.0):
        a = math.radians(deg)
        n = 1500  # s = 250: 60 separation time constants
        geoms = strip(np.tile([-U, 0.0, 0.0], (n, 1)), pitch=a)
        out = rollout(CFG, _pitched(math.radians(2.0)), geoms)  # from attached flow
        cl, cd = _coefficients(out)
        cl_st, cd_st = (float(x) for x in stall.static_polar(P, a))
        assert abs(cl[-1] - cl_st) < 2e-3 and abs(cd[-1] - cd_st) < 2e-3, (deg, cl[-1], cl_st)
        assert abs(float(out["f"][-1, 0]) - float(stall.separation_static(P, a))) < 1e-5


def test_hysteresis_through_stall():
    def loop_area(k):
        omega = 2 * U * k / C
        n = int(round(2 * 2 * math.pi / omega / H))
        t = np.arange(n) * H
        alpha = math.radians(15.0) + math.radians(10.0) * np.sin(omega * t)
        v = np.stack([-U * np.cos(alpha), 0 * t, U * np.sin(alpha)], axis=1)  # pitch as a stream
        out = rollout(CFG, strip(v[0]), strip(v))
        cl = np.asarray(out["lift"][:, 0, 2]) / (0.5 * CFG.rho * U**2 * C) / np.cos(alpha)
        m = n // 2  # the second cycle
        return abs(np.trapezoid(cl[m:], alpha[m:])), cl[m:], alpha[m:]

    area, cl, alpha = loop_area(0.1)
    area_slow, *_ = loop_area(0.002)
    assert area > 0.05  # rad: an open loop
    assert area > 10 * area_slow  # the quasi-static loop closes
    # Stall delayed on the up-stroke: more lift going up than coming down at 20 deg.
    up = np.gradient(alpha) > 0
    near = np.abs(alpha - math.radians(20.0)) < math.radians(0.5)
    assert cl[near & up].mean() - cl[near & ~up].mean() > 0.1
