"""Wagner, Kuessner and Theodorsen from the time-stepped unsteady strip model (2D, h = 1.85 ms)."""

import math

import numpy as np
import pytest
from aero_strips import C, H, U, harmonic, rollout, strip

from mjx_bird.physics.aero import indicial, unsteady

CFG = unsteady.Config(finite_span=False, added_mass=False, separation=False, profile_drag=False)
DS = 2 * U * H / C  # reduced time per step


@pytest.mark.parametrize(
    "k, ref", [(0.1, 0.8319 - 0.1723j), (0.5, 0.5979 - 0.1507j), (1.0, 0.5394 - 0.1003j)]
)
def test_theodorsen_from_plunge(k, ref):
    # Period a whole number of steps; the k it implies differs from the nominal by < 0.2 %.
    period = round(math.pi * C / (U * k * H))
    omega = 2 * math.pi / (period * H)
    t = np.arange(2000) * H
    hdot = 0.1 * np.cos(omega * t)  # m/s plunge velocity: 0.6 deg of incidence
    v = np.stack([-U * np.ones_like(t), 0 * t, -hdot], axis=1)
    geoms = strip(v)
    lag = rollout(CFG, strip(v[0]), geoms)["circulatory"][:, 0, 2]
    qs = rollout(CFG.replace(circulation_lag=False), strip(v[0]), geoms)["circulatory"][:, 0, 2]
    ratio = harmonic(lag, omega, 800) / harmonic(qs, omega, 800)
    assert abs(abs(ratio) / abs(ref) - 1) < 0.03
    assert abs(math.degrees(np.angle(ratio / ref))) < 2.0


def _step_response(v0, v1, air=False):
    n = 400
    vm = np.tile(v0, (n, 1)) if air else np.tile(v1, (n, 1))
    va = np.tile(v1 - v0, (n, 1)) if air else None
    out = rollout(CFG, strip(v0), strip(vm, va))["circulatory"][:, 0, 2]
    before = float(rollout(CFG, strip(v0), strip(np.tile(v0, (2, 1))))["circulatory"][-1, 0, 2])
    final = float(rollout(CFG, strip(v1), strip(np.tile(v1, (2, 1))))["circulatory"][-1, 0, 2])
    # The trapezoidal hold puts the step half a step before the first output.
    s = (np.arange(n) + 0.5) * DS
    return s, (np.asarray(out) - before) / (final - before)


def test_wagner_step_in_incidence():
    a = math.radians(2.0)
    s, phi = _step_response(np.array([-U, 0, 0]), U * np.array([-math.cos(a), 0, math.sin(a)]))
    assert abs(phi[0] - 0.5) < 0.03
    assert abs(np.interp(10.0, s, phi) - 0.879) < 0.03


def test_kuessner_sharp_edged_gust():
    s, psi = _step_response(np.array([-U, 0, 0]), np.array([-U, 0, 0.3]), air=True)
    assert abs(np.interp(5.0, s, psi) - 0.736) < 0.03
    assert abs(psi[0]) < 0.05  # a gust builds lift from zero (Kuessner), not from 1/2


def test_exact_update_frozen_and_stable():
    X = np.array([[0.3, -0.2]], np.float32)
    one, chord = np.float32([1.0]), np.float32([0.2])
    y, Xn = indicial.advance(indicial.WAGNER, X, one, one, np.float32([0.0]), chord, 1e-3)
    np.testing.assert_allclose(np.asarray(Xn), X, atol=1e-7)  # U = 0: frozen (to rounding)
    y, Xn = indicial.advance(indicial.WAGNER, X, one, one, np.float32([1e6]), chord, 1.0)
    np.testing.assert_allclose(np.asarray(Xn), 1.0, atol=1e-6)  # huge U h: settles, no overshoot
    assert abs(float(indicial.indicial(indicial.WAGNER, 10.0)) - 0.879) < 0.005
