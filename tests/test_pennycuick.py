"""Pennycuick's power curve against hand calculations of each term.

The vehicle of ``mjx-bird info``: m = 1.0 kg, b = 2.2 m, S = 0.52 m^2 (aspect ratio 9.308), with
k = 1.2, C_Db = 0.1, rho = 1.225 kg/m^3, g = 9.81 m/s^2. Hand arithmetic (4 figures):

- S_b = 0.00813 x 1.0^0.666 = 0.00813 m^2
- at V = 10 m/s: P_ind = 2 x 1.2 x 9.81^2 / (10 x pi x 2.2^2 x 1.225) = 230.97 / 186.26 = 1.2400 W;
  P_par = 0.5 x 1.225 x 10^3 x 0.00813 x 0.1 = 0.4980 W
- V_mp = 0.807 x 1.2^0.25 x 9.81^0.5 / (1.225^0.5 x 2.2^0.5 x 0.00813^0.25 x 0.1^0.25)
       = 0.807 x 1.0466 x 3.1321 / (1.1068 x 1.4832 x 0.30028 x 0.56234) = 2.6455 / 0.27721 = 9.543 m/s
- P_am = 1.05 x 1.2^0.75 x 9.81^1.5 x (0.00813 x 0.1)^0.25 / (1.225^0.5 x 2.2^1.5)
       = 1.05 x 1.1465 x 30.726 x 0.16886 / (1.1068 x 3.2631) = 6.2461 / 3.6116 = 1.7295 W
  (the module uses the exact constants: V_mp = 9.545 m/s, P_am = 1.732 W)
- X1 = 8.4 / (2.2^2 / 0.52) = 8.4 / 9.3077 = 0.9025; P_pro = 0.9025 x 1.732 = 1.563 W

No worked example with printed numbers for these formulas was found to compare with, so the
figures above are the reference.
"""

import math

import numpy as np
import pytest

from mjx_bird.studies import pennycuick as P

M, B, S = 1.0, 2.2, 0.52


def test_each_term_matches_the_hand_calculation():
    assert P.body_frontal_area(M) == pytest.approx(0.00813, rel=1e-12)
    assert P.body_frontal_area(2.0) == pytest.approx(0.00813 * 2.0**0.666, rel=1e-12)
    assert P.induced_power(10.0, M, B) == pytest.approx(1.2400, rel=1e-4)
    assert P.parasite_power(10.0, M) == pytest.approx(0.4980, rel=1e-4)
    # Pennycuick's rounded constants (0.807, 1.05) against the exact ones (0.8071, 1.0517)
    assert P.minimum_power_speed(M, B) == pytest.approx(9.543 * P.VMP_CONSTANT / 0.807, rel=1e-4)
    assert P.absolute_minimum_power(M, B) == pytest.approx(1.7295 * 1.0517 / 1.05, rel=2e-4)
    assert P.profile_power(M, B, S) == pytest.approx(1.563, rel=5e-4)


def test_scaling_laws_of_the_terms():
    v = np.array([5.0, 10.0, 20.0])
    # induced power ~ 1/V and ~ m^2 / b^2; parasite ~ V^3
    np.testing.assert_allclose(P.induced_power(v, M, B) * v, 10.0 * P.induced_power(10.0, M, B))
    assert P.induced_power(10.0, 2.0, 2 * B) == pytest.approx(P.induced_power(10.0, M, B))
    np.testing.assert_allclose(P.parasite_power(v, M) / v**3, P.parasite_power(1.0, M))


def test_minimum_power_speed_is_the_minimum_of_the_summed_curve():
    """V_mp ~ 9.54 m/s for the vehicle, and the numeric minimum of P_ind + P_par + P_pro on a
    1 mm/s grid lies within 1 % of it; there P_par = P_ind / 3 (dP/dV = 0)."""
    vmp = P.minimum_power_speed(M, B)
    assert vmp == pytest.approx(9.54, abs=0.01)
    v = np.arange(3.0, 25.0, 1e-3)
    curve = P.power_curve(v, M, B, S)
    v_num = v[np.argmin(curve["total"])]
    assert abs(v_num - vmp) / vmp < 0.01
    assert abs(v_num - vmp) < 2e-3  # and, in fact, to the grid spacing
    assert P.parasite_power(vmp, M) == pytest.approx(P.induced_power(vmp, M, B) / 3.0, rel=1e-12)
    np.testing.assert_allclose(
        curve["total"], curve["induced"] + curve["parasite"] + curve["profile"]
    )
    assert np.ptp(curve["profile"]) == 0.0
    assert curve["total"].min() == pytest.approx(
        P.absolute_minimum_power(M, B) + P.profile_power(M, B, S), rel=1e-6
    )


def test_maximum_range_speed_minimises_power_per_metre():
    """V_mr is faster than V_mp, minimises P / V on a grid, and is where the line from the origin
    touches the curve: P(V_mr) = V_mr dP/dV(V_mr)."""
    vmr = P.maximum_range_speed(M, B, S)
    assert vmr > P.minimum_power_speed(M, B)
    v = np.arange(3.0, 40.0, 1e-3)
    total = P.power_curve(v, M, B, S)["total"]
    assert v[np.argmin(total / v)] == pytest.approx(vmr, abs=2e-3)
    h = 1e-4
    pv = P.power_curve(np.array([vmr - h, vmr, vmr + h]), M, B, S)["total"]
    assert pv[1] == pytest.approx(vmr * (pv[2] - pv[0]) / (2 * h), rel=1e-6)
    # without profile power the quartic reduces to V^4 = a / c, i.e. V_mr = 3^(1/4) V_mp
    assert P.maximum_range_speed(M, B, S, profile_constant=0.0) == pytest.approx(
        3**0.25 * P.minimum_power_speed(M, B), rel=1e-9
    )
    assert math.isfinite(vmr)
