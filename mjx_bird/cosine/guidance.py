"""Guidance law: from (reference, mass-centre state, body attitude) to the cosine generator's inputs.

It acts only through the joint targets q_d of the 15 joints (Delta of Eqs. 2-3 per wing, and
offsets of sweep, twist and tail joints); no force or torque is applied to the body.

Structure (cascaded loops, all gains in ``GuidanceGains``):

- energy:   Delta = Delta_trim + k_v (V_ref - V) + k_z (z_ref - z) + k_vz (vz_ref - vz)
            + k_ffz vz_ref, latched at the start of each wingbeat (Delta changes from wingbeat to
            wingbeat, as in the paper) and faded in with airspeed during the take-off dive (below
            ``v_flap`` the wings glide).
- pitch:    theta_ref = theta_trim + k_zt (z_ref - z) + k_vzt (vz_ref - vz) + k_zi int(z_ref - z)
            + k_ffg atan(vz_ref / V) + k_vt (V - V_ref) (a climb's feed-forward k_ffz, k_ffg and a
            glider's speed hold, nose down when slow: 0 by default)
            (clipped to +/- theta_max), minus k_vp max(v_protect - V, 0) (speed protection,
            0 by default), low-passed with tau_theta;
            tail bend = k_tb (theta_ref - theta) - k_q q;   arm sweep offset = k_sw (theta_ref - theta).
- heading:  phi_ref = k_psi wrap(psi - psi_ref) + k_ff phi_path (bank toward the reference heading,
            plus a feed-forward of the path's coordinated-turn bank
            phi_path = -atan(V_air V_ground kappa / g), clipped; with k_vff, the change of
            that bank from v_bank to the airspeed, opt-in); in a bank the pitch
            reference rises by k_bank (1/cos(phi) - 1) to make up the lift lost;
- roll:     u = k_phi (phi_ref - phi) - k_p p;  right-wing twist offset +u, left -u (pronating a
            wing unloads it; measured 0.74 N m of roll per degree of differential twist at 7 m/s);
- yaw:      Delta_r = Delta - dy, Delta_l = Delta + dy with dy = k_beta beta + k_yr r (beta the
            sideslip; with ``yaw_one_wing`` both raised by max(|dy| - Delta, 0), so that near
            Delta = 0 one wing flaps and the other glides): flapping one wing harder yaws away
            from it (differential thrust; flat-plate
            wings and tail give almost no weathercock stability, and the tail twist is weak:
            0.06 N m per 10 deg), tail twist = k_tt u + k_r r (0 by default).
- vertical air (opt-in, k_wd, k_wz != 0; moving air only): the sensed vertical air velocity
            w_z takes k_wd w_z off Delta (and, rising, off its floor) and k_wz atan(w_z / V) off
            the pitch reference, so that the vehicle sinks through rising air instead of being
            carried up (docs/results/robustness: they roughly halve the mean error in a 2 m/s
            updraft and bring more crashes in turbulence, hence off by default).
- frequency (opt-in, k_f != 0): once a wingbeat, f takes up the energy demand that Delta's clip
            leaves unmet, rate-limited, within [f_min, f_max] (``frequency_command``).

- gait:     with a ``GaitSwitch`` the vortex-ring gait below a speed reference v_on, the
            continuous gait above v_off > v_on; a change starts at a wingbeat boundary and blends
            q_d over that one wingbeat (``gaits.blended_targets``), with the slow gait's own pitch
            trim and floor of Delta blended alike. Without one (the default) the continuous gait.

Gains were set by hand on the default vehicle (``scripts`` in docs/design.md), and can be tuned
by gradients (``mjx_bird.grad``); other presets fly with their own (``presets.gains``). Pure
functions; the controller state is a pytree.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import gaits
from mjx_bird.cosine.frequency import constant_frequency, rate_scale, with_frequency
from mjx_bird.cosine.gains import (  # noqa: F401  (the gains are read as ``guidance.*``)
    DEG,
    GUST_PITCH_MAX,
    GuidanceGains,
    batched_gains,
    traced_fields,
)
from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.physics import pytree
from mjx_bird.physics.airfield import velocity as air_velocity
from mjx_bird.physics.frames import euler_rpy, wrap_angle
from mjx_bird.runtime.executables import identity


@pytree.dataclass
class Reference:
    """What the guidance tracks: altitude z (m), heading psi (rad), climb rate vz (m/s)."""

    z: jax.Array
    psi: jax.Array
    vz: jax.Array = 0.0
    kappa: jax.Array = 0.0  # horizontal curvature of the path ahead, 1/m (left turn +)
    v: jax.Array | None = None  # speed reference, m/s (None: the gains' v_ref)


@pytree.dataclass
class GuidanceState:
    delta: jax.Array  # (3,) Delta latched for the current wingbeat [right, left, tail]
    theta_prev: jax.Array  # wingbeat angle of the previous step, rad
    theta_ref: jax.Array  # filtered pitch reference, rad
    z_int: jax.Array  # integral of the altitude error while flapping, m s
    params: CosineParams  # the last command (for logging)
    wind: jax.Array  # (3,) m/s, the filtered air velocity sensed at the mass centre
    demand: jax.Array = 0.0  # the energy loop's Delta before its clip (and fade), this step


def init_guidance(delta0: float = 0.0) -> GuidanceState:
    p = CosineParams.make(delta0)
    return GuidanceState(
        delta=p.delta,
        theta_prev=jnp.asarray(0.0, jnp.float32),
        theta_ref=jnp.asarray(0.0, jnp.float32),
        z_int=jnp.asarray(0.0, jnp.float32),
        params=p,
        wind=jnp.zeros(3),
        demand=jnp.asarray(0.0, jnp.float32),
    )


def body_state(bird, state):
    """Mass centre (m), trunk velocity (m/s), attitude (rad) and body rates (rad/s).

    The mass centre is the one computed in the previous step's kinematics (one step, 1.85 ms, of
    sensor delay); velocities and attitude come from the free joint's qpos/qvel.
    """
    d = state.data
    com = d.subtree_com[bird.trunk_id]
    vel = d.qvel[0:3]
    rpy = euler_rpy(d.qpos[3:7])
    rates = d.qvel[3:6]  # local frame: p (roll, x), q (about y: nose-down +), r (yaw, z)
    return com, vel, rpy, rates


def command(bird, state, gstate: GuidanceState, ref: Reference, g: GuidanceGains, air=None):
    """One guidance update: returns the cosine params for this step and the new guidance state.

    In moving air (``air``, an ``airfield.Air``; or a nonzero ``Physics.wind``) the vehicle senses the
    air velocity at its mass centre now (an air-data probe; low-passed with ``tau_wind``), never
    the air ahead: the energy loop then holds the airspeed, the yaw loop aligns the body with the
    air-relative velocity, and the heading loop steers the ground course (the body crabs into a
    crosswind by the difference between ground and air course). In still air every one of these
    equals its ground-relative form exactly.
    """
    com, vel, rpy, rates = body_state(bird, state)
    phi, theta, psi = rpy[0], rpy[1], rpy[2]
    p_rate, q_nose_up, r_rate = rates[0], -rates[1], rates[2]
    wind, vel_air, moving = _sensed_air(bird, state, gstate, g, com, vel, air)
    course = jnp.arctan2(vel_air[1], vel_air[0])  # air course (the ground course in still air)
    # ground course - air course: the crab angle the heading loop must hold
    crab = wrap_angle(jnp.arctan2(vel[1], vel[0]) - course) if moving else 0.0
    speed = jnp.linalg.norm(vel_air[:2])
    vz = vel[2]
    dz = ref.z - com[2]
    v_ref = g.v_ref if ref.v is None else ref.v
    demand, fade, d_sym = _energy(g, ref, speed, vz, dz, v_ref, wind, moving)
    u_roll = _roll(bird, g, ref, vel, speed, psi, crab, phi, p_rate, fade)
    delta = _wing_deltas(g, gstate, state, d_sym, psi, course, r_rate, fade)
    theta_ref, z_int = _pitch(bird, g, gstate, ref, dz, vz, speed, v_ref, phi, wind, moving, fade)
    e_theta = theta_ref - theta
    params = CosineParams(delta=delta, offset=_offsets(g, e_theta, q_nose_up, u_roll, r_rate))
    return params, GuidanceState(
        delta=delta,
        theta_prev=state.theta,
        theta_ref=theta_ref,
        z_int=z_int,
        params=params,
        wind=wind,
        demand=demand * fade,
    )


def _sensed_air(bird, state, gstate: GuidanceState, g: GuidanceGains, com, vel, air):
    """(the air the probe senses, low-passed; the air-relative velocity; whether the air moves:
    ``air`` given or a nonzero ``Physics.wind``, known at trace time)."""
    wind = gstate.wind
    vel_air = vel
    moving = air is not None or any(bird.physics.wind)
    if moving:
        w_now = jnp.asarray(bird.physics.wind, vel.dtype)
        if air is not None:
            w_now = w_now + air_velocity(air, state.data.time, com).astype(vel.dtype)
        wind = wind + (w_now - wind) * (bird.dt / g.tau_wind)
        vel_air = vel - wind
    return wind, vel_air, moving


def _energy(g: GuidanceGains, ref: Reference, speed, vz, dz, v_ref, wind, moving: bool):
    """The energy loop: (Delta demand, the fade of the loops below flight speed, the symmetric
    Delta clipped to its floor and ceiling and faded)."""
    demand = g.delta_trim + g.k_v * (v_ref - speed) + g.k_z * dz + g.k_vz * (ref.vz - vz)
    demand = demand + g.k_ffz * ref.vz
    fade = jax.nn.sigmoid((speed - g.v_flap) / (0.25 * g.v_flap_width))
    floor = jnp.maximum(g.delta_min + g.k_dmin * jnp.minimum(ref.vz, 0.0), g.delta_min_descent)
    if moving:
        demand = demand - g.k_wd * wind[2]
        floor = jnp.maximum(floor - g.k_wd * jnp.maximum(wind[2], 0.0), 0.0)
    d_sym = jnp.clip(demand, jnp.minimum(floor, g.delta_min), g.delta_max) * fade
    return demand, fade, d_sym


def _roll(bird, g: GuidanceGains, ref: Reference, vel, speed, psi, crab, phi, p_rate, fade):
    """Heading -> bank -> roll: the roll command (the arm twists' differential)."""
    # Coordinated-turn bank of the path's curvature (right-down +): the ground track turns at
    # V_ground kappa, the body at g tan(phi) / V_air.
    speed_ground = jnp.linalg.norm(vel[:2])
    phi_path = -jnp.arctan(speed * speed_ground * ref.kappa / bird.physics.gravity)
    phi_ref = g.k_psi * wrap_angle(psi + crab - ref.psi) + g.k_ff * phi_path
    # In wind the ground speed differs from the airspeed, and so does the bank the same ground
    # turn needs; the loops were set in still air (V_ground = V_air), so the difference is fed
    # forward (exactly 0 in still air).
    phi_still = -jnp.arctan(speed * speed * ref.kappa / bird.physics.gravity)
    phi_ref = phi_ref + g.k_wff * (phi_path - phi_still)
    phi_set = -jnp.arctan(g.v_bank * g.v_bank * ref.kappa / bird.physics.gravity)
    phi_ref = phi_ref + g.k_vff * (phi_still - phi_set)
    phi_ref = jnp.clip(phi_ref, -g.phi_max, g.phi_max)
    # Below flight speed the surfaces are stalled and roll control reverses: off until then.
    return (g.k_phi * (phi_ref - phi) - g.k_p * p_rate) * fade


def _wing_deltas(g: GuidanceGains, gstate: GuidanceState, state, d_sym, psi, course, r_rate, fade):
    """The (3,) Delta latched per wingbeat: the symmetric one rate-limited, the yaw loop's
    differential (and with ``yaw_one_wing`` its lift) on top."""
    new_beat = state.theta < gstate.theta_prev
    d_prev = 0.5 * (gstate.delta[0] + gstate.delta[1])
    d_sym = jnp.clip(d_sym, d_prev - g.delta_step, d_prev + g.delta_step)
    # Yaw: more flapping on one wing yaws away from it (differential thrust); aligns the body
    # with its air-relative velocity and damps yaw rate. Sideslip beta = heading - air course.
    beta = wrap_angle(psi - course) * fade
    d_yaw = jnp.clip(g.k_beta * beta + g.k_yr * r_rate, -0.15, 0.15) * fade
    lift = g.yaw_one_wing * jnp.maximum(jnp.abs(d_yaw) - d_sym, 0.0)
    delta_new = jnp.stack([d_sym - d_yaw + lift, d_sym + d_yaw + lift, 0.0])
    return jnp.where(new_beat, delta_new, gstate.delta)


def _pitch(bird, g, gstate: GuidanceState, ref, dz, vz, speed, v_ref, phi, wind, moving, fade):
    """The pitch loop (continuous): (the filtered pitch reference, the altitude integral)."""
    z_int = jnp.clip(gstate.z_int + fade * dz * bird.dt, -g.zi_max, g.zi_max)
    theta_ref = g.theta_trim + g.k_zt * dz + g.k_vzt * (ref.vz - vz) + g.k_zi * z_int
    theta_ref = theta_ref + g.k_ffg * jnp.arctan(ref.vz / jnp.maximum(speed, 1.0))
    theta_ref = theta_ref + g.k_vt * (speed - v_ref)
    theta_ref = theta_ref + g.k_bank * (1.0 / jnp.maximum(jnp.cos(phi), 0.5) - 1.0)
    theta_ref = jnp.clip(theta_ref, -g.theta_max, g.theta_max)
    theta_ref = theta_ref - g.k_vp * jnp.maximum(g.v_protect - speed, 0.0)
    if moving:
        gust = g.k_wz * jnp.arctan(wind[2] / jnp.maximum(speed, 1.0))
        theta_ref = theta_ref - jnp.clip(gust, -GUST_PITCH_MAX, GUST_PITCH_MAX)
    theta_ref = fade * theta_ref + (1.0 - fade) * g.theta_dive
    theta_ref = gstate.theta_ref + (theta_ref - gstate.theta_ref) * (bird.dt / g.tau_theta)
    return theta_ref, z_int


def _offsets(g: GuidanceGains, e_theta, q_nose_up, u_roll, r_rate):
    """The (15,) joint offsets: arm sweep and tail bend on the pitch error, arm twists and tail
    twist on the roll command, the trims."""
    tail_bend = g.k_tb * e_theta - g.k_q * q_nose_up
    sweep = g.k_sw * e_theta
    tail_twist = g.k_tt * u_roll + g.k_r * r_rate
    offset = jnp.zeros(15)
    offset = offset.at[1].set(sweep).at[7].set(sweep)  # arm sweep, both wings
    offset = offset.at[2].set(g.twist_trim + u_roll).at[8].set(g.twist_trim - u_roll)
    return offset.at[12].set(tail_bend).at[13].set(tail_twist).at[14].set(g.spread_trim)


#: k_f of ``mjx-bird fly --vary-frequency`` (Hz per wingbeat per unit of unmet Delta demand).
FREQUENCY_LAW_GAIN = 1.0


def varies_frequency(g: GuidanceGains) -> bool:
    """Whether concrete gains command the wingbeat frequency (k_f nonzero). Decided at trace
    time: traced gains (a population's, a gradient's) fly the law only when the controller is
    asked to (``controller(..., vary_frequency=True)``); otherwise the controller is today's."""
    if isinstance(g.k_f, jax.core.Tracer):
        return False
    return bool(np.any(np.asarray(g.k_f) != 0.0))


def frequency_command(bird, state, gstate: GuidanceState, g: GuidanceGains):
    """The wingbeat frequency (Hz) wanted for the next wingbeat: the frequency takes up the
    energy demand the amplitude cannot meet,

        f' = clip(f + clip(k_f (D - clip(D, delta_min, delta_max)), -f_step, f_step), f_min, f_max)

    with f the current wingbeat's (``State.freq``) and D the energy loop's demand this step
    (``GuidanceState.demand``); ``sim.wingbeat_advance`` takes the command of the step that
    ends the wingbeat, so f changes once a wingbeat, by at most f_step, and only while Delta is
    held at a clip (Delta at its floor: slower; at its ceiling: faster). k_f = 0: f unchanged.
    """
    d = gstate.demand
    df = jnp.clip(g.k_f * (d - jnp.clip(d, g.delta_min, g.delta_max)), -g.f_step, g.f_step)
    f = jnp.clip(state.freq + df, g.f_min, g.f_max)
    return jnp.where(g.k_f == 0.0, state.freq, f).astype(state.freq.dtype)


@pytree.dataclass
class GaitSwitch:
    """Two gaits (``gaits.Gait``) and the speed references (m/s) that pick between them: the
    second (``slow``, the vortex-ring gait) when v_ref < v_on, the first (``cruise``) again when
    v_ref > v_off (hysteresis: v_off > v_on). ``gains``: the guidance gains the slow gait flies
    with where they differ from the cruise gait's (name -> value), blended with the gaits."""

    cruise: object
    slow: object
    v_on: float = 5.5
    v_off: float = 5.8
    gains: dict = pytree.field(default_factory=dict)
    #: The switch's name where its two gaits are the named ones of the vehicle (``vortex_ring``:
    #: ``vortex_ring_switch``), which names it to the compile caches; None: unnamed.
    name: str | None = pytree.field(pytree_node=False, default=None)

    def cache_identity(self):
        """``executables.identity``: the named gaits, the speeds and the slow gait's gains (the
        gaits' arrays follow from the vehicle and the name)."""
        if self.name is None:
            return None
        return identity(("GaitSwitch", self.name, self.v_on, self.v_off, self.gains))


@pytree.dataclass
class GaitState:
    """Weight of the slow gait at the start (w0) and end (w1) of the current wingbeat."""

    w0: jax.Array
    w1: jax.Array


def vortex_ring_switch(bird) -> GaitSwitch:
    """The continuous gait in cruise, the vortex-ring gait below ``gaits.SWITCH_V_ON`` (with its
    own gains, ``gaits.VORTEX_RING_GAINS``)."""
    return GaitSwitch(
        gaits.continuous(bird),
        gaits.vortex_ring(bird),
        v_on=gaits.SWITCH_V_ON,
        v_off=gaits.SWITCH_V_OFF,
        gains=dict(gaits.VORTEX_RING_GAINS),
        name="vortex_ring",
    )


def init_gait(w: float = 0.0) -> GaitState:
    """Gait state holding weight ``w`` (0: the cruise gait, 1: the slow gait)."""
    return GaitState(jnp.asarray(w, jnp.float32), jnp.asarray(w, jnp.float32))


def gait_update(state, gstate: GuidanceState, gait: GaitState, v_ref, sw: GaitSwitch):
    """At a wingbeat boundary the blend restarts from where it ended, toward the gait v_ref picks
    (with hysteresis); within a wingbeat it is held."""
    new_beat = state.theta < gstate.theta_prev
    slow = jnp.where(gait.w1 >= 0.5, v_ref <= sw.v_off, v_ref < sw.v_on).astype(jnp.float32)
    return GaitState(
        w0=jnp.where(new_beat, gait.w1, gait.w0), w1=jnp.where(new_beat, slow, gait.w1)
    )


def init_controller(switch: GaitSwitch | None = None, gait: float = 0.0, rstate=None):
    """Initial state of ``controller``: (guidance, reference[, gait]) with reference state
    ``rstate`` (default a scalar 0.0) and, with a gait switch, the gait weight ``gait``."""
    r = jnp.zeros(()) if rstate is None else rstate
    return (init_guidance(), r) if switch is None else (init_guidance(), r, init_gait(gait))


@dataclasses.dataclass(frozen=True)
class GuidanceController:
    """A ``sim.rollout`` controller over the state (guidance state, reference state).

    ``ref_fn(bird, state, rstate) -> (Reference, rstate)`` supplies the reference (a constant hold,
    or a path follower with its own progress state). With a ``GaitSwitch`` the state has a third
    member, the ``GaitState``, and q_d blends the two gaits (``gaits.blended_targets``; the
    range-preserving Eq. 5). Gains that vary the frequency (``vary_frequency``; None:
    ``varies_frequency(gains)``) also command it (``frequency_command``) and scale the target
    rates by f / f0 (``cosine.frequency``).

    Frozen: with a named reference and concrete gains it is its own name to the compile caches
    (``executables.identity``).
    """

    ref_fn: object
    gains: GuidanceGains
    eq5: str = "range"
    switch: GaitSwitch | None = None
    vary_frequency: bool | None = None

    senses_air = True  # sim.rollout hands it the air (what its probe measures)

    def __call__(self, bird, state, cstate, air=None):
        gains, switch, eq5 = self.gains, self.switch, self.eq5
        law = varies_frequency(gains) if self.vary_frequency is None else bool(self.vary_frequency)
        if switch is None:
            gstate, rstate = cstate
        else:
            gstate, rstate, gait = cstate
        ref, rstate = self.ref_fn(bird, state, rstate)
        if switch is None:
            g = gains
            params, gstate = command(bird, state, gstate, ref, g, air)
            q_d, qd_dot = cosine_targets(bird, state.theta, params, eq5, g.twist_gain)
            new = (gstate, rstate)
        else:
            v_ref = gains.v_ref if ref.v is None else ref.v
            gait = gait_update(state, gstate, gait, v_ref, switch)
            w, _ = gaits.blend_weight(state.theta, gait.w0, gait.w1)
            g = gains.replace(
                **{
                    k: getattr(gains, k) + w * (v - getattr(gains, k))
                    for k, v in switch.gains.items()
                }
            )
            params, gstate = command(bird, state, gstate, ref, g, air)
            q_d, qd_dot = gaits.blended_targets(
                bird,
                state.theta,
                switch.cruise,
                switch.slow,
                gait.w0,
                gait.w1,
                params.delta,
                params.offset,
                gains.twist_gain,
            )
            new = (gstate, rstate, gait)
        if law:
            f_cmd = frequency_command(bird, state, gstate, g)
            return (q_d, qd_dot * rate_scale(bird, state), f_cmd), new
        return (q_d, qd_dot), new


def controller(
    ref_fn,
    gains: GuidanceGains,
    eq5: str = "range",
    switch: GaitSwitch | None = None,
    vary_frequency=None,
) -> GuidanceController:
    """The guidance's ``sim.rollout`` controller (``GuidanceController``) of these settings."""
    return GuidanceController(ref_fn, gains, eq5, switch, vary_frequency)


@dataclasses.dataclass(frozen=True)
class SlowdownReference:
    """Reference of the slow-down: altitude z (m) and heading psi held; the speed reference v0
    (m/s) until t0 (s), then linear to v1 over ramp_s (s), then held."""

    z: float
    t0: float
    ramp_s: float
    v0: float
    v1: float
    psi: float = 0.0

    def __call__(self, bird, state, rstate):
        a = jnp.clip((state.data.time - self.t0) / self.ramp_s, 0.0, 1.0)
        ref = Reference(
            z=jnp.asarray(self.z, jnp.float32),
            psi=jnp.asarray(self.psi, jnp.float32),
            vz=jnp.asarray(0.0, jnp.float32),
            v=(self.v0 + a * (self.v1 - self.v0)).astype(jnp.float32),
        )
        return ref, rstate


def slowdown_reference(z: float, t0: float, ramp_s: float, v0: float, v1: float, psi: float = 0.0):
    """``SlowdownReference`` (a ``controller``'s ``ref_fn``)."""
    return SlowdownReference(z, t0, ramp_s, v0, v1, psi)


@dataclasses.dataclass(frozen=True)
class HoldReference:
    """Reference of the free flight: constant altitude z (m) and heading psi (rad)."""

    z: float
    psi: float = 0.0

    def __call__(self, bird, state, rstate):
        ref = Reference(
            z=jnp.asarray(self.z, jnp.float32),
            psi=jnp.asarray(self.psi, jnp.float32),
            vz=jnp.asarray(0.0, jnp.float32),
        )
        return ref, rstate


def hold_reference(z: float, psi: float = 0.0):
    """``HoldReference`` (a ``controller``'s ``ref_fn``)."""
    return HoldReference(z, psi)


def frequency_controller(bird, ctrl, gains: GuidanceGains, frequency: float | None):
    """The guidance controller ``ctrl`` flown from the wingbeat frequency ``frequency`` (Hz):
    held there (``cosine.frequency``) unless the gains vary it (``guidance.varies_frequency``).
    Returns (controller, frequency), the frequency None where it is the physics' own and the
    gains keep it (today's controller, unchanged)."""
    if frequency is not None and float(frequency) == bird.physics.flap_frequency_hz:
        frequency = None
    if frequency is not None and not varies_frequency(gains):
        ctrl = with_frequency(ctrl, constant_frequency(frequency))
    return ctrl, frequency
