"""An evolved flight policy: a small MLP that corrects the cascade (``guidance``) through the
cosine generator, flown like any other ``sim.rollout`` controller.

Design: a bounded residual on the cascade. Every step the cascade computes its cosine
parameters (Delta per wing, the 15 joint offsets) as it always does; the policy adds

    Delta_r += s_0 a_0,  Delta_l += s_1 a_1,       (amplitude of each wing)
    sweep_r, sweep_l += s_2 a_2,                   (arm sweep, both wings: pitch)
    twist_r += s_3 a_3, twist_l -= s_3 a_3,        (differential arm twist: roll)
    tail bend += s_4 a_4, tail twist += s_5 a_5,

with a = tanh(MLP(observation)) in [-1, 1] and the bounds s = ``ACTION_SCALES``, all faded in
with airspeed as the cascade's own loops are (zero in the take-off dive). The MLP is evaluated
at a control rate: a new action every ``control_deg`` of wingbeat angle (30 deg: 12 a wingbeat),
held, and low-passed with ``tau_s`` so that the joint targets never step. A zero output is the
cascade exactly (its parameters plus 0.0), so a policy of zero weights flies the cascade's
flight bit for bit, and training starts from the cascade's tracking rather than from a crash.

Observations: only what the vehicle senses now (``OBS_NAMES``): roll and pitch, the heading
error to the follower's reference, the body rates, the relative air velocity (body frame) at a
nose probe and at each of the 9 surface centres from the air field at the current time and the
current positions (never the air ahead in time), the mass centre's offset and velocity in the
frame of the path segment the follower is on, the path's curvature, the wingbeat phase, the
cascade's Delta and the airspeed error.

Pure JAX; the weights are one flat float32 vector (``PolicySpec.n_params``).
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.frequency import rate_scale
from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.physics import pytree
from mjx_bird.physics.aero.paper import surface_state
from mjx_bird.physics.airfield import velocity as air_velocity
from mjx_bird.physics.frames import wrap_angle
from mjx_bird.runtime.executables import identity

DEG = math.pi / 180.0
#: The residual's bounds: Delta (right, left wing), then rad of arm sweep, differential arm
#: twist, tail bend and tail twist.
ACTION_NAMES = ("delta_right", "delta_left", "sweep", "twist_roll", "tail_bend", "tail_twist")
ACTION_SCALES = (0.08, 0.08, 4.0 * DEG, 3.0 * DEG, 6.0 * DEG, 4.0 * DEG)
#: The nose probe: this far ahead of the trunk's origin along its x axis, m.
NOSE_PROBE_M = 0.25
SURFACES = 9
OBS_NAMES = (
    ("roll", "pitch", "heading_error", "p", "q", "r")
    + tuple(f"probe_air_{c}" for c in "xyz")
    + tuple(f"surface{i}_air_{c}" for i in range(SURFACES) for c in "xyz")
    + ("path_lateral", "path_vertical", "path_v_along", "path_v_lateral", "path_v_climb")
    + ("path_curvature", "phase_sin", "phase_cos", "cascade_delta", "airspeed_error")
)
N_OBS = len(OBS_NAMES)
N_ACT = len(ACTION_NAMES)


@dataclasses.dataclass(frozen=True)
class PolicySpec:
    """The policy's architecture: hidden layer widths (tanh), the control rate (deg of wingbeat
    angle between actions) and the action filter's time constant (s)."""

    hidden: tuple = (32, 32)
    control_deg: float = 30.0
    tau_s: float = 0.05

    def layers(self) -> list[tuple[int, int]]:
        sizes = (N_OBS, *self.hidden, N_ACT)
        return list(zip(sizes[:-1], sizes[1:]))

    @property
    def n_params(self) -> int:
        return sum(i * o + o for i, o in self.layers())

    def validate(self) -> PolicySpec:
        h = self.hidden
        if not (isinstance(h, tuple) and 1 <= len(h) <= 4):
            raise ValueError(f"policy hidden layers must be 1 to 4 widths, got {h!r}")
        if not all(isinstance(w, int) and 1 <= w <= 256 for w in h):
            raise ValueError(f"policy hidden widths must be integers in [1, 256], got {h!r}")
        if not (1.0 <= float(self.control_deg) <= 360.0):
            raise ValueError(f"policy control_deg must be in [1, 360], got {self.control_deg!r}")
        if not (0.0 < float(self.tau_s) <= 1.0):
            raise ValueError(f"policy tau_s must be in (0, 1] s, got {self.tau_s!r}")
        return self

    def to_dict(self) -> dict:
        return {
            "hidden": list(self.hidden),
            "control_deg": self.control_deg,
            "tau_s": self.tau_s,
            "observations": list(OBS_NAMES),
            "actions": list(ACTION_NAMES),
            "action_scales": list(ACTION_SCALES),
            "n_params": self.n_params,
        }

    @classmethod
    def from_dict(cls, d: dict) -> PolicySpec:
        """From ``to_dict``'s form; ValueError naming what does not match this version."""
        try:
            spec = cls(tuple(int(w) for w in d["hidden"]), float(d["control_deg"]))
            spec = dataclasses.replace(spec, tau_s=float(d["tau_s"]))
        except (KeyError, TypeError, ValueError) as e:
            raise ValueError(f"policy architecture unreadable ({type(e).__name__}: {e})") from None
        spec.validate()
        for key, mine in (("observations", OBS_NAMES), ("actions", ACTION_NAMES)):
            if tuple(d.get(key, ())) != mine:
                raise ValueError(f"policy {key} are not this version's ({len(mine)} expected)")
        if [float(s) for s in d.get("action_scales", ())] != [float(s) for s in ACTION_SCALES]:
            raise ValueError("policy action_scales are not this version's")
        return spec


def mlp(spec: PolicySpec, weights: jax.Array, obs: jax.Array) -> jax.Array:
    """The actions (N_ACT,) in [-1, 1] of the flat ``weights`` at ``obs`` (N_OBS,)."""
    h, k = obs, 0
    layers = spec.layers()
    for i, o in layers:
        w = weights[k : k + i * o].reshape(i, o)
        b = weights[k + i * o : k + i * o + o]
        k += i * o + o
        h = h @ w + b
        h = jnp.tanh(h)  # the output layer's tanh bounds the action
    return h


@pytree.dataclass
class PolicyState:
    """The held action (N_ACT,), its low-passed value and the control sector it was taken in."""

    hold: jax.Array
    filt: jax.Array
    sector: jax.Array  # int32; -1 before the first action


def init_policy_state() -> PolicyState:
    z = jnp.zeros(N_ACT, jnp.float32)
    return PolicyState(hold=z, filt=z, sector=jnp.asarray(-1, jnp.int32))


def init_controller():
    """The initial state of a ``PolicyController``: (guidance, follower segment, policy)."""
    return (G.init_guidance(), jnp.asarray(0, jnp.int32), init_policy_state())


def _sensed_air(bird, t, points):
    """The air velocity (m/s, world) at ``points`` (..., 3) at time ``t`` (bird.physics.wind +
    ``air``); a closure over the air so that nothing of it but the present is read."""

    def at(air):
        w = jnp.asarray(bird.physics.wind, points.dtype) + jnp.zeros_like(points)
        if air is not None:
            w = w + air_velocity(air, t, points).astype(points.dtype)
        return w

    return at


def observe(bird, state, follower, seg, ref: G.Reference, gstate, gains, air=None):
    """The observation (N_OBS,) of ``state``: see ``OBS_NAMES``; ``seg`` the follower's
    segment, ``ref`` its reference, ``gstate`` the cascade's state after this step's command."""
    d = state.data
    com, vel, rpy, rates = G.body_state(bird, state)
    R = d.xmat[bird.trunk_id]
    origin = d.xpos[bird.trunk_id]
    omega = R @ rates
    probe = origin + R[:, 0] * NOSE_PROBE_M
    probe_vel = vel + jnp.cross(omega, probe - origin)
    pos, _, svel = surface_state(bird, d)
    pts = jnp.concatenate([probe[None], pos], axis=0)
    pvel = jnp.concatenate([probe_vel[None], svel], axis=0)
    rel = _sensed_air(bird, d.time, pts)(air) - pvel
    rel_body = (rel @ R) / 10.0  # R^T v per row
    a, b = follower.P[seg], follower.P[seg + 1]
    tang = b - a
    u = jnp.clip(jnp.dot(com - a, tang) / jnp.maximum(jnp.dot(tang, tang), 1e-6), -10.0, 10.0)
    th = tang[:2] / jnp.maximum(jnp.linalg.norm(tang[:2]), 1e-3)
    lat_dir = jnp.stack([-th[1], th[0]])
    e = com - (a + u * tang)
    v_air = vel - gstate.wind
    speed = jnp.linalg.norm(v_air[:2])
    path = jnp.stack(
        [
            jnp.dot(e[:2], lat_dir) / 5.0,
            e[2] / 2.0,
            (jnp.dot(vel[:2], th) - gains.v_ref) / 3.0,
            jnp.dot(vel[:2], lat_dir) / 3.0,
            (vel[2] - ref.vz) / 2.0,
            ref.kappa * 30.0,
        ]
    )
    head = wrap_angle(rpy[2] - ref.psi)
    top = jnp.stack([rpy[0], rpy[1], head, rates[0] / 3.0, rates[1] / 3.0, rates[2] / 3.0])
    tail = jnp.stack(
        [
            jnp.sin(state.theta),
            jnp.cos(state.theta),
            0.5 * (gstate.delta[0] + gstate.delta[1]) - gains.delta_trim,
            (speed - gains.v_ref) / 3.0,
        ]
    )
    obs = jnp.concatenate([top, rel_body.reshape(-1), path, tail])
    return obs.astype(jnp.float32)


def residual(params: CosineParams, a: jax.Array, fade) -> CosineParams:
    """The cascade's ``params`` corrected by the actions ``a`` (N_ACT,) in [-1, 1], scaled by
    ``ACTION_SCALES`` and the airspeed fade; a = 0 returns the same values."""
    u = a * jnp.asarray(ACTION_SCALES, a.dtype) * fade
    delta = params.delta.at[0].add(u[0]).at[1].add(u[1])
    off = params.offset
    off = off.at[1].add(u[2]).at[7].add(u[2])
    off = off.at[2].add(u[3]).at[8].add(-u[3])
    off = off.at[12].add(u[4]).at[13].add(u[5])
    return CosineParams(delta=delta, offset=off)


def _act(bird, spec: PolicySpec, weights, obs, theta, pstate: PolicyState) -> PolicyState:
    """A new held action at each control sector of the wingbeat, low-passed."""
    sector = jnp.floor(theta / (spec.control_deg * DEG)).astype(jnp.int32)
    new = sector != pstate.sector
    hold = jnp.where(new, mlp(spec, weights, obs), pstate.hold)
    filt = pstate.filt + (hold - pstate.filt) * (bird.dt / spec.tau_s)
    return PolicyState(hold=hold, filt=filt, sector=sector)


@dataclasses.dataclass(frozen=True, eq=False)
class PolicyController:
    """A ``sim.rollout`` controller: the cascade (``follower`` reference, ``gains``, ``eq5``; at
    the wingbeat frequency ``frequency`` Hz held, None: the physics' own) with the policy of
    ``spec`` and flat ``weights`` as a residual on it. State: ``init_controller()``.

    Concrete (NumPy) weights and follower name it to the compile caches
    (``executables.identity``); traced ones (a population in training) leave it unnamed."""

    follower: object
    gains: G.GuidanceGains
    spec: PolicySpec
    weights: object
    eq5: str = "range"
    frequency: object = None

    senses_air = True

    def __call__(self, bird, state, cstate, air=None):
        gstate, seg, pstate = cstate
        ref, seg = self.follower(bird, state, seg)
        params, gstate = G.command(bird, state, gstate, ref, self.gains, air)
        obs = observe(bird, state, self.follower, seg, ref, gstate, self.gains, air)
        pstate = _act(bird, self.spec, jnp.asarray(self.weights), obs, state.theta, pstate)
        v_air = state.data.qvel[0:3] - gstate.wind
        speed = jnp.linalg.norm(v_air[:2])
        g = self.gains
        fade = jax.nn.sigmoid((speed - g.v_flap) / (0.25 * g.v_flap_width))
        params = residual(params, pstate.filt, fade)
        gstate = gstate.replace(params=params)
        q_d, qd_dot = cosine_targets(bird, state.theta, params, self.eq5, g.twist_gain)
        new = (gstate, seg, pstate)
        if self.frequency is None:
            return (q_d, qd_dot), new
        f = jnp.asarray(self.frequency, state.freq.dtype)
        return (q_d, qd_dot * rate_scale(bird, state), f), new

    def cache_identity(self):
        w = self.weights
        if not isinstance(w, np.ndarray):
            return None
        parts = (self.follower, self.gains, self.spec, w, self.eq5, self.frequency)
        ids = tuple(identity(x) for x in parts)
        return None if any(x is None for x in ids) else ("PolicyController", ids)

    def __eq__(self, other):
        if self is other:
            return True
        mine = identity(self)
        return mine is not None and isinstance(other, PolicyController) and mine == identity(other)

    def __hash__(self):
        mine = identity(self)
        return id(self) if mine is None else hash(mine)


def zero_weights(spec: PolicySpec) -> np.ndarray:
    """The weights of the zero residual: the cascade's flight."""
    return np.zeros(spec.n_params, np.float32)


def concrete_weights(weights) -> np.ndarray:
    """A read-only float32 copy of ``weights`` (for a policy named to the compile caches)."""
    w = np.array(weights, np.float32).reshape(-1)
    if not np.all(np.isfinite(w)):
        raise ValueError("policy weights must be finite")
    w.flags.writeable = False
    return w
