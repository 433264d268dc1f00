"""The air (``mjx_bird.physics.wind``): still air leaves the aerodynamics untouched, a steady wind is a
Galilean shift, the 1 - cosine gust and the Dryden field against their closed forms, seeds,
populations, gradients, and records whose air velocity reproduces their aerodynamic wrenches."""

from __future__ import annotations

import json
import math
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_bird import cli
from mjx_bird.cosine.generator import CosineParams
from mjx_bird.io import record
from mjx_bird.physics import airfield, model, sim, wind
from mjx_bird.physics.aero import paper as aero
from mjx_bird.physics.aero import paper_numpy as ref

#: Galilean check in float64: both sides compute the same quantities from velocities that differ
#: by W, so only float64 rounding separates them.
GALILEAN_RTOL = 1e-6
#: Dryden field along 32 km lines (sample every 0.5 m; 480 L_u, 3,200 L_w), for 8 seeds. Measured
#: (moderate, 10 m): variance of one seed within 8 % of sigma^2, mean of 8 within 2 %; power in
#: five bands between 0.3/L and 30/L within [0.29, 1.93] x Dryden's for one seed (a finite sum of
#: modes has a spiky spectrum: ~30 % rms per band) and within 18 % for the mean of 8.
N_SEEDS = 8
VAR_TOL_ONE, VAR_TOL_MEAN = 0.15, 0.05
BAND_FACTOR_ONE, BAND_TOL_MEAN = 3.5, 0.25
LINE_M, LINE_DX = 32_768.0, 0.5
#: Steps of the short flights in moving air: 0.11 s, long enough for the gust to build.
N_STEPS = 60


# ---------------------------------------------------------------------------------------------
# Parameters and profiles by hand
# ---------------------------------------------------------------------------------------------


def test_mil_f_8785c_low_altitude_parameters_at_10_m():
    (su, sv, sw), (lu, lv, lw) = airfield.dryden_low_altitude(10.0, "light")
    h = 10.0 / 0.3048  # ft
    assert lw == pytest.approx(10.0)
    assert lu == lv == pytest.approx(h / (0.177 + 0.000823 * h) ** 1.2 * 0.3048)
    assert lu == pytest.approx(67.37, abs=0.01)
    assert sw == pytest.approx(0.1 * 15 * 0.514444)  # 0.1 W_20, W_20 = 15 kt
    assert su == sv == pytest.approx(sw / (0.177 + 0.000823 * h) ** 0.4)
    assert su == pytest.approx(1.457, abs=1e-3)
    for name, w20 in (("moderate", 30), ("severe", 45)):
        assert airfield.dryden_low_altitude(10.0, name)[0][2] == pytest.approx(0.1 * w20 * 0.514444)


@pytest.mark.parametrize("form", ["longitudinal", "transverse"])
def test_dryden_psd_integrates_to_the_variance(form):
    omega = np.geomspace(1e-6, 1e6, 400_001)
    psd = airfield.dryden_psd(omega, 1.5, 20.0, form)
    assert np.trapezoid(psd, omega) == pytest.approx(1.5**2, rel=1e-3)


def test_one_minus_cosine_gust_by_hand():
    u, h, c, t0 = 2.0, 25.0, 7.85, 3.0
    spec = wind.AirSpec(gusts=(wind.GustSpec(u, h, (0.0, 0.6, 0.8), start_time=t0, speed=c),))
    air = spec.validate().air()
    x = jnp.asarray([[5.0, -3.0, 10.0], [200.0, 40.0, 12.0]])  # in time: the same everywhere
    # s = c (t - t0): v = U/2 (1 - cos(pi s / H)) for 0 <= s <= 2H
    for s, expected in (
        (-1.0, 0.0),
        (0.0, 0.0),
        (10.0, 1.0 - math.cos(0.4 * math.pi)),
        (h, u),
        (1.5 * h, u / 2),
        (2 * h, 0.0),
        (2 * h + 1.0, 0.0),
    ):
        v = np.asarray(airfield.velocity(air, jnp.asarray(t0 + s / c), x))
        np.testing.assert_allclose(v, np.tile([0.0, 0.6, 0.8], (2, 1)) * expected, atol=2e-6)
    # Fixed in space: the plane x = 100 m penetrated along +x; the same at any time.
    g = wind.GustSpec(
        -3.0, 10.0, (0.0, 0.0, 1.0), None, front_point=(100.0, 0, 0), front_normal=(2.0, 0.0, 0.0)
    )
    air = wind.AirSpec(gusts=(g,)).validate().air()
    pts = jnp.asarray([[99.0, 0, 10], [105.0, 7, 10], [110.0, -5, 3], [125.0, 0, 10]])
    for t in (0.0, 50.0):
        vz = np.asarray(airfield.velocity(air, jnp.asarray(t), pts))[:, 2]
        np.testing.assert_allclose(vz, [0.0, -1.5, -3.0, 0.0], atol=2e-6)


def test_onset_ramps_the_steady_wind_and_the_turbulence_in():
    """0 before the onset, 1/2 (1 - cos(pi (t - t_on) / ramp)) during the ramp, all after; the
    gusts keep their own timing."""
    gust = wind.GustSpec(2.0, 25.0, start_time=0.0, speed=25.0)  # peak at t = 1 s
    turb = wind.TurbulenceSpec("light", seed=2)
    spec = wind.AirSpec((0.0, 3.0, 0.0), (gust,), turb, onset=15.0, ramp=5.0).validate()
    full = wind.AirSpec((0.0, 3.0, 0.0), turbulence=turb).validate().air()
    air = spec.air()
    x = jnp.asarray([[30.0, 2.0, 10.0]])
    at = lambda a, t: np.asarray(airfield.velocity(a, jnp.asarray(t), x))[0]  # noqa: E731
    np.testing.assert_allclose(at(air, 1.0), [0.0, 0.0, 2.0], atol=1e-6)  # the gust alone
    np.testing.assert_allclose(at(air, 14.9), 0.0, atol=1e-6)
    np.testing.assert_allclose(
        at(air, 16.0), at(full, 16.0) * 0.5 * (1 - math.cos(0.2 * math.pi)), rtol=1e-5
    )
    np.testing.assert_array_equal(at(air, 20.0), at(full, 20.0))
    np.testing.assert_array_equal(at(air, 40.0), at(full, 40.0))


def test_specs_refuse_values_outside_their_ranges():
    bad = [
        (wind.AirSpec(steady=(0.0, 25.0, 0.0)), r"\[-20, 20\] m/s"),
        (wind.AirSpec(gusts=(wind.GustSpec(2.0, 0.1),)), r"\[0.5, 500\] m"),
        (wind.AirSpec(gusts=(wind.GustSpec(20.0),)), r"\[-15, 15\] m/s"),
        (wind.AirSpec(gusts=(wind.GustSpec(2.0, direction=(0, 0, 0)),)), "nonzero"),
        (wind.AirSpec(turbulence=wind.TurbulenceSpec("extreme")), "light, moderate, severe"),
        (wind.AirSpec(turbulence=wind.TurbulenceSpec(altitude=500.0)), "low altitude"),
    ]
    for spec, match in bad:
        with pytest.raises(ValueError, match=match):
            spec.validate()
    with pytest.raises(ValueError, match="unknown key"):
        wind.AirSpec.from_dict({"steady": [1, 0, 0], "gust": []})


def test_spec_json_round_trip_and_still_air():
    d = {
        "steady": [1.0, -2.0, 0.0],
        "gusts": [{"amplitude": 2.0, "gradient_distance": 25.0, "start_time": 30.0}],
        "turbulence": {"intensity": "moderate", "seed": 4},
    }
    spec = wind.AirSpec.from_dict(json.loads(json.dumps(d)))
    assert spec.turbulence.seed == 4 and spec.gusts[0].direction == (0.0, 0.0, 1.0)
    summary = json.loads(json.dumps(spec.to_dict()))  # what summary.json holds
    assert summary["dryden"]["sigma_m_s"][2] == pytest.approx(1.5433, abs=1e-4)
    assert wind.AirSpec.from_dict(summary) == spec
    assert wind.AirSpec().air() is None and wind.AirSpec.from_dict({}).still


# ---------------------------------------------------------------------------------------------
# Dryden turbulence against the closed-form spectra
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def dryden_lines():
    """Each component of 8 seeds' moderate turbulence along a 32 km line along x."""
    sigma, scale = airfield.dryden_low_altitude(10.0, "moderate")
    keys = jax.random.split(jax.random.key(0), N_SEEDS)
    x = jnp.zeros((int(LINE_M / LINE_DX), 3)).at[:, 0].set(jnp.arange(LINE_M / LINE_DX) * LINE_DX)
    sample = jax.jit(
        jax.vmap(
            lambda k: airfield.turbulence_velocity(airfield.turbulence_modes(k, sigma, scale), x)
        )
    )
    return np.asarray(sample(keys), float), sigma, scale


def _band_ratios(u, sigma, scale, form):
    from scipy.signal import welch

    f, p = welch(u, fs=1.0 / LINE_DX, nperseg=2**13)
    omega, psd = 2 * np.pi * f[1:], p[1:] / (2 * np.pi)  # one-sided, per rad/m
    edges = np.geomspace(0.3 / scale, 30.0 / scale, 6)
    out = []
    for lo, hi in zip(edges[:-1], edges[1:]):
        m = (omega >= lo) & (omega < hi)
        model_power = np.trapezoid(airfield.dryden_psd(omega[m], sigma, scale, form), omega[m])
        out.append(np.trapezoid(psd[m], omega[m]) / model_power)
    return np.array(out)


@pytest.mark.parametrize(
    "component, form", [(0, "longitudinal"), (1, "transverse"), (2, "transverse")]
)
def test_dryden_variance_and_spectrum_along_the_path(dryden_lines, component, form):
    """Along x the three components have MIL-F-8785C's u (longitudinal), v and w (transverse)
    spectra, each with its own scale and intensity."""
    lines, sigma, scale = dryden_lines
    s, L = sigma[component], scale[component]
    var = lines[:, :, component].var(axis=1) / s**2
    np.testing.assert_array_less(np.abs(var - 1.0), VAR_TOL_ONE)
    assert abs(var.mean() - 1.0) < VAR_TOL_MEAN
    ratios = np.array([_band_ratios(u, s, L, form) for u in lines[:, :, component]])
    assert np.all(ratios < BAND_FACTOR_ONE) and np.all(ratios > 1.0 / BAND_FACTOR_ONE)
    np.testing.assert_array_less(np.abs(ratios.mean(axis=0) - 1.0), BAND_TOL_MEAN)


def test_the_field_differs_across_the_span_as_dryden_says():
    """The vertical velocity at points 2.2 m apart across the path (the wing tips) differs with
    the rms of Dryden's transverse correlation g(r) = (1 - r / 2L) exp(-r / L):
    sigma_w sqrt(2 (1 - g)) = 0.76 sigma_w at L_w = 10 m; a sample at the mass centre has none."""
    span, scale = 2.2, 10.0
    g = (1.0 - span / (2 * scale)) * math.exp(-span / scale)
    expected = math.sqrt(2.0 * (1.0 - g))
    x = np.arange(0.0, 8000.0, 0.5)
    left = jnp.asarray(np.column_stack([x, np.full_like(x, span / 2), np.full_like(x, 10.0)]))
    right = left.at[:, 1].set(-span / 2)
    ratios = []
    for seed in range(4):
        spec = wind.TurbulenceSpec("light", seed=seed)
        sigma_w = spec.parameters()[0][2]
        t = spec.modes()
        dw = airfield.turbulence_velocity(t, left) - airfield.turbulence_velocity(t, right)
        ratios.append(float(np.asarray(dw)[:, 2].std()) / sigma_w)
    assert np.mean(ratios) == pytest.approx(expected, rel=0.15), ratios


def test_same_seed_same_air_another_seed_differs():
    a = wind.TurbulenceSpec("moderate", seed=7).modes()
    b = wind.TurbulenceSpec("moderate", seed=7).modes()
    c = wind.TurbulenceSpec("moderate", seed=8).modes()
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(x, y)
    pts = jnp.asarray([[10.0, 0.0, 10.0], [50.0, 3.0, 9.0]])
    va, vc = airfield.turbulence_velocity(a, pts), airfield.turbulence_velocity(c, pts)
    assert np.abs(np.asarray(va - vc)).max() > 0.1  # m/s


# ---------------------------------------------------------------------------------------------
# In the aerodynamics
# ---------------------------------------------------------------------------------------------


def _forward(bird, qpos, qvel):
    d = mjx.make_data(bird.mx, impl="jax").replace(qpos=qpos, qvel=qvel)
    return mjx.fwd_velocity(bird.mx, mjx.fwd_position(bird.mx, d))


@pytest.fixture(scope="module")
def aero_in_air(bird):
    """jit: (qpos, qvel, air) -> aero dict (kinematics by MJX)."""
    return jax.jit(lambda q, v, air: aero.aero(bird, _forward(bird, q, v), air=air))


def test_zero_wind_adds_exact_zeros(bird, mj, helpers, forward_aero, aero_in_air):
    """Still air is today's aerodynamics; a zero steady wind, zero gust and zero-amplitude
    turbulence (what a population pads a member with) change no bit of them."""
    zero = wind.population([wind.AirSpec(), _busy_spec(1)])
    zero = jax.tree.map(lambda x: x[0], zero)  # member 0: all components, all zero
    qpos, qvel = helpers.random_state(bird, mj, np.random.default_rng(3))
    q, v = jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32)
    still = forward_aero(q, v, jnp.zeros(3, jnp.float32))
    padded = aero_in_air(q, v, zero)
    for k in ("xfrc", "lift", "drag", "alpha"):
        np.testing.assert_array_equal(np.asarray(padded[k]), np.asarray(still[k]))
    assert np.all(np.asarray(padded["air_velocity"]) == 0.0)


def test_steady_wind_is_the_vehicle_moving_at_minus_w(helpers):
    """Galilean check: wind W on a state gives the aerodynamics of the same state with every
    point's velocity less W (the free joint's linear velocity less W) in still air."""
    w = np.array([2.0, -3.0, 1.5])
    rng = np.random.default_rng(5)
    with jax.enable_x64(True):
        c = model.build()
        b = c.bird
        in_wind = jax.jit(lambda q, v, air: aero.aero(b, _forward(b, q, v), air=air))
        still = jax.jit(lambda q, v: aero.aero(b, _forward(b, q, v)))
        air = wind.AirSpec(steady=tuple(w)).validate().air()
        for _ in range(4):
            qpos, qvel = helpers.random_state(b, c.mj, rng)
            shifted = qvel.copy()
            shifted[:3] -= w
            a = in_wind(jnp.asarray(qpos), jnp.asarray(qvel), air)
            s = still(jnp.asarray(qpos), jnp.asarray(shifted))
            assert a["xfrc"].dtype == jnp.float64
            scale = float(np.abs(np.asarray(s["xfrc"])).max())
            for k in ("lift", "drag", "alpha", "xfrc"):
                np.testing.assert_allclose(
                    np.asarray(a[k]),
                    np.asarray(s[k]),
                    rtol=GALILEAN_RTOL,
                    atol=GALILEAN_RTOL * scale,
                )
            # and the wind is not negligible: the unshifted state in still air differs
            s0 = still(jnp.asarray(qpos), jnp.asarray(qvel))
            assert np.abs(np.asarray(s0["xfrc"]) - np.asarray(a["xfrc"])).max() > 0.05 * scale


def test_gradients_through_the_wind_are_finite(bird, mj, helpers):
    """d(aerodynamic force)/d(every parameter of the air) is finite, and along the steady wind
    it matches central differences."""
    qpos, qvel = helpers.random_state(bird, mj, np.random.default_rng(9))
    q, v = jnp.asarray(qpos, jnp.float32), jnp.asarray(qvel, jnp.float32)
    air = jax.tree.map(lambda x: x[0], wind.population([_busy_spec(2)]))

    def loss(air):
        d = _forward(bird, q, v).replace(time=jnp.asarray(0.2, jnp.float32))  # inside the gust
        return jnp.sum(aero.aero(bird, d, air=air)["xfrc"][:, :3] ** 2)

    value_and_grad = jax.jit(jax.value_and_grad(loss))
    _, g = value_and_grad(air)
    for leaf in jax.tree.leaves(g):
        assert np.all(np.isfinite(np.asarray(leaf)))
    for leaf in (g.steady, g.gusts.amplitude, g.gusts.gradient_distance, g.turbulence.amplitude):
        assert np.abs(np.asarray(leaf)).max() > 0.0
    e = jnp.asarray([0.6, 0.0, 0.8], jnp.float32)
    eps = 0.02  # m/s
    up = value_and_grad(air.replace(steady=air.steady + eps * e))[0]
    down = value_and_grad(air.replace(steady=air.steady - eps * e))[0]
    fd = float(up - down) / (2 * eps)
    assert float(jnp.dot(g.steady, e)) == pytest.approx(fd, rel=0.02)


# ---------------------------------------------------------------------------------------------
# Flights in moving air: populations and records
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def flights_in_air(bird, helpers):
    """Three members (a crosswind, a vertical gust, steady + gust + moderate turbulence) flown
    N_STEPS from 6 m/s: once as one vmapped population, once each alone."""
    specs = [
        wind.AirSpec(steady=(0.0, 3.0, 0.0)),
        wind.AirSpec(gusts=(wind.GustSpec(3.0, 2.0, start_time=0.0),)),
        _busy_spec(1),
    ]
    pop = wind.population(specs)
    params = CosineParams.make(helpers.DELTA_CRUISE)

    def run(state, air):
        final, _, recs = sim.rollout(
            bird, state, helpers.cosine_controller, params, N_STEPS, air=air
        )
        return final, recs

    device = jax.devices()[0]
    state = jax.device_put(helpers.forward_velocity_state(bird), device)
    pop = jax.device_put(pop, device)
    batch = jax.jit(jax.vmap(run, in_axes=(None, 0)))(state, pop)
    alone = jax.jit(run)
    singles = [alone(state, jax.tree.map(lambda x, i=i: x[i], pop)) for i in range(len(specs))]
    to_np = lambda tree: jax.tree.map(np.asarray, tree)  # noqa: E731
    return specs, pop, to_np(batch), [to_np(s) for s in singles]


def test_population_with_per_member_air_equals_single_runs(flights_in_air):
    specs, _, (finals, recs), singles = flights_in_air
    for i, (final, rec) in enumerate(singles):
        np.testing.assert_allclose(finals.data.qpos[i], final.data.qpos, rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(finals.data.qvel[i], final.data.qvel, rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(
            recs["air_velocity"][i], rec["air_velocity"], rtol=1e-5, atol=1e-5
        )
    # Each member flew its own air: their final velocities differ.
    qvel = finals.data.qvel
    assert np.abs(qvel[0] - qvel[1]).max() > 0.05 and np.abs(qvel[1] - qvel[2]).max() > 0.05
    np.testing.assert_allclose(recs["air_velocity"][0], np.broadcast_to([0, 3, 0], (N_STEPS, 9, 3)))


def test_record_air_velocity_reproduces_the_recorded_wrench(mj, bird, flights_in_air, tmp_path):
    """From record.npz alone: the recorded state and air velocity give the recorded
    xfrc_applied through the NumPy (float64, C MuJoCo) aerodynamics; the air velocity is the
    field at the surface centres; the record replays in C MuJoCo."""
    specs, pop, _, singles = flights_in_air
    _, recs = singles[2]
    record.save_record(str(tmp_path), recs, bird.xml)
    rec, mj_file = record.load_record(str(tmp_path))
    assert rec["air_velocity"].shape == (N_STEPS, 9, 3)
    air = jax.tree.map(lambda x: x[2], pop)
    sids = ref.site_ids(mj)
    d = mujoco.MjData(mj)
    for k in range(0, N_STEPS, 12):
        d.qpos[:], d.qvel[:] = rec["qpos"][k], rec["qvel"][k]
        mujoco.mj_forward(mj, d)
        x_rec = rec["xfrc_applied"][k].astype(float)
        scale = np.abs(x_rec[:, :3]).max()
        *_, x_ref = ref.aero(mj, d, bird.morph, bird.physics.air_density, rec["air_velocity"][k])
        np.testing.assert_allclose(x_rec[:, :3], x_ref[:, :3], rtol=1e-5, atol=1e-5 * scale)
        np.testing.assert_allclose(x_rec[:, 3:], x_ref[:, 3:], rtol=1e-5, atol=2e-5 * scale)
        *_, x_still = ref.aero(mj, d, bird.morph, bird.physics.air_density)
        assert np.abs(x_still[:, :3] - x_rec[:, :3]).max() > 100 * 1e-5 * scale
        field = airfield.velocity(air, jnp.asarray(rec["time"][k]), jnp.asarray(d.site_xpos[sids]))
        np.testing.assert_allclose(rec["air_velocity"][k], np.asarray(field), atol=1e-4)
    # The surfaces meet different air: the field varies across the span.
    spread = rec["air_velocity"].max(axis=1) - rec["air_velocity"].min(axis=1)
    assert spread.max() > 0.01  # m/s
    out = record.replay_c(mj_file, rec, start=0, n=N_STEPS - 1)
    np.testing.assert_allclose(out["qpos"], out["qpos_rec"], atol=2e-5)


# ---------------------------------------------------------------------------------------------
# Command line
# ---------------------------------------------------------------------------------------------


def _run_cli(argv, capsys):
    try:
        rc = cli.main(argv)
    except SystemExit as e:
        rc = e.code
    return rc, capsys.readouterr().err


def _one_error_line(err: str) -> str:
    lines = [line for line in err.strip().splitlines() if "error:" in line]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


def test_cli_air_options_refuse_bad_values(tmp_path, capsys):
    good = tmp_path / "air.json"
    good.write_text(json.dumps({"steady": [0, 2, 0]}))
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"steady": [0, 50, 0]}))
    typo = tmp_path / "typo.json"
    typo.write_text(json.dumps({"turbulence": {"intensity": "light", "sed": 1}}))
    cases = [
        (["--wind", "1,2"], "VX,VY,VZ, each in [-20, 20] m/s"),
        (["--wind", "0,30,0"], "[-20, 20] m/s"),
        (["--gust", "2,0.1,t=3"], "gradient distance H must be in [0.5, 500] m"),
        (["--gust", "2,25,q=3"], "START must be t=, x=, y= or z="),
        (["--gust", "40,25,t=3"], "[-15, 15] m/s"),
        (["--turbulence", "extreme"], "light"),
        (["--wind-seed", "-1"], "[0, 4294967295]"),
        (["--wind-onset", "5,-1"], "--wind-onset must be T0[,RAMP], each in [0, 3600] s"),
        (["--air", str(bad)], "steady wind component must be in [-20, 20] m/s"),
        (["--air", str(typo)], "unknown key(s) ['sed']"),
        (["--air", str(good), "--wind", "1,0,0"], "--air cannot be combined with --wind"),
        (["--air", str(tmp_path / "missing.json")], "does not exist"),
    ]
    for extra, message in cases:
        out = tmp_path / "o"
        rc, err = _run_cli(["fly", "--seconds", "1", "--out", str(out), "--quiet", *extra], capsys)
        assert rc == 2, (extra, err)
        assert message in _one_error_line(err), (extra, err)
        assert not out.exists()


def test_cli_air_file_equals_the_flags(tmp_path):
    from mjx_bird.cli.common import air_spec

    f = tmp_path / "air.json"
    f.write_text(
        json.dumps(
            {
                "steady": [0, -3, 0],
                "gusts": [{"amplitude": 2, "gradient_distance": 25, "start_time": 30}],
                "turbulence": {"intensity": "light", "seed": 5, "altitude": 10.0},
                "onset": 15,
                "ramp": 5,
            }
        )
    )
    parser = cli.build_parser()
    from_file = air_spec(parser.parse_args(["fly", "--air", str(f)]), 10.0)
    flags = parser.parse_args(
        [
            "fly",
            "--wind",
            "0,-3,0",
            "--gust",
            "2,25,t=30",
            "--turbulence",
            "light",
            "--wind-seed",
            "5",
            "--wind-onset",
            "15,5",
        ]
    )
    assert air_spec(flags, 10.0) == from_file
    assert air_spec(parser.parse_args(["fly"]), 10.0) is None


def test_fly_in_wind_writes_the_spec_and_the_air_velocity(tmp_path, capsys, mj):
    """summary.json holds the spec; the spec read back gives the record's air velocity at the
    recorded surface centres; the record replays in C MuJoCo."""
    out = str(tmp_path / "o")
    argv = [
        "fly",
        "--seconds",
        "0.1",
        "--out",
        out,
        "--quiet",
        "--wind",
        "0,2,0",
        "--turbulence",
        "light",
        "--wind-seed",
        "3",
        "--gust",
        "1,10,t=0,0,1,0",
    ]
    rc, err = _run_cli(argv, capsys)
    assert rc == 0, err
    s = json.load(open(os.path.join(out, "summary.json")))
    air = s["settings"]["air"]
    assert air["steady"] == [0.0, 2.0, 0.0] and air["turbulence"]["seed"] == 3
    assert air["gusts"][0]["direction"] == [0.0, 1.0, 0.0]
    rec, mj_file = record.load_record(out)
    n = len(rec["time"])
    assert rec["air_velocity"].shape == (n, 9, 3)
    field = wind.AirSpec.from_dict(air).air()
    d, sids = mujoco.MjData(mj_file), ref.site_ids(mj_file)
    for k in (0, n // 2, n - 1):
        d.qpos[:], d.qvel[:] = rec["qpos"][k], rec["qvel"][k]
        mujoco.mj_forward(mj_file, d)
        v = airfield.velocity(field, jnp.asarray(rec["time"][k]), jnp.asarray(d.site_xpos[sids]))
        np.testing.assert_allclose(rec["air_velocity"][k], np.asarray(v), atol=1e-4)
    replay = record.replay_c(mj_file, rec, start=0, n=n - 1)
    np.testing.assert_allclose(replay["qpos"], replay["qpos_rec"], atol=1e-4)


def _busy_spec(seed: int) -> wind.AirSpec:
    return wind.AirSpec(
        steady=(1.0, 2.5, -0.3),
        gusts=(wind.GustSpec(3.0, 2.0, (0.0, 0.0, 1.0), start_time=0.0),),
        turbulence=wind.TurbulenceSpec("moderate", seed=seed),
    )
