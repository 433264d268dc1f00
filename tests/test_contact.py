"""Contact (``Physics.contact``): the flying model unchanged without it, bodies at rest on the ground
at the height of a hand calculation and of C MuJoCo, the batched contact step at batch 1000, and
the landing figures of a hand-made trajectory."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from mujoco import mjx

from mjx_bird.physics import contact, mjcf, model, sim
from mjx_bird.physics.frames import euler_rpy
from mjx_bird.runs import landing

#: Rest height of a body on the ground, MJX against C MuJoCo (same MJCF, same CG solver): 10 um
#: (measured 0.4 um: float32 against float64 and the solver's 1e-5 tolerance).
REST_VS_C = 1e-5
#: Rest height against the hand calculation (``contact.rest_penetration``): 10 um (measured
#: 0.4 um; the depth itself is 0.37 mm).
REST_VS_HAND = 1e-5
#: Steps of the drop: 0.56 s at the vehicle's dt, enough for the bodies to come to rest (the
#: fall from 0.2-0.25 m takes 0.2 s; the contact is critically damped, solref 0.02 s, 1).
N_DROP = 300


def drop_mjcf(physics: mjcf.Physics) -> str:
    """A small model with the vehicle's contact options (``mjcf.contact_fields``): a frictionless
    sphere (condim 1) and the vehicle's trunk ellipsoid carrying the vehicle's whole mass (condim 3,
    as in the vehicle), each dropped from 0.2 m above the ground; they touch the ground only, not
    each other."""
    f = mjcf.contact_fields(physics)
    a, b, c = model.seagull_vehicle().trunk_semi_axes
    return textwrap.dedent(f"""
        <mujoco>
          <option timestep="{physics.timestep:.9g}" gravity="0 0 {-physics.gravity:g}"
                  integrator="Euler" jacobian="sparse" solver="CG" tolerance="1e-5"
                  iterations="{f["iterations"]}"{f["ls_iterations"]}>
            <flag {f["flags"]}/>
          </option>
          <worldbody>
            <geom name="ground" type="plane" size="10 10 0.1" contype="0" conaffinity="1"/>
            <body name="sphere" pos="0 0 0.25"><freejoint/>
              <geom type="sphere" size="0.05" mass="1" condim="1" contype="1" conaffinity="0"/></body>
            <body name="trunk" pos="1 0 0.26"><freejoint/>
              <geom type="ellipsoid" size="{a} {b} {c}" mass="1.6" contype="1" conaffinity="0"/></body>
          </worldbody>
        </mujoco>""")


def test_flying_model_unchanged_without_contact():
    xml = mjcf.build_mjcf()
    # contact settings do nothing while contact is off: the MJCF is the flying model's
    assert mjcf.build_mjcf(physics=mjcf.Physics(contact_iterations=9)) == xml
    assert '<flag contact="disable" constraint="disable"' in xml
    assert 'iterations="1">' in xml
    for absent in ("<contact>", "<pair", 'name="perch"', 'name="trunk_body"', "ls_iterations"):
        assert absent not in xml
    with_contact = mjcf.build_mjcf(
        physics=mjcf.Physics(contact=True, dynamics="mjx", perch=(5, 0, 1, 0.05, 1))
    )
    pairs = with_contact.count("<pair ")
    assert pairs == 2 * len(mjcf.CONTACT_GEOMS)  # ground and perch, trunk and tail only
    mj = mujoco.MjModel.from_xml_string(with_contact)
    wings = set(contact.wing_geoms(mj).tolist())
    assert not wings & set(mj.pair_geom1.tolist() + mj.pair_geom2.tolist())
    with pytest.raises(ValueError, match="dynamics='mjx'"):
        mjcf.Physics(contact=True).validate()


def test_flying_step_takes_the_unconstrained_path(bird):
    """Without contact the step is today's flying step: the model has no constraint row (so
    ``sim._dynamics`` takes the unconstrained branch, qacc = qacc_smooth) and the step reports no
    contact figure."""
    assert bird.physics == mjcf.Physics() and not bird.physics.contact
    d = mjx.make_data(bird.mx, impl="jax")
    assert d._impl.efc_J.size == 0 and d._impl.contact.dist.size == 0
    state = sim.init(bird)
    _, info = jax.eval_shape(
        lambda s: sim.step(bird, s, jnp.zeros(15), jnp.zeros(15), aero_on=False), state
    )
    assert set(info) == {"ctrl", "xfrc", "com"}


#: Batch of the contact step in the subprocess: the size at which a batched LAPACK Cholesky can
#: hang on this CPU backend (the CG solve has none).
BATCH = 1000

DROP_SCRIPT = """
import sys, jax, jax.numpy as jnp, mujoco, numpy as np
from mujoco import mjx
mj = mujoco.MjModel.from_xml_string(sys.argv[1])
batch, n = int(sys.argv[2]), int(sys.argv[3])
mx = mjx.put_model(mj, impl="jax")
d0 = mjx.make_data(mx, impl="jax")
# every member dropped from its own height, 0 to 5 cm above the model's
lift = jnp.linspace(0.0, 0.05, batch)
qpos = jnp.tile(d0.qpos, (batch, 1)).at[:, jnp.array([2, 9])].add(lift[:, None])
d = jax.vmap(lambda q: d0.replace(qpos=q))(qpos)
step = jax.vmap(lambda d: mjx.step(mx, d))
run = jax.jit(lambda d: jax.lax.scan(lambda d, _: (step(d), None), d, None, length=n)[0])
d = jax.block_until_ready(run(d))
force = jax.vmap(lambda d: jnp.sum(d._impl.efc_force))(d)
np.savez(sys.argv[4], qpos=np.asarray(d.qpos), qvel=np.asarray(d.qvel), force=np.asarray(force))
"""


@pytest.fixture(scope="module")
def drop(tmp_path_factory):
    """The drop model stepped by MJX at batch ``BATCH`` for ``N_DROP`` steps in a subprocess (a
    hang fails at the timeout instead of stalling the suite), and by C MuJoCo from the first
    member's state."""
    physics = mjcf.Physics(contact=True, dynamics="mjx")
    xml = drop_mjcf(physics)
    out = tmp_path_factory.mktemp("drop") / "drop.npz"
    run = subprocess.run(
        [sys.executable, "-c", DROP_SCRIPT, xml, str(BATCH), str(N_DROP), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    mj = mujoco.MjModel.from_xml_string(xml)
    dc = mujoco.MjData(mj)
    for _ in range(N_DROP):
        mujoco.mj_step(mj, dc)
    return physics, mj, dict(np.load(out)), dc


def test_batched_contact_step_at_batch_1000_completes(drop):
    """The contact solve (CG, no LAPACK call) at batch 1000 finishes (within the subprocess's
    300 s timeout) and every member, whatever its drop height, comes to rest at the same height."""
    _, _, res, _ = drop
    z = res["qpos"][:, [2, 9]]
    assert z.shape == (BATCH, 2) and np.isfinite(res["qpos"]).all()
    np.testing.assert_allclose(z, np.broadcast_to(z[:1], z.shape), atol=REST_VS_C)


def test_rest_height_hand_calculation_and_c_mujoco(drop):
    physics, mj, res, dc = drop
    z, zc = res["qpos"][0, [2, 9]], dc.qpos[[2, 9]]
    c = model.seagull_vehicle().trunk_semi_axes[2]
    # Hand calculation: the sphere's radius and the ellipsoid's vertical semi-axis less the resting
    # penetration (one contact each; the frictional pyramid of the ellipsoid sinks as deep as the
    # frictionless sphere)
    depth = contact.rest_penetration(physics)
    assert 3e-4 < depth < 4e-4
    np.testing.assert_allclose(z, [0.05 - depth, c - depth], atol=REST_VS_HAND)
    np.testing.assert_allclose(zc, [0.05 - depth, c - depth], atol=REST_VS_HAND)
    np.testing.assert_allclose(z, zc, atol=REST_VS_C)
    # at rest: no speed left, the contact carries the weight
    assert np.abs(res["qvel"][0]).max() < 1e-2
    weight = float(mj.body_mass.sum()) * physics.gravity
    assert abs(float(res["force"][0]) / weight - 1.0) < 0.02


def _quat_rpy(roll, pitch):
    """Unit quaternion of roll (about x) then pitch (nose-up +, about -y)."""
    qr = np.array([math.cos(roll / 2), math.sin(roll / 2), 0, 0])
    qp = np.array([math.cos(-pitch / 2), 0, math.sin(-pitch / 2), 0])
    w1, x1, y1, z1 = qp
    w2, x2, y2, z2 = qr
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _hand_made(mj, roll_deg: float):
    """A straight descent at vx = 2.5, vz = -0.8 m/s touching down at step 100 (t = 0.2 s,
    dt = 2 ms) at x = 201, y = 1 m with a contact force that peaks at 2.5 weights."""
    n, dt = 200, 0.002
    t = np.arange(n) * dt
    com = np.stack([200.75 + 2.5 * t, np.ones(n), 0.3 - 0.8 * (t - 0.2)], axis=1)
    qpos = np.tile(np.array(mj.qpos0), (n, 1))
    qpos[:, :3] = com
    qpos[:, 3:7] = _quat_rpy(math.radians(roll_deg), math.radians(12.0))
    dist = np.where(np.arange(n) < 100, 0.01, -0.001)
    weight = float(mj.body_mass.sum()) * 9.81
    force = np.where(np.arange(n) < 100, 0.0, weight * np.minimum(2.5, 0.05 * (np.arange(n) - 99)))
    return {"time": t, "com": com, "qpos": qpos, "contact_dist": dist, "contact_force": force}, dt


def test_landing_metrics_of_a_hand_made_trajectory():
    mj = model.build(physics=mjcf.Physics(contact=True, dynamics="mjx")).mj
    weight = float(mj.body_mass.sum()) * 9.81
    rec, dt = _hand_made(mj, 4.0)
    m = landing.landing_metrics(mj, rec, (200.0, 0.0, 0.0), dt, weight)
    assert m["touchdown_time_s"] == pytest.approx(0.2)
    assert m["touchdown_error_m"] == pytest.approx(math.hypot(1.25, 1.0), abs=1e-9)
    assert m["along_track_error_m"] == pytest.approx(1.25, abs=1e-9)
    assert m["v_horizontal_m_s"] == pytest.approx(2.5, abs=1e-9)
    assert m["v_vertical_m_s"] == pytest.approx(-0.8, abs=1e-9)
    rpy = np.degrees(np.asarray(euler_rpy(jnp.asarray(rec["qpos"][100, 3:7]))))
    assert rpy[0] == pytest.approx(4.0, abs=1e-3) and rpy[1] == pytest.approx(12.0, abs=1e-3)
    assert m["roll_deg"] == pytest.approx(4.0, abs=1e-3)
    assert m["pitch_deg"] == pytest.approx(12.0, abs=1e-3)
    assert m["max_roll_before_deg"] == pytest.approx(4.0, abs=1e-3)
    assert m["max_pitch_before_deg"] == pytest.approx(12.0, abs=1e-3)
    # banked 30 deg 0.1-0.2 s before the contact (inside the 2 s window), level-ish at it
    banked = {**rec, "qpos": rec["qpos"].copy()}
    banked["qpos"][:50, 3:7] = _quat_rpy(math.radians(30.0), math.radians(12.0))
    mb = landing.landing_metrics(mj, banked, (200.0, 0.0, 0.0), dt, weight)
    assert mb["roll_deg"] == pytest.approx(4.0, abs=1e-3)
    assert mb["max_roll_before_deg"] == pytest.approx(30.0, abs=1e-3)
    # upright at the contact but banked past the goal's 20 deg on the way in: not the goal's
    # landing; inside the resolve's 45 deg
    assert m["goal"] and not mb["goal"] and mb["resolve"]
    assert m["peak_contact_force_body_weights"] == pytest.approx(2.5)
    # trunk 0.14-0.3 m up and rolled 4 deg: the wings clear the ground
    assert not m["wing_contact"] and m["min_wing_clearance_m"] > 0
    assert m["goal"]
    # rolled 60 deg at 0.3 m - 0.8 m/s: the low wing tip goes into the ground
    rolled, _ = _hand_made(mj, 60.0)
    m = landing.landing_metrics(mj, rolled, (200.0, 0.0, 0.0), dt, weight)
    assert m["wing_contact"] and m["min_wing_clearance_m"] < 0
    assert not m["goal"] and not m["resolve"]
    assert (
        landing.landing_metrics(mj, {**rec, "contact_dist": np.ones(200)}, (0, 0, 0), dt, 1)[
            "touched_down"
        ]
        is False
    )


@pytest.mark.parametrize(
    "argv, allowed",
    [
        (["--target", "50", "0", "0"], "190-2000 m"),
        (["--target", "300", "0", "-1"], "[0, 20] m"),
        (["--target", "300", "0", "9", "--cruise-z", "10"], "[12, 40] m"),
    ],
)
def test_land_command_refuses_bad_targets(argv, allowed, tmp_path, capsys):
    from mjx_bird import cli

    code = cli.main(["land", *argv, "--out", str(tmp_path / "land")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and allowed in err[0], err
    assert not (tmp_path / "land").exists()  # refused before anything was built or written


@pytest.mark.parametrize(
    "extra, allowed",
    [
        (["--wind", "0,30,0"], "[-20, 20] m/s"),
        (["--turbulence", "extreme"], "light"),
        (["--wind-seed", "-1"], "[0, 4294967295]"),
    ],
)
def test_land_command_refuses_bad_air(extra, allowed, tmp_path, capsys):
    from mjx_bird import cli

    argv = ["land", "--target", "300", "0", "0", "--out", str(tmp_path / "land"), *extra]
    try:
        code = cli.main(argv)
    except SystemExit as e:  # argparse's own refusal: usage, then one error line
        code = e.code
    err = [x for x in capsys.readouterr().err.strip().splitlines() if "error" in x]
    assert code == 2 and len(err) == 1 and allowed in err[0], err
    assert not (tmp_path / "land").exists()


def test_cruise_altitude_ramps_from_the_release_height_by_hand():
    from mjx_bird.cosine import landing as L

    def at(cruise_z, t):
        plan = L.LandingPlan(target=jnp.zeros(3), cruise_z=cruise_z, release_z=10.0)
        z, vz = L.cruise_altitude(plan, jnp.asarray(t, jnp.float32))
        return float(z), float(vz)

    # equal heights: the release height and no climb rate, at every time
    for t in (0.0, 4.0, 30.0):
        assert at(10.0, t) == (10.0, 0.0)
    # 5 m up at 0.5 m/s from t = 4 s: 1 m by t = 6 s, capped at 15 m from t = 14 s
    assert at(15.0, 2.0) == (10.0, 0.0)
    assert at(15.0, 6.0) == pytest.approx((11.0, 0.5), abs=1e-6)
    assert at(15.0, 20.0) == pytest.approx((15.0, 0.0), abs=1e-6)
    # 2 m down: -0.5 m/s until 8 m at t = 8 s
    assert at(8.0, 6.0) == pytest.approx((9.0, -0.5), abs=1e-6)
    assert at(8.0, 9.0) == pytest.approx((8.0, 0.0), abs=1e-6)


def test_approach_level_run_and_floor_by_hand():
    """The approach's altitude reference (``cosine.landing.reference``) on a ground target at
    x = 200 m from a 10 m cruise, the approach begun at x = 100 m with lead 5 m, straight in (no
    orbit): the plain slope, a 35 m level run before it, and a 1 m floor under it."""
    from mjx_bird.cosine import landing as L

    lstate = L.LandingState(
        phase=jnp.asarray(L.APPROACH), psi_ref=jnp.asarray(0.0), start=jnp.asarray([100.0, 0.0])
    )

    def ref(x, **kw):
        straight = {"orbit_radius": 0.0, "level_run": 0.0, "floor_height": 0.0, **kw}
        plan = L.LandingPlan(
            target=jnp.asarray([200.0, 0.0, 0.0]),
            cruise_z=10.0,
            lead=5.0,
            v_approach=6.0,
            **straight,
        )
        com = jnp.asarray([x, 0.0, 9.0])
        r, _, _ = L.reference(plan, lstate, com, L.APPROACH)
        return float(r.z), float(r.vz)

    # plain: 10 m over the 95 m from x = 100 to x = 195, at 6 m/s along it
    slope = 10.0 / 95.0
    assert ref(100.0) == pytest.approx((10.0, -6.0 * slope), rel=1e-5)
    assert ref(147.5) == pytest.approx((5.0, -6.0 * slope), abs=1e-4)
    # a level run of 35 m: 10 m and no descent to x = 135, then 10 m over the 60 m left
    assert ref(120.0, level_run=35.0) == pytest.approx((10.0, 0.0), abs=1e-5)
    assert ref(165.0, level_run=35.0) == pytest.approx((5.0, -1.0), abs=1e-4)
    # a floor 1 m up: the plain slope above it, level at 1 m (no descent) once the slope is
    # below it (x > 185.5), and the flare by distance, not height, is the controller's
    assert ref(147.5, floor_height=1.0) == pytest.approx(ref(147.5), abs=1e-6)
    assert ref(190.0, floor_height=1.0) == pytest.approx((1.0, 0.0), abs=1e-6)
    assert ref(190.0)[0] == pytest.approx(5.0 * slope, abs=1e-4)


def test_orbit_reference_and_exit_by_hand():
    """The orbit (``LandingPlan.orbit_radius`` > 0) on a ground target at x = 200 m from a 10 m
    cruise, the approach begun at x = 100 m at t = 20 s: a circle of 20 m to the left, centre
    (100, 20); the heading aims 15 m ahead on it; the altitude sinks at 0.5 m/s to 3 m; the
    vehicle leaves once it and the reference are that low and it is headed for the target
    (within 25 deg), and the straight
    approach's top is then the exit height."""
    from mjx_bird.cosine import landing as L

    plan = L.LandingPlan(
        target=jnp.asarray([200.0, 0.0, 0.0]),
        cruise_z=10.0,
        lead=5.0,
        v_approach=6.0,
        orbit_radius=20.0,
        orbit_sink=0.5,
        orbit_exit=3.0,
        orbit_lookahead=15.0,
    )
    orbit, centre, t0 = L.orbit_begin(plan, jnp.asarray([100.0, 0.0, 10.0]), 20.0)
    assert float(orbit) == 1.0 and float(t0) == 20.0
    assert np.allclose(centre, [100.0, 20.0], atol=1e-5)
    ls = L.LandingState(
        phase=jnp.asarray(L.APPROACH),
        psi_ref=jnp.asarray(0.0),
        start=jnp.asarray([100.0, 0.0]),
        orbit=orbit,
        centre=centre,
        t0=t0,
    )
    # at the circle's bottom (100, 0), 4 s in: aim 0.75 rad further round (counter-clockwise)
    com = jnp.asarray([100.0, 0.0, 8.0])
    ref, psi, _ = L.reference(plan, ls, com, L.APPROACH, 24.0)
    a = -math.pi / 2 + 0.75
    aim = (100.0 + 20.0 * math.cos(a), 20.0 + 20.0 * math.sin(a))
    assert float(psi) == pytest.approx(math.atan2(aim[1], aim[0] - 100.0), abs=1e-5)
    assert (float(ref.z), float(ref.vz)) == pytest.approx((8.0, -0.5), abs=1e-5)
    # 30 s in: the reference is held at the exit height
    ref, _, _ = L.reference(plan, ls, com, L.APPROACH, 50.0)
    assert (float(ref.z), float(ref.vz)) == pytest.approx((3.0, 0.0), abs=1e-5)
    east, north = jnp.asarray([7.0, 0.0, 0.0]), jnp.asarray([0.0, 7.0, 0.0])
    low = jnp.asarray([100.0, 0.0, 3.0 + L.ORBIT_MARGIN - 0.01])
    assert not bool(L.orbit_done(plan, ls, low, east, 30.0))  # headed there, reference high
    assert bool(L.orbit_done(plan, ls, low, east, 40.0))  # 10 m - 0.5 * 20 s = 3 m: out
    assert not bool(L.orbit_done(plan, ls, com, east, 40.0))  # the vehicle itself still high
    assert not bool(L.orbit_done(plan, ls, low, north, 40.0))  # low, but headed away
    aim = L.ORBIT_AIM
    for off, out in ((aim - 0.01, True), (aim + 0.01, False)):
        v = jnp.asarray([7.0 * math.cos(off), 7.0 * math.sin(off), 0.0])
        assert bool(L.orbit_done(plan, ls, low, v, 40.0)) == out
    # off the circle: the straight approach from 3 m over the 95 m to x = 195
    ls = ls.replace(orbit=jnp.asarray(0.0))
    ref, _, _ = L.reference(plan, ls, com, L.APPROACH, 40.0)
    assert (float(ref.z), float(ref.vz)) == pytest.approx((3.0, -6.0 * 3.0 / 95.0), abs=1e-4)
    # no orbit: nothing changes (the first leg's slope from the cruise altitude)
    plain = plan.replace(orbit_radius=0.0)
    assert float(L.orbit_begin(plain, com, 20.0)[0]) == 0.0
    ref, _, _ = L.reference(plain, ls, com, L.APPROACH, 40.0)
    assert float(ref.z) == pytest.approx(10.0, abs=1e-4)


def test_the_landing_guidance_senses_the_air(bird):
    """In moving air the landing controller is handed the air (``senses_air``) and its probe
    reads it: after one step in a steady 3 m/s crosswind the guidance's wind estimate has moved
    dt / tau_wind of the way to it (``guidance.command``); in still air it stays 0, and in an air
    of zero wind the joint targets are those of still air."""
    from mjx_bird.cosine import guidance as G
    from mjx_bird.cosine import landing as L
    from mjx_bird.physics import wind

    g = G.GuidanceGains()
    ctrl = L.controller(g)
    assert ctrl.senses_air
    plan = landing.jax_plan(L.LandingPlan(target=np.asarray([200.0, 0.0, 0.0], np.float32)))
    state = sim.init(bird)
    still_out, (gs_still, _, _) = ctrl(bird, state, L.init_state(plan))
    air = wind.AirSpec(steady=(0.0, 3.0, 0.0)).validate().air()
    _, (gs_air, _, _) = ctrl(bird, state, L.init_state(plan), air)
    assert np.allclose(gs_still.wind, 0.0)
    assert np.allclose(gs_air.wind, [0.0, 3.0 * bird.dt / g.tau_wind, 0.0], rtol=1e-5)
    calm = wind.AirSpec(steady=(0.0, 0.0, 0.0)).air()
    calm_out, (gs_calm, _, _) = ctrl(bird, state, L.init_state(plan), calm)
    assert np.allclose(gs_calm.wind, 0.0)
    assert np.allclose(calm_out[0], still_out[0], atol=1e-7, rtol=0)


def test_the_plan_yaws_by_one_wing_in_the_approach_and_flare_only():
    """``LandingPlan.yaw_one_wing`` reaches the guidance gains of the approach and the flare (and
    the ground phase after it), never those of cruise (there it is 0 whatever the plan)."""
    from mjx_bird.cosine import guidance as G
    from mjx_bird.cosine import landing as L

    g = G.GuidanceGains()
    for one_wing in (0.0, 1.0):
        plan = L.LandingPlan(target=jnp.zeros(3), yaw_one_wing=one_wing)
        got = [
            float(L._phase_gains(g, plan, jnp.asarray(p)).yaw_one_wing)
            for p in (L.CRUISE, L.APPROACH, L.FLARE, L.GROUND)
        ]
        assert got == [0.0, one_wing, one_wing, one_wing]


def test_the_wings_lower_on_the_ground_by_dihedral_touch(bird):
    """``LandingPlan.dihedral_touch`` moves both wings' flapping offsets by its value in the ground
    phase only (the wings stop flapping there, so two joint targets move by exactly that and no
    other does); in the flare the targets are those of a plan without it."""
    from mjx_bird.cosine import guidance as G
    from mjx_bird.cosine import landing as L

    ctrl = L.controller(G.GuidanceGains())
    state = sim.init(bird)

    def targets(phase, touch):
        # the target far below: the flare stays the flare (the ground phase never goes back)
        target = jnp.asarray([0.0, 0.0, -50.0])
        plan = landing.jax_plan(L.LandingPlan(target=target, dihedral_touch=touch))
        gs, ls, p = L.init_state(plan)
        out, (_, ls_out, _) = ctrl(bird, state, (gs, ls.replace(phase=jnp.asarray(phase)), p))
        assert int(ls_out.phase) == phase
        return np.asarray(out[0])

    moved = targets(L.GROUND, 0.2) - targets(L.GROUND, 0.0)
    assert np.count_nonzero(np.abs(moved) > 1e-6) == 2
    assert np.allclose(np.abs(moved[np.abs(moved) > 1e-6]), 0.2, atol=1e-6)
    assert np.array_equal(targets(L.FLARE, 0.2), targets(L.FLARE, 0.0))


@pytest.mark.parametrize(
    "content, expected",
    [
        (None, "does not exist"),
        ("{not json", "not a JSON file"),
        ('["lead", 3]', "JSON object of LandingPlan fields"),
        ('{"leed": 3}', "unknown plan field 'leed'; allowed: climb_rate"),
        ('{"lead": "3"}', "'lead' must be a finite number"),
        ('{"lead": NaN}', "lead is NaN; every number must be finite"),
        ('{"lead": true}', "'lead' must be a finite number"),
        ('{"target": [1, 2, 3]}', "set by the command's options"),
    ],
)
def test_land_command_refuses_bad_plan_files(content, expected, tmp_path, capsys):
    from mjx_bird import cli

    plan = tmp_path / "plan.json"
    if content is not None:
        plan.write_text(content)
    argv = ["land", "--target", "200", "0", "0", "--plan", str(plan)]
    code = cli.main([*argv, "--out", str(tmp_path / "land")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and expected in err[0], err
    assert not (tmp_path / "land").exists()  # refused before anything was built or written


def test_plan_overrides_keeps_plan_fields_as_floats():
    got = landing.plan_overrides({"lead": 3, "yaw_one_wing": 1.0, "theta_flare": 0.5})
    assert got == {"lead": 3.0, "yaw_one_wing": 1.0, "theta_flare": 0.5}
    assert all(type(v) is float for v in got.values())


def test_a_cruise_setting_flies_the_cruise_and_the_orbit_only(bird):
    """``controller(..., cruise=, cruise_frequency=)``: in the cruise (and, with
    ``orbit_in_cruise``, on the orbit) the joint targets are those of the cruise gains and the
    frequency command is the cruise's, target rates scaled by f / f0 (``cosine.frequency``);
    from the straight approach on they are exactly those of the controller without the setting,
    commanding the physics' own frequency. With ``in_cruise`` False the setting flies the orbit
    alone: the cruise is then the plain controller's. Named at the physics' own frequency and
    gains (for the cruise), the setting changes nothing in any phase."""
    from mjx_bird.cosine import guidance as G
    from mjx_bird.cosine import landing as L

    g = G.GuidanceGains()
    rough = g.replace(theta_trim=-0.12, k_psi=0.65, delta_trim=0.5)
    f0 = bird.physics.flap_frequency_hz
    plain = L.controller(g)
    set_ = L.controller(g, cruise=rough, cruise_frequency=2.0, orbit_in_cruise=True)
    # (the orbit otherwise flies the approach's gains, derived from the plan; with
    # orbit_in_cruise it flies the cruise's)
    same = L.controller(g, cruise=g, cruise_frequency=f0)
    state = sim.init(bird, frequency=2.0).replace(theta=jnp.asarray(0.7))
    state = state.replace(data=state.data.replace(qvel=state.data.qvel.at[0].set(7.0)))
    # far ahead and below: no phase moves on by itself
    target = jnp.asarray([500.0, 0.0, -50.0])
    plan = landing.jax_plan(L.LandingPlan(target=target, orbit_radius=25.0))

    def out(ctrl, phase, orbit, cruise_gains=None, state=state):
        gs, ls, p = L.init_state(plan)
        # a wingbeat starts: Delta is latched, within delta_step of the last wingbeat's
        gs = gs.replace(theta_prev=jnp.asarray(6.0), delta=jnp.asarray([0.4, 0.4, 0.0]))
        ls = ls.replace(phase=jnp.asarray(phase), orbit=jnp.asarray(orbit))
        if cruise_gains is not None:  # the same call through a controller of those gains
            return L.controller(cruise_gains)(bird, state, (gs, ls, p))[0]
        return ctrl(bird, state, (gs, ls, p))[0]

    scale = 2.0 / f0
    for phase, orbit in ((L.CRUISE, 0.0), (L.APPROACH, 1.0)):
        q, qd, f = out(set_, phase, orbit)
        q_r, qd_r = out(None, phase, orbit, rough) if phase == L.CRUISE else (None, None)
        assert float(f) == 2.0
        if phase == L.CRUISE:
            assert np.array_equal(np.asarray(q), np.asarray(q_r))
            assert np.allclose(np.asarray(qd), np.asarray(qd_r) * scale, rtol=1e-6, atol=1e-7)
        assert not np.allclose(np.asarray(q), np.asarray(out(plain, phase, orbit)[0]))
    for phase in (L.APPROACH, L.FLARE, L.GROUND):
        q, qd, f = out(set_, phase, 0.0)
        q_p, qd_p = out(plain, phase, 0.0)
        assert float(f) == f0
        assert np.array_equal(np.asarray(q), np.asarray(q_p))
        assert np.allclose(np.asarray(qd), np.asarray(qd_p) * scale, rtol=1e-6, atol=1e-7)
    orbit_only = L.controller(
        g, cruise=rough, cruise_frequency=2.0, orbit_in_cruise=True, in_cruise=False
    )
    q, qd, f = out(orbit_only, L.CRUISE, 0.0)
    q_p, qd_p = out(plain, L.CRUISE, 0.0)
    assert float(f) == f0
    assert np.array_equal(np.asarray(q), np.asarray(q_p))
    assert np.allclose(np.asarray(qd), np.asarray(qd_p) * scale, rtol=1e-6, atol=1e-7)
    for a, b in zip(out(orbit_only, L.APPROACH, 1.0), out(set_, L.APPROACH, 1.0)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    at_f0 = state.replace(freq=jnp.asarray(f0, state.freq.dtype))
    for phase, orbit in ((L.CRUISE, 0.0), (L.APPROACH, 1.0), (L.FLARE, 0.0)):
        q, qd, f = out(same, phase, orbit, state=at_f0)
        q_p, qd_p = out(plain, phase, orbit, state=at_f0)
        assert float(f) == f0
        assert np.array_equal(np.asarray(q), np.asarray(q_p))
        assert np.array_equal(np.asarray(qd), np.asarray(qd_p))


def test_a_landing_flies_the_preset_of_its_aerodynamic_model():
    """``mjx-bird land --aero M`` builds the preset's vehicle on M: on the paper's model the
    physics the landing has always flown (contact, MJX's pipeline, 1.5 Hz), on the unsteady
    model the frequency of its own preset; the perch bar passes through."""
    from mjx_bird import presets

    assert landing.landing_physics() == mjcf.Physics(contact=True, dynamics="mjx", perch=None)
    u = landing.landing_physics("unsteady", perch=None)
    assert u.aero == "unsteady" and u.contact and u.dynamics == "mjx"
    assert u.flap_frequency_hz == presets.flight("seagull_vehicle", "unsteady").flap_frequency_hz
    assert u.flap_frequency_hz != landing.landing_physics().flap_frequency_hz
    bar = landing.perch_geometry((200.0, 0.0, 1.0))
    assert landing.landing_physics("paper", bar).perch == bar
    # and it flies the preset's gains on that model unless given: the defaults on the paper's
    from types import SimpleNamespace

    from mjx_bird.cosine.guidance import GuidanceGains

    def vehicle(physics):
        return SimpleNamespace(morph=SimpleNamespace(name="seagull_vehicle"), physics=physics)

    assert landing.preset_gains(vehicle(landing.landing_physics())) == GuidanceGains()
    assert landing.preset_gains(vehicle(u)) == presets.gains("seagull_vehicle", "unsteady")
    assert presets.gain_fields("seagull_vehicle") == {}
    assert GuidanceGains().replace(**presets.gain_fields("seagull_vehicle", "unsteady")) == (
        presets.gains("seagull_vehicle", "unsteady")
    )
