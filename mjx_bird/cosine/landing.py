"""Landing guidance: cruise, a glide slope onto a target, a flare, touchdown.

It drives the guidance law of ``guidance.command`` (and so acts only through the joint targets)
with a reference and gains that change with the phase of the landing:

- cruise:   the heading toward the target and the altitude ``cruise_z``, reached from the
            release height ``release_z`` at ``climb_rate`` from ``climb_after`` s on (after the
            take-off dive), with the take-off and cruise gains;
- approach: from ``approach_distance`` (horizontal, m) before the target, ``level_run`` m at
            the cruise altitude (default 0), then a straight glide slope down to the target's
            height ``lead`` m short of it (the flare floats the vehicle forward), with the
            approach's own speed reference and energy, pitch and heading gains; with
            ``floor_height`` > 0 the slope levels off that high above the target and the
            vehicle flies level, slowing, until the flare; with ``orbit_radius`` > 0 it first
            circles down (a circle tangent to the course, the altitude reference sinking at
            ``orbit_sink`` to ``orbit_exit``) and flies the straight approach from there, from
            that height, once headed for the target;
- flare:    latched once the mass centre is ``flare_height`` above the target (with a floor,
            ``flare_to_go`` m before it, horizontally): Delta held at
            ``delta_flare`` (0: the wings glide), the pitch reference ``theta_flare`` plus
            ``k_zt_flare`` per m below ``hold_height`` (the nose comes up as the speed decays and
            the vehicle sinks: the flat-plate surfaces at high incidence, lift and drag), sweep and
            tail doing the pitching as in cruise; both wings raised by ``dihedral_ground``;
- ground:   below ``ground_height`` above the target the wings stop flapping (Delta 0), raised
            by ``dihedral_ground`` + ``dihedral_touch``.

All plan values are traced (a ``LandingPlan`` pytree in the controller state), so one compiled
flight serves every target and plan. The defaults were found by batched random search (32 flights
at a time from one simulated cruise state 100 m before a ground target, six rounds, each narrowed
around the previous best; scored on touchdown error, speeds, roll and wing contact).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.frequency import rate_scale
from mjx_bird.cosine.generator import cosine_targets
from mjx_bird.physics import pytree

DEG = math.pi / 180.0


@pytree.dataclass
class LandingPlan:
    """Where and how to land (SI: m, m/s, rad). Every field is traced."""

    target: jax.Array  # (3,) m, touchdown point of the mass centre's ground track and its height
    cruise_z: float = 10.0  # m, altitude held before the approach
    release_z: float = 10.0  # m, height of the release (the perch)
    climb_rate: float = 0.5  # m/s, rate of the cruise reference from release_z to cruise_z
    climb_after: float = 4.0  # s, when that ramp starts (after the take-off dive)
    approach_distance: float = 100.0  # m, horizontal distance to the target where descent starts
    lead: float = 5.082  # m, the glide slope ends this far short of the target
    flare_height: float = 2.76  # m above the target where the flare starts
    ground_height: float = 0.25  # m above the target: the wings stop flapping below it
    v_approach: float = 6.152  # m/s, speed reference on the glide slope
    theta_approach: float = 0.01457  # rad, pitch trim on the glide slope
    k_zt_approach: float = 0.0699  # rad of pitch reference per m of glide-path error
    k_z_approach: float = 0.04158  # Delta per m of glide-path error
    k_v_approach: float = 0.1987  # Delta per m/s of speed deficit on the glide slope
    delta_min_approach: float = 0.0  # smallest Delta on the glide slope (0: the wings may glide)
    level_run: float = 0.0  # m, the approach holds the cruise altitude this far before descending
    heading_approach: float = 1.0  # the heading gain k_psi in the approach, a fraction of cruise's
    k_vt_approach: float = 0.0  # rad of pitch reference per m/s over v_approach, added to k_vt
    floor_height: float = 0.0  # m above the target: > 0, the glide slope levels off there ...
    flare_to_go: float = 0.0  # m: ... and the flare starts this far before the target
    theta_flare: float = 0.5542  # rad, pitch reference in the flare
    tau_flare: float = 0.268  # s, filter on the pitch reference in the flare
    delta_flare: float = 0.0  # Delta in the flare
    hold_height: float = 0.5158  # m above the target the flare's pitch loop holds (the hold-off)
    k_zt_flare: float = 1.36  # rad of pitch reference per m below the hold-off height
    dihedral_ground: float = 0.5442  # rad, both wings raised by this in the flare and on the ground
    # rad, added to ``dihedral_ground`` once on the ground (below ``ground_height``; 0, the
    # default: the flare's): wings raised for the flare are lowered for the rest (raised, the
    # vehicle at rest on its trunk and tail rolls onto its side)
    dihedral_touch: float = 0.0
    roll_flare: float = -0.2977  # the roll loop's gains in the flare, as a fraction of cruise's
    # approach and flare: 1 yaws by flapping one wing where Delta is below the yaw asymmetry
    # (``GuidanceGains.yaw_one_wing``; 0, the default: both wings flap in antiphase there)
    yaw_one_wing: float = 0.0
    # An orbit (``orbit_radius`` > 0; 0, the default: none): the approach first descends on a
    # circle of that radius, tangent to the course where the approach begins, the altitude
    # reference sinking at ``orbit_sink`` from the cruise altitude to ``orbit_exit`` above the
    # target; the vehicle leaves the circle once it is that low and headed for the target
    # (``orbit_done``), and flies the straight approach from there, its top at
    # ``orbit_exit`` instead of the cruise altitude (energy the 100 m cannot take out of a glide
    # this efficient is flown off on the circle).
    orbit_radius: float = 0.0
    orbit_side: float = 1.0  # +1: the circle to the left of the course (a left turn), -1 right
    orbit_sink: float = 0.5  # m/s
    orbit_exit: float = 3.0  # m above the target
    orbit_lookahead: float = 15.0  # m along the circle: the heading reference aims there


@pytree.dataclass
class LandingState:
    phase: jax.Array  # 0 cruise, 1 approach, 2 flare, 3 ground (never goes back)
    psi_ref: jax.Array  # rad, heading toward the target (held in the last metres)
    start: jax.Array  # (2,) m, where the approach began (the glide slope's course starts there)
    # the orbit: 1 while on the circle, its centre (2,) m, and the time it began (s)
    orbit: jax.Array = 0.0
    centre: jax.Array = (0.0, 0.0)
    t0: jax.Array = 0.0


CRUISE, APPROACH, FLARE, GROUND = 0, 1, 2, 3
#: m: the orbit ends only with the mass centre at most this far above its exit height
ORBIT_MARGIN = 0.5
#: rad: ... and with the target at most this far off the direction of flight
ORBIT_AIM = 25.0 * DEG


def _phase_gains(
    g: G.GuidanceGains,
    plan: LandingPlan,
    phase,
    cruise: G.GuidanceGains | None = None,
    setting=None,
) -> G.GuidanceGains:
    """The guidance gains of each phase: ``cruise`` (None: ``g``) where ``setting`` holds
    (None: in the cruise phase), elsewhere ``g`` in the cruise and those the plan derives from
    ``g`` in the approach, the flare and on the ground."""
    approach = dataclasses.replace(
        g,
        v_ref=plan.v_approach,
        theta_trim=plan.theta_approach,
        k_zt=plan.k_zt_approach,
        k_z=plan.k_z_approach,
        k_v=plan.k_v_approach,
        delta_min=plan.delta_min_approach,
        k_psi=g.k_psi * plan.heading_approach,
        k_vt=g.k_vt + plan.k_vt_approach,  # a glider's speed hold: nose up when fast
        yaw_one_wing=plan.yaw_one_wing,
    )
    hold = dict(
        delta_min=plan.delta_flare,
        delta_max=plan.delta_flare,
        delta_trim=plan.delta_flare,
        delta_step=1.0,
        theta_trim=plan.theta_flare,
        theta_dive=plan.theta_flare,
        theta_max=jnp.maximum(plan.theta_flare, g.theta_max),
        tau_theta=plan.tau_flare,
        k_zt=plan.k_zt_flare,
        k_vzt=0.0,
        k_zi=0.0,
        v_flap=0.5,
        v_flap_width=0.5,
        # at the flare's incidence differential twist loses (or reverses) its roll authority
        k_phi=g.k_phi * plan.roll_flare,
        k_p=g.k_p * plan.roll_flare,
        yaw_one_wing=plan.yaw_one_wing,
    )
    flare = dataclasses.replace(g, **hold)
    ground = dataclasses.replace(flare, delta_min=0.0, delta_max=0.0, delta_trim=0.0)

    setting = phase == CRUISE if setting is None else setting

    def pick(c, *vals):
        by_phase = jnp.select(
            [phase == CRUISE, phase == APPROACH, phase == FLARE], vals[:3], vals[3]
        )
        return jnp.where(setting, c, by_phase)

    return jax.tree.map(pick, g if cruise is None else cruise, g, approach, flare, ground)


def to_go(plan: LandingPlan, lstate: LandingState, com) -> jax.Array:
    """Horizontal distance (m) still to fly to the target along the approach course (from where
    the approach began to the target; negative past the target)."""
    course = plan.target[:2] - lstate.start
    u = course / jnp.maximum(jnp.linalg.norm(course), 1e-6)
    return jnp.dot(plan.target[:2] - com[:2], u)


def cruise_altitude(plan: LandingPlan, t):
    """(z_ref, vz_ref) of the cruise phase at time t: from ``release_z`` toward ``cruise_z`` at
    ``climb_rate`` from ``climb_after`` on (equal heights: release_z and 0 throughout)."""
    tau = jnp.maximum(t - plan.climb_after, 0.0)
    gap = plan.cruise_z - plan.release_z
    dz = jnp.clip(gap, -plan.climb_rate * tau, plan.climb_rate * tau)
    moving = (jnp.abs(dz) < jnp.abs(gap)) & (tau > 0.0)
    return plan.release_z + dz, jnp.where(moving, jnp.sign(gap) * plan.climb_rate, 0.0)


def reference(plan: LandingPlan, lstate: LandingState, com, phase, t=0.0):
    """Altitude, climb-rate and heading reference of the phase at time t.

    The glide slope is the straight line from the cruise altitude ``approach_distance`` before
    the target down to the target's height ``lead`` m before it (continued below it: the flare,
    not the line, ends the descent)."""
    dxy = plan.target[:2] - com[:2]
    r = jnp.linalg.norm(dxy)
    psi = jnp.where(r > 8.0, jnp.arctan2(dxy[1], dxy[0]), lstate.psi_ref)
    run = jnp.maximum(plan.approach_distance - plan.lead - plan.level_run, 1.0)
    top = jnp.where(plan.orbit_radius > 0.0, plan.target[2] + plan.orbit_exit, plan.cruise_z)
    slope = (top - plan.target[2]) / run
    s = to_go(plan, lstate, com)
    z_glide = plan.target[2] + slope * jnp.minimum(s - plan.lead, run)
    z_glide = jnp.maximum(z_glide, plan.target[2] - 1.0)
    # A floor (``floor_height`` > 0): the slope levels off there and the vehicle flies level,
    # at the approach's speed, until the flare (started by distance, ``flare_to_go``).
    floor = plan.target[2] + plan.floor_height
    on_floor = (plan.floor_height > 0.0) & (z_glide <= floor)
    z_glide = jnp.where(on_floor, floor, z_glide)
    # The level part of the approach (``level_run`` > 0): the cruise altitude at the approach's
    # speed and gains, where the vehicle slows before it descends.
    level = (plan.level_run > 0.0) & (s - plan.lead > run)
    z_cruise, vz_cruise = cruise_altitude(plan, t)
    z_ref = jnp.where(phase == CRUISE, z_cruise, z_glide)
    z_ref = jnp.where(phase >= FLARE, plan.target[2] + plan.hold_height, z_ref)
    vz_ref = jnp.where((phase == APPROACH) & ~level & ~on_floor, -slope * plan.v_approach, 0.0)
    vz_ref = jnp.where(phase == CRUISE, vz_cruise, vz_ref)
    # on the orbit: the heading toward a point ``orbit_lookahead`` ahead on the circle, the
    # altitude sinking at ``orbit_sink`` down to the exit height
    circling = (phase == APPROACH) & (lstate.orbit > 0.0)
    z_orbit, vz_orbit, psi_orbit = orbit_reference(plan, lstate, com, t)
    z_ref = jnp.where(circling, z_orbit, z_ref)
    vz_ref = jnp.where(circling, vz_orbit, vz_ref)
    psi = jnp.where(circling, psi_orbit, psi)
    return G.Reference(z=z_ref, psi=psi, vz=vz_ref), psi, r


def _orbit_z(plan: LandingPlan, lstate: LandingState, t):
    """(z_ref, z_exit) on the orbit at time t: sinking from the cruise altitude, held at exit."""
    z_exit = plan.target[2] + plan.orbit_exit
    return jnp.maximum(plan.cruise_z - plan.orbit_sink * (t - lstate.t0), z_exit), z_exit


def orbit_reference(plan: LandingPlan, lstate: LandingState, com, t):
    """(z_ref, vz_ref, psi_ref) on the orbit at time t."""
    z, z_exit = _orbit_z(plan, lstate, t)
    vz = jnp.where(z > z_exit, -plan.orbit_sink, 0.0)
    centre = jnp.asarray(lstate.centre)
    rel = com[:2] - centre
    ahead = jnp.arctan2(rel[1], rel[0]) + plan.orbit_side * jnp.clip(
        plan.orbit_lookahead / jnp.maximum(plan.orbit_radius, 1.0), 0.05, 1.5
    )
    aim = centre + plan.orbit_radius * jnp.stack([jnp.cos(ahead), jnp.sin(ahead)])
    d = aim - com[:2]
    return z, vz, jnp.arctan2(d[1], d[0])


def orbit_begin(plan: LandingPlan, com, t):
    """(orbit, centre, t0) of an approach begun at ``com``: the circle's centre
    ``orbit_radius`` to the ``orbit_side`` of the course to the target."""
    course = plan.target[:2] - com[:2]
    u = course / jnp.maximum(jnp.linalg.norm(course), 1e-6)
    left = jnp.stack([-u[1], u[0]])
    centre = com[:2] + plan.orbit_side * plan.orbit_radius * left
    return jnp.where(plan.orbit_radius > 0.0, 1.0, 0.0), centre, jnp.asarray(t, jnp.float32)


def orbit_done(plan: LandingPlan, lstate: LandingState, com, velocity, t) -> jax.Array:
    """Whether the vehicle leaves the circle now: the reference is down at the exit height, the
    mass centre within ``ORBIT_MARGIN`` above it, and the target lies within ``ORBIT_AIM`` of
    the horizontal velocity's direction (else it flies another turn)."""
    z, z_exit = _orbit_z(plan, lstate, t)
    down = (z <= z_exit) & (com[2] <= z_exit + ORBIT_MARGIN)
    d = plan.target[:2] - com[:2]
    v = velocity[:2]
    cos = jnp.dot(d, v) / jnp.maximum(jnp.linalg.norm(d) * jnp.linalg.norm(v), 1e-6)
    return (lstate.orbit > 0.0) & down & (cos >= math.cos(ORBIT_AIM))


@dataclasses.dataclass(frozen=True)
class LandingController:
    """A ``sim.rollout`` controller over (guidance state, landing state, plan); in moving air
    it is handed the ``airfield.Air`` its probe reads (``guidance.command``).

    ``cruise`` (None: ``gains``) are the cruise phase's gains and ``cruise_frequency`` (Hz; None:
    the physics' own) its wingbeat frequency: a cruise at another setting (the rough-air one,
    ``presets.rough_air``) before an approach at the physics' frequency and ``gains``. With a
    cruise frequency the controller commands the frequency (``sim.step``'s ``freq_cmd``): that
    one in the cruise, the physics' own from the approach on, each from the next wingbeat.

    Frozen: with concrete gains it is its own name to the compile caches
    (``executables.identity``)."""

    gains: G.GuidanceGains
    eq5: str = "range"
    cruise: G.GuidanceGains | None = None
    cruise_frequency: float | None = None
    orbit_in_cruise: bool = False
    in_cruise: bool = True

    senses_air = True  # sim.rollout hands it the air (what its probe reads)

    def __call__(self, bird, state, cstate, air=None):
        gains, eq5, cruise = self.gains, self.eq5, self.cruise
        cruise_frequency = self.cruise_frequency
        orbit_in_cruise, in_cruise = self.orbit_in_cruise, self.in_cruise
        gstate, lstate, plan = cstate
        com = state.data.subtree_com[bird.trunk_id]
        h = com[2] - plan.target[2]
        r = jnp.linalg.norm(plan.target[:2] - com[:2])
        phase = lstate.phase
        t = state.data.time
        begin = (phase == CRUISE) & (r <= plan.approach_distance)
        orbit, centre, t0 = orbit_begin(plan, com, t)
        lstate = lstate.replace(
            start=jnp.where(begin, com[:2], lstate.start),
            orbit=jnp.where(begin, orbit, lstate.orbit),
            centre=jnp.where(begin, centre, jnp.asarray(lstate.centre)),
            t0=jnp.where(begin, t0, lstate.t0),
        )
        phase = jnp.where(begin, APPROACH, phase)
        # the orbit ends once down at its exit height and headed for the target; the straight
        # approach's course starts there
        _, velocity, _, _ = G.body_state(bird, state)
        done = orbit_done(plan, lstate, com, velocity, t)
        lstate = lstate.replace(
            start=jnp.where(done, com[:2], lstate.start),
            orbit=jnp.where(done, 0.0, lstate.orbit),
        )
        flare = jnp.where(
            plan.floor_height > 0.0,
            to_go(plan, lstate, com) <= plan.flare_to_go,
            h <= plan.flare_height,
        )
        phase = jnp.where((phase == APPROACH) & flare & (lstate.orbit == 0.0), FLARE, phase)
        phase = jnp.where((phase == FLARE) & (h <= plan.ground_height), GROUND, phase)
        ref, psi, _ = reference(plan, lstate, com, phase, state.data.time)
        circling = (phase == APPROACH) & (lstate.orbit > 0.0) & orbit_in_cruise
        setting = circling | ((phase == CRUISE) & in_cruise)
        g = _phase_gains(gains, plan, phase, cruise, setting)
        params, gstate = G.command(bird, state, gstate, ref, g, air)
        # Delta is latched per wingbeat: a phase change cuts it at once where the phase asks 0.
        cut = (phase >= FLARE) & (g.delta_max == 0.0)
        params = params.replace(delta=jnp.where(cut, 0.0, params.delta))
        raise_ = jnp.where(phase >= FLARE, plan.dihedral_ground, 0.0)
        raise_ = raise_ + jnp.where(phase == GROUND, plan.dihedral_touch, 0.0)
        params = params.replace(offset=params.offset.at[0].add(raise_).at[6].add(raise_))
        gstate = gstate.replace(delta=params.delta, params=params)
        lstate = lstate.replace(phase=phase.astype(jnp.int32), psi_ref=psi)
        q_d, qd_dot = cosine_targets(bird, state.theta, params, eq5, g.twist_gain)
        new = (gstate, lstate, plan)
        if cruise_frequency is None:
            return (q_d, qd_dot), new
        f0 = bird.physics.flap_frequency_hz
        f_cmd = jnp.where(setting, cruise_frequency, f0).astype(state.freq.dtype)
        return (q_d, qd_dot * rate_scale(bird, state), f_cmd), new


def controller(
    gains: G.GuidanceGains,
    eq5: str = "range",
    cruise: G.GuidanceGains | None = None,
    cruise_frequency: float | None = None,
    orbit_in_cruise: bool = False,
    in_cruise: bool = True,
) -> LandingController:
    """The landing's ``sim.rollout`` controller (``LandingController``) of these settings."""
    return LandingController(gains, eq5, cruise, cruise_frequency, orbit_in_cruise, in_cruise)


def init_state(plan: LandingPlan):
    """Controller state at release from the perch (cruise phase)."""
    lstate = LandingState(
        phase=jnp.asarray(CRUISE, jnp.int32),
        psi_ref=jnp.asarray(0.0, jnp.float32),
        start=jnp.zeros(2),
        orbit=jnp.asarray(0.0, jnp.float32),
        centre=jnp.zeros(2),
        t0=jnp.asarray(0.0, jnp.float32),
    )
    return (G.init_guidance(), lstate, plan)
