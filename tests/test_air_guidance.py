"""The guidance in moving air (``cosine.guidance.command`` with an ``air``) by hand, and the air
conditions of the tracking-in-moving-air report (``mjx_bird.studies.robustness``)."""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.physics import airfield, sim, wind
from mjx_bird.studies import robustness

V_GROUND = 6.0  # m/s along +x
W_Y = 3.0  # m/s crosswind along +y


def _cruise_state(bird, yaw: float):
    """A state flying at V_GROUND along +x with the trunk yawed by ``yaw`` (rad), level, no
    body rates, just past a wingbeat boundary."""
    qpos = np.asarray(sim.init(bird).data.qpos, float).copy()
    qpos[3:7] = [math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)]
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = V_GROUND
    return sim.init(bird, qpos=qpos, qvel=qvel, theta=0.01)


def _command(bird, state, air, wind0):
    g = G.GuidanceGains()
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    # A reference at the vehicle's own altitude and climb rate, along the ground track (+x).
    ref = G.Reference(z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0))
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0), wind=jnp.asarray(wind0))
    # Delta of the previous wingbeat at this state's value, so the step limit does not bind.
    v_air = math.hypot(V_GROUND, W_Y if air is not None else 0.0)
    d = min(max(g.delta_trim + g.k_v * (g.v_ref - v_air), g.delta_min), g.delta_max)
    gs = gs.replace(delta=jnp.asarray([d, d, 0.0]))
    params, new = jax.jit(lambda s, gs: G.command(bird, s, gs, ref, g, air))(state, gs)
    return g, params, new, d


def test_crabbed_into_a_crosswind_the_command_is_that_of_straight_flight(bird):
    """Crabbed by atan(-W/V) with the sensed wind at its steady value, the vehicle's air-relative
    velocity lies along its body: no sideslip, so no yaw asymmetry; its ground course is the
    reference, so no bank; and the energy loop sees the airspeed sqrt(V^2 + W^2)."""
    air = wind.AirSpec(steady=(0.0, W_Y, 0.0)).air()
    crab = math.atan2(-W_Y, V_GROUND)
    g, params, new, d = _command(bird, _cruise_state(bird, crab), air, [0.0, W_Y, 0.0])
    delta = np.asarray(params.delta)
    fade = 1.0 / (1.0 + math.exp(-(math.hypot(V_GROUND, W_Y) - g.v_flap) / (0.25 * g.v_flap_width)))
    assert delta[0] == pytest.approx(delta[1], abs=1e-6)
    assert delta[0] == pytest.approx(d * fade, rel=1e-5)
    off = np.asarray(params.offset)
    assert off[2] == pytest.approx(g.twist_trim, abs=1e-6)
    assert off[8] == pytest.approx(g.twist_trim, abs=1e-6)
    np.testing.assert_allclose(np.asarray(new.wind), [0.0, W_Y, 0.0], atol=1e-6)


def test_the_same_crab_in_still_air_is_a_sideslip_the_guidance_corrects(bird):
    """The same state in still air: heading off the velocity by the crab angle, so the yaw loop
    flaps the wings unequally and the heading loop banks (the test above can fail)."""
    crab = math.atan2(-W_Y, V_GROUND)
    g, params, _, _ = _command(bird, _cruise_state(bird, crab), None, [0.0, 0.0, 0.0])
    delta = np.asarray(params.delta)
    beta = crab  # heading - course
    fade = 1.0 / (1.0 + math.exp(-(V_GROUND - g.v_flap) / (0.25 * g.v_flap_width)))
    # (the sideslip and the yaw command are each faded in with airspeed: fade^2)
    assert delta[1] - delta[0] == pytest.approx(2 * g.k_beta * beta * fade**2, rel=1e-4)
    off = np.asarray(params.offset)
    assert abs(off[2] - off[8]) > 0.01


def test_the_sensed_wind_follows_the_air_at_the_mass_centre_with_its_time_constant(bird):
    """One step of the first-order filter: w_new = w + (w_air - w) dt / tau_wind."""
    air = wind.AirSpec(steady=(1.0, -2.0, 0.5)).air()
    g, _, new, _ = _command(bird, _cruise_state(bird, 0.0), air, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(
        np.asarray(new.wind), np.array([1.0, -2.0, 0.5]) * bird.dt / g.tau_wind, rtol=1e-5
    )


def test_zero_wind_gives_the_still_air_command_exactly(bird):
    state = _cruise_state(bird, 0.1)
    zero = wind.AirSpec(steady=(0.0, 0.0, 0.0)).air() or airfield.Air(steady=jnp.zeros(3))
    _, p_air, _, _ = _command(bird, state, zero, [0.0, 0.0, 0.0])
    _, p_still, _, _ = _command(bird, state, None, [0.0, 0.0, 0.0])
    # (the Delta of the previous beat differs by construction; compare the new command's
    # parts that do not depend on it)
    np.testing.assert_array_equal(np.asarray(p_air.offset), np.asarray(p_still.offset))


def test_mid_turn_of_the_combined_path_is_the_middle_of_its_first_arc():
    """Combined (Fig. 18): the first turn is the quarter circle of radius 50 m about
    (x0 + 100, 50): its middle is at 45 degrees, (x0 + 100 + 50 sin 45, 50 - 50 cos 45)."""
    pts = paths.builtin_path("combined")
    p, t = robustness.mid_turn(pts)
    r = 50.0 / math.sqrt(2)
    np.testing.assert_allclose(p[:2], [200.0 + r, 50.0 - r], atol=2.0)
    np.testing.assert_allclose(t, [math.sqrt(0.5), math.sqrt(0.5), 0.0], atol=0.05)
    p, t = robustness.mid_turn(paths.builtin_path("straight_climb"))
    np.testing.assert_allclose(t, [1.0, 0.0, 0.0], atol=1e-6)


def test_conditions_crosswind_across_the_first_leg_gust_peaking_mid_turn():
    pts = paths.builtin_path("turn_left")
    specs = robustness.conditions(pts, 10.0, seeds=(0, 1))
    assert list(specs)[:4] == ["still", "crosswind", "vertical_gust", "lateral_gust"]
    assert {k for k in specs if "turbulence" in k} == {
        f"{i}_turbulence_s{s}" for i in ("light", "moderate") for s in (0, 1)
    }
    cw = np.asarray(specs["crosswind"].steady)
    assert np.linalg.norm(cw) == pytest.approx(robustness.CROSSWIND_M_S)
    assert abs(np.dot(cw, pts[1] - pts[0])) < 1e-9  # across the first leg (+x): along y
    assert cw[1] > 0  # from the right of a vehicle heading +x
    p_mid, _ = robustness.mid_turn(pts)
    for name, amp in (("vertical_gust", 2.0), ("lateral_gust", 3.0)):
        air = specs[name].air()
        v = np.asarray(airfield.velocity(air, 0.0, jnp.asarray(p_mid)))
        assert np.linalg.norm(v) == pytest.approx(amp, rel=1e-5)  # the peak, s = H
    assert specs["light_turbulence_s1"].turbulence.seed == 1
    assert specs["moderate_turbulence_s0"].onset == presets.AIR_ONSET_S


def test_the_rough_air_setting_is_the_model_s_own():
    """The paper's model has a rough-air setting (2 Hz and its gains); the unsteady model none:
    in turbulence its preset flies its calm-air settings (``robustness.report(aero=...)`` and
    ``mjx-bird track --aero unsteady --air ...``), never the paper model's over them."""
    name = "seagull_vehicle"
    f, g, _ = presets.rough_air(name)
    assert f == 2.0 and g != presets.gains(name)
    assert presets.rough_variant(name)["frequency"] == 2.0
    assert presets.rough_air(name, presets.gains(name, "unsteady"), aero="unsteady") is None
    assert presets.rough_variant(name, "unsteady") == {}
    from mjx_bird.cosine.planner import PlannerConfig

    assert presets.rough_planner(name, "unsteady") == PlannerConfig() != presets.rough_planner(name)


def test_case_metrics_on_a_hand_made_flight(bird):
    """A straight path flown exactly at 2.5 m/s until a crash at 11 s, then wild: the points
    before the crash are reached with zero error, the last is judged on the flight before it;
    the airspeed is taken once the air has come in (from AIR_ONSET_S + AIR_RAMP_S = 10 s)."""
    pts = np.array([[0.0, 0.0, 10.0], [10.0, 0.0, 10.0], [20.0, 0.0, 10.0], [30.0, 0.0, 10.0]])
    t = np.arange(0.0, 14.0, 0.01)
    com = np.column_stack([2.5 * t, np.zeros_like(t), np.full_like(t, 10.0)])
    com[t >= 11.0] = [5.0, 7.0, -1.0]  # after the crash: must not count
    qpos = np.tile(np.asarray(sim.init(bird).data.qpos), (len(t), 1))
    qvel = np.zeros((len(t), bird.mx.nv))
    qvel[:, 0] = 2.5
    qvel[t >= 11.0, 0] = 0.1
    rec = {"time": t, "com": com, "qpos": qpos, "qvel": qvel}
    m = robustness.case_metrics(bird, pts, rec, sim.FAIL_GROUND, 11.0)
    assert m["crashed"] and m["crash_time_s"] == 11.0
    assert m["n_reached"] == 3 and not m["all_reached_in_order"] and not m["ok"]
    assert m["max_error_3d_m"] == pytest.approx(2.525, abs=0.01)  # closest at x = 27.475
    assert m["inside_joint_stops"]
    assert m["min_airspeed_m_s"] == pytest.approx(2.5)
    ok = robustness.case_metrics(bird, pts[:3], rec, sim.OK, float("nan"))
    assert ok["ok"] and ok["max_error_3d_m"] == pytest.approx(0.0, abs=1e-9)


def test_batched_trials_equal_single_flights(bird):
    """Members of a batched flight (``fly_airs``: each its own air, gains and wingbeat
    frequency) equal the same flights flown alone by ``tracking.track``: one in still air with
    the defaults, one in a crosswind with other gains, one with the rough-air setting
    (``presets.rough_variant`` in the batch, ``presets.rough_air`` alone: 2 Hz, guidance and
    follower gains)."""
    from mjx_bird.runs import tracking

    pts = paths.builtin_path("straight_climb")
    seconds = 0.4
    cross = wind.AirSpec(steady=(0.0, 2.0, 0.5))
    variant = G.GuidanceGains(k_psi=0.8, delta_trim=0.42)
    rough = presets.rough_variant(bird.morph.name)
    assert rough["frequency"] != bird.physics.flap_frequency_hz
    rec, fail, _ = robustness.fly_airs(
        bird,
        pts,
        [wind.AirSpec(), cross, cross],
        seconds,
        [{}, {"k_psi": 0.8, "delta_trim": 0.42}, rough],
    )
    assert np.all(fail == sim.OK)
    f, g_rough, fg_rough = presets.rough_air(bird.morph.name)
    flights = (
        (None, None, None, None),
        (cross, variant, None, None),
        (cross, g_rough, fg_rough, f),
    )
    for i, (air, g, fg, freq) in enumerate(flights):
        alone, _, _ = tracking.track(
            bird, pts, seconds, gains=g, fgains=fg, progress=False, air=air, frequency=freq
        )
        np.testing.assert_allclose(rec["qpos"][i], alone["qpos"], rtol=1e-5, atol=1e-5)
        np.testing.assert_allclose(rec["com"][i], alone["com"], rtol=1e-5, atol=1e-5)
    assert np.abs(rec["qvel"][0] - rec["qvel"][1]).max() > 1e-3  # the members differ
    # The rough-air member's wingbeat advanced at its own frequency: 2 pi f per second.
    dtheta = np.diff(np.unwrap(rec["theta"][2]))
    np.testing.assert_allclose(dtheta, 2 * np.pi * f * bird.dt, rtol=1e-4)
    np.testing.assert_allclose(
        np.diff(np.unwrap(rec["theta"][1])), 2 * np.pi * 1.5 * bird.dt, rtol=1e-4
    )


@pytest.mark.parametrize("vz_ref", [0.5, 0.0, -0.1, -1.0])
def test_the_delta_floor_drops_with_the_commanded_descent_only(bird, vz_ref):
    """Fast enough that the energy loop asks for less than the floor: Delta is the floor, which
    is delta_min for a level or climbing reference and delta_min + k_dmin vz_ref (never below
    delta_min_descent) for a descending one."""
    g = G.GuidanceGains()
    speed = 9.0
    assert g.delta_trim + g.k_v * (g.v_ref - speed) + g.k_vz * abs(vz_ref) < g.delta_min_descent
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    state = sim.init(bird, qvel=qvel, theta=0.01)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    ref = G.Reference(z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(vz_ref))
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0))
    gs = gs.replace(delta=jnp.asarray([g.delta_min, g.delta_min, 0.0]))
    params, _ = G.command(bird, state, gs, ref, g)
    floor = max(g.delta_min + g.k_dmin * min(vz_ref, 0.0), g.delta_min_descent)
    fade = 1.0 / (1.0 + math.exp(-(speed - g.v_flap) / (0.25 * g.v_flap_width)))
    np.testing.assert_allclose(np.asarray(params.delta[:2]), [floor * fade] * 2, rtol=1e-5)
    assert (floor == g.delta_min) == (vz_ref >= 0.0)


@pytest.mark.parametrize("w_z", [1.0, -1.0])
@pytest.mark.parametrize("speed", [6.0, 9.0])
def test_rising_air_takes_delta_and_its_floor_down_by_k_wd(bird, w_z, speed):
    """With the sensed air rising (or sinking) at w_z, the energy loop asks k_wd w_z less Delta
    (more in sinking air), and Delta's floor drops by k_wd w_z in rising air only: at 6 m/s the
    demand is inside its bounds and moves by exactly k_wd w_z; at 9 m/s it is below the floor and
    Delta is the floor, delta_min - k_wd w_z in rising air and delta_min in sinking air."""
    g = G.GuidanceGains(k_wd=0.1)
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    state = sim.init(bird, qvel=qvel, theta=0.01)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    ref = G.Reference(z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0))
    demand = g.delta_trim + g.k_v * (g.v_ref - speed) - g.k_wd * w_z
    floor = g.delta_min - g.k_wd * max(w_z, 0.0)
    want = min(max(demand, floor), g.delta_max)
    assert (demand > floor) == (speed == 6.0)
    air = wind.AirSpec(steady=(0.0, 0.0, w_z)).air()
    gs = G.init_guidance(0.0).replace(
        theta_prev=jnp.asarray(6.0),
        wind=jnp.asarray([0.0, 0.0, w_z]),
        delta=jnp.asarray([want, want, 0.0]),
    )
    params, new = G.command(bird, state, gs, ref, g, air)
    np.testing.assert_allclose(np.asarray(new.wind), [0.0, 0.0, w_z], atol=1e-6)
    fade = 1.0 / (1.0 + math.exp(-(speed - g.v_flap) / (0.25 * g.v_flap_width)))
    np.testing.assert_allclose(np.asarray(params.delta[:2]), [want * fade] * 2, rtol=1e-5)
    still, _ = G.command(bird, state, gs.replace(wind=jnp.zeros(3)), ref, g)
    moved = float(params.delta[0] - still.delta[0])
    assert (abs(moved) > 0.05) == (speed == 6.0 or w_z > 0.0)


@pytest.mark.parametrize("w_z, k_wz", [(1.0, 1.0), (-1.5, 0.5), (4.0, 1.0)])
def test_rising_air_lowers_the_pitch_reference_by_k_wz_its_angle(bird, w_z, k_wz):
    """The pitch reference drops by k_wz atan(w_z / V) (at most ``GUST_PITCH_MAX``; sinking
    air raises it) against the same state in still air, faded in with flight speed as the whole
    reference is; through the reference's filter one step moves it dt / tau_theta of that."""
    g = G.GuidanceGains(k_wz=k_wz)
    speed = 8.0
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    state = sim.init(bird, qvel=qvel, theta=0.01)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    ref = G.Reference(z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0))
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0), wind=jnp.asarray([0, 0, w_z]))
    air = wind.AirSpec(steady=(0.0, 0.0, w_z)).air()
    _, moving = G.command(bird, state, gs, ref, g, air)
    _, still = G.command(bird, state, gs.replace(wind=jnp.zeros(3)), ref, g)
    drop = min(max(k_wz * math.atan(w_z / speed), -G.GUST_PITCH_MAX), G.GUST_PITCH_MAX)
    assert (abs(drop) == G.GUST_PITCH_MAX) == (w_z == 4.0)
    moved = float(moving.theta_ref - still.theta_ref)
    fade = 1.0 / (1.0 + math.exp(-(speed - g.v_flap) / (0.25 * g.v_flap_width)))
    assert moved == pytest.approx(-drop * fade * bird.dt / g.tau_theta, rel=1e-4)


@pytest.mark.parametrize(
    "variant, match",
    [
        ({"k_nonsense": 1.0}, "unknown gain"),
        ({"frequency": -1.0}, "finite and > 0"),
        ({"frequency": float("nan")}, "finite and > 0"),
    ],
)
def test_fly_airs_refuses_bad_variants_before_flying(bird, variant, match):
    with pytest.raises(ValueError, match=match):
        robustness.fly_airs(
            bird, paths.builtin_path("straight_climb"), [wind.AirSpec()], 0.1, [variant]
        )


@pytest.mark.parametrize("one_wing", [0.0, 1.0])
def test_yaw_with_the_wings_gliding(bird, one_wing):
    """A sideslip with the energy loop's Delta at 0 (floor and ceiling 0): off, the asymmetry
    gives Delta_r = -Delta_l (both wings flap in antiphase by k_beta beta fade^2); with
    ``yaw_one_wing`` the wing on the outside of the sideslip flaps by twice that, the other
    glides (Delta 0), and the difference is the same."""
    g = G.GuidanceGains(delta_min=0.0, delta_max=0.0, delta_trim=0.0, yaw_one_wing=one_wing)
    crab = math.atan2(-W_Y, V_GROUND)
    state = _cruise_state(bird, crab)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    ref = G.Reference(z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0))
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0))
    params, _ = G.command(bird, state, gs, ref, g)
    dr, dl = np.asarray(params.delta[:2], float)
    fade = 1.0 / (1.0 + math.exp(-(V_GROUND - g.v_flap) / (0.25 * g.v_flap_width)))
    dy = g.k_beta * crab * fade**2  # (beta < 0 here: the right wing flaps)
    assert dl - dr == pytest.approx(2 * dy, rel=1e-4)
    if one_wing:
        assert dl == 0.0 and dr == pytest.approx(-2 * dy, rel=1e-4)
    else:
        assert dr == pytest.approx(-dl, abs=1e-7) and dr == pytest.approx(-dy, rel=1e-4)


@pytest.mark.parametrize("speed", [7.85, 9.0, 11.0])
def test_the_turn_bank_fed_forward_with_the_airspeed_by_k_vff(bird, speed):
    """On a turning reference (curvature kappa) in still air, k_vff adds k_vff times the change
    of the coordinated-turn bank from v_bank to the airspeed V, -atan(V^2 kappa / g) +
    atan(v_bank^2 kappa / g), to the bank reference: the roll loop's twist moves by k_phi times
    that (faded in with speed); nothing at V = v_bank."""
    kappa, k_vff = 0.02, 1.0
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    state = sim.init(bird, qvel=qvel, theta=0.01)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    ref = G.Reference(
        z=jnp.asarray(com[2]), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0), kappa=jnp.asarray(kappa)
    )
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0))
    g0 = G.GuidanceGains()
    base, _ = G.command(bird, state, gs, ref, g0)
    fed, _ = G.command(bird, state, gs, ref, g0.replace(k_vff=k_vff))
    grav = bird.physics.gravity
    dphi = -math.atan(speed**2 * kappa / grav) + math.atan(g0.v_bank**2 * kappa / grav)
    fade = 1.0 / (1.0 + math.exp(-(speed - g0.v_flap) / (0.25 * g0.v_flap_width)))
    moved = float(fed.offset[2] - base.offset[2])
    assert moved == pytest.approx(g0.k_phi * k_vff * dphi * fade, rel=1e-4, abs=1e-7)
    assert float(fed.offset[8] - base.offset[8]) == pytest.approx(-moved, abs=1e-7)
    assert (abs(moved) > 1e-3) == (speed != 7.85)


@pytest.mark.parametrize("speed", [6.0, 8.0, 10.0])
def test_the_speed_protection_pitches_down_by_k_vp_below_v_protect(bird, speed):
    """In level flight at airspeed V, k_vp lowers the (unfiltered) pitch reference by
    k_vp max(v_protect - V, 0), past the theta_max clip, faded in with speed: the filtered
    reference moves by that times dt / tau_theta in one step, and the tail bend by k_tb times
    that; nothing at or above v_protect."""
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = speed
    state = sim.init(bird, qvel=qvel, theta=0.01)
    com = np.asarray(state.data.subtree_com[bird.trunk_id])
    # far below the reference: the pitch reference sits at its +theta_max clip
    ref = G.Reference(z=jnp.asarray(com[2] + 50.0), psi=jnp.asarray(0.0), vz=jnp.asarray(0.0))
    gs = G.init_guidance(0.0).replace(theta_prev=jnp.asarray(6.0))
    g0 = G.GuidanceGains()
    k_vp = 0.25
    base_p, base = G.command(bird, state, gs, ref, g0)
    prot_p, prot = G.command(bird, state, gs, ref, g0.replace(k_vp=k_vp))
    fade = 1.0 / (1.0 + math.exp(-(speed - g0.v_flap) / (0.25 * g0.v_flap_width)))
    want = -k_vp * max(g0.v_protect - speed, 0.0) * fade * bird.dt / g0.tau_theta
    moved = float(prot.theta_ref - base.theta_ref)
    assert moved == pytest.approx(want, rel=1e-4, abs=1e-9)
    bend = float(prot_p.offset[12] - base_p.offset[12])
    assert bend == pytest.approx(g0.k_tb * want, rel=1e-4, abs=1e-9)
    assert (abs(moved) > 0.0) == (speed < g0.v_protect)
