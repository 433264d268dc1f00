"""Predictive guidance: the cascaded guidance, adjusted every wingbeat by a search over a batch of
simulated futures (the batched MJX population is the model).

At every wingbeat boundary (from ``PlannerConfig.after_s`` on) the planner takes the vehicle's
state as it is (its own state, the guidance's filters, the path follower's progress), proposes
``population`` adjustments u of the cascaded guidance's outputs for the next wingbeat,

    u = (Delta, Delta asymmetry, differential arm twist, tail bend, arm sweep)

(added to what the cascade commands, held over the wingbeat; ``adjust``), flies each as a
simulated future of ``horizon_beats`` wingbeats, ranks the futures by ``future_cost`` (squared
distance to the path, airspeed below ``v_min``, the size of u; a future that crashes ranks
last), refines the proposal with evosax's CMA-ES for ``generations`` rounds, and hands the best
u seen (or 0, the cascade itself, if no future beat it) to the next wingbeat.

What the planner knows is what the vehicle could: its state, the path, and the air its probe
measures now (the guidance's filtered air velocity at the mass centre), which its futures hold
as a steady wind; never the gust or turbulence ahead (only ``track``'s ``oracle``, a
diagnostic that is never a guidance, flies its futures in the air ahead). The flight itself is
an ordinary flight of the physics core under the adjusted guidance (its record replays in C
MuJoCo); no force or state comes from the planner.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.cosine.generator import CosineParams, cosine_targets
from mjx_bird.physics import sim
from mjx_bird.physics.airfield import Air, Turbulence, turbulence_modes, turbulence_velocity
from mjx_bird.runtime import interrupts
from mjx_bird.runtime.executables import cached_jit, compiled

#: The adjustments, in the order of u.
ADJUSTMENTS = ("delta", "delta_asymmetry", "twist", "tail_bend", "sweep")


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Settings of the predictive guidance (SI; angles in rad)."""

    horizon_beats: int = 2  # wingbeats of each simulated future
    population: int = 16  # futures per generation
    generations: int = 2  # CMA-ES rounds per wingbeat
    # scale of each adjustment (CMA-ES searches u / scale from a unit step) and its bound
    scale: tuple = (0.05, 0.03, 0.05, 0.1, 0.05)
    bound: tuple = (0.2, 0.1, 0.15, 0.3, 0.15)
    v_min: float = 7.0  # m/s: airspeed below it is penalised
    w_speed: float = 1.0  # m^2 per (m/s)^2 of airspeed below v_min
    w_u: float = 0.05  # m^2 per unit (u / scale)^2
    w_rates: float = 0.0  # m^2 per (rad/s)^2 of the trunk's mean squared angular rate
    # In turbulence: each proposal flown in this many sampled fields of the turbulence's own
    # statistics (intensities and scales; fresh fields every wingbeat, never the real one),
    # its cost the mean; 0: the futures fly in the sensed air held steady
    air_samples: int = 0
    sample_shells: int = 32  # wavenumber shells of a sampled field (the real one: its spec's)
    # True: each sampled field is shifted by a constant so that at the mass centre now it reads
    # what the air probe reads (``condition_on_probe``); False: the field is added to the probe's
    # reading, so that the futures meet the turbulence twice over where they start
    condition_samples: bool = False
    stride: int = 18  # steps between the samples of a future's cost
    after_s: float = 4.0  # s: the take-off is flown by the cascade alone
    seed: int = 0

    def validate(self) -> "PlannerConfig":
        for name in ("horizon_beats", "population", "generations", "stride", "sample_shells"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or v < 1:
                raise ValueError(f"planner {name} must be an integer >= 1, got {v!r}")
        if len(self.scale) != len(ADJUSTMENTS) or len(self.bound) != len(ADJUSTMENTS):
            raise ValueError(f"planner scale and bound need {len(ADJUSTMENTS)} values")
        a = self.air_samples
        if isinstance(a, bool) or int(a) != a or a < 0:
            raise ValueError(f"planner air_samples must be an integer >= 0, got {a!r}")
        if self.population < 2:
            raise ValueError(f"planner population must be >= 2, got {self.population}")
        return self


def adjust(params: CosineParams, u: jax.Array) -> CosineParams:
    """The cascade's command with the adjustment u (5,) added (u = 0: the command exactly)."""
    dd = jnp.stack([u[0] - u[1], u[0] + u[1], 0.0])
    delta = params.delta + dd
    off = params.offset.at[1].add(u[4]).at[7].add(u[4])  # arm sweep, both wings
    off = off.at[2].add(u[2]).at[8].add(-u[2]).at[12].add(u[3])  # twist (roll), tail bend
    return CosineParams(delta=delta.astype(params.delta.dtype), offset=off)


def controller(ref_fn, gains: G.GuidanceGains, eq5: str = "range"):
    """``guidance.controller`` with an adjustment of its outputs: state (guidance, reference,
    u_now, u_next); u_next takes over from u_now at the next wingbeat boundary (so that Delta
    changes only there, as the cascade's does)."""

    def ctrl(bird, state, cstate, air=None):
        gstate, rstate, u_now, u_next = cstate
        u_now = jnp.where(state.theta < gstate.theta_prev, u_next, u_now)
        ref, rstate = ref_fn(bird, state, rstate)
        params, gstate = G.command(bird, state, gstate, ref, gains, air)
        q_d, qd_dot = cosine_targets(
            bird, state.theta, adjust(params, u_now), eq5, gains.twist_gain
        )
        return (q_d, qd_dot), (gstate, rstate, u_now, u_next)

    ctrl.senses_air = True
    return ctrl


def init_state(rstate=None):
    """Initial controller state: the cascade's, no adjustment."""
    r = jnp.asarray(0, jnp.int32) if rstate is None else rstate
    z = jnp.zeros(len(ADJUSTMENTS), jnp.float32)
    return (G.init_guidance(), r, z, z)


def extended(points: np.ndarray, length: float = 1000.0) -> np.ndarray:
    """The path as the follower flies it: its first segment extended back and its last one on
    by ``length`` m (the follower aims along them before the first and past the last point)."""
    p = np.asarray(points, np.float32)
    u0 = (p[1] - p[0]) / np.linalg.norm(p[1] - p[0])
    u1 = (p[-1] - p[-2]) / np.linalg.norm(p[-1] - p[-2])
    return np.concatenate([(p[0] - length * u0)[None], p, (p[-1] + length * u1)[None]])


def _distance_sq(p, points):
    a, b = points[:-1], points[1:]
    ab = b - a
    t = jnp.clip(jnp.sum((p - a) * ab, -1) / jnp.sum(ab * ab, -1), 0.0, 1.0)
    return jnp.min(jnp.sum(jnp.square(p - (a + t[:, None] * ab)), -1))


def beat_steps(bird, frequency: float | None = None) -> int:
    """Physics steps of one wingbeat at ``frequency`` (Hz; None: the physics' own)."""
    n = 360 * bird.physics.steps_per_degree
    f = bird.physics.flap_frequency_hz if frequency is None else float(frequency)
    return int(round(n * bird.physics.flap_frequency_hz / f))


def future_cost(
    bird, state, cstate, u, points, air: Air, wind, cfg: PlannerConfig, ctrl, n_beat=None
):
    """Cost of one simulated future: the adjustment u from the next wingbeat boundary on, for
    ``horizon_beats`` wingbeats of ``n_beat`` steps (None: ``beat_steps`` at the physics' own
    frequency), in the air ``air`` (the airspeed taken against the steady wind ``wind`` (3,)):
    mean squared distance of the mass centre to the path ``points`` (``extended``) + w_speed x
    mean squared airspeed deficit below v_min + w_u x |u / scale|^2 + w_rates x the trunk's mean
    squared angular rate; 1e6 if the future fails (crash, divergence)."""
    n = (beat_steps(bird) if n_beat is None else n_beat) * cfg.horizon_beats
    g, r, u_now, _ = cstate
    s, _, rec = sim.rollout(bird, state, ctrl, (g, r, u_now, u), n, air=air)
    com = rec["com"][:: cfg.stride]
    d2 = jax.vmap(_distance_sq, in_axes=(0, None))(com, points)
    v_air = jnp.linalg.norm(rec["qvel"][:: cfg.stride, :2] - wind[:2], axis=-1)
    slow = jnp.square(jnp.maximum(cfg.v_min - v_air, 0.0))
    reg = jnp.sum(jnp.square(u / jnp.asarray(cfg.scale, jnp.float32)))
    rates = jnp.mean(jnp.sum(jnp.square(rec["qvel"][:: cfg.stride, 3:6]), -1))
    cost = jnp.mean(d2) + cfg.w_speed * jnp.mean(slow) + cfg.w_u * reg + cfg.w_rates * rates
    return jnp.where((s.fail == sim.OK) & jnp.isfinite(cost), cost, 1e6)


def condition_on_probe(field: Turbulence, at: jax.Array) -> Turbulence:
    """``field`` with one more mode per component, of wavevector 0 (a constant): minus the
    field's own velocity at ``at`` (3,) (a point of the air mass). Flown over the steady wind
    the probe reads, the field then reads exactly that at ``at``, and departs from it with the
    turbulence's own statistics with distance from there."""
    f = turbulence_velocity(field, at)  # (3,)
    return Turbulence(
        wavevector=jnp.concatenate([field.wavevector, jnp.zeros((3, 1, 3))], axis=1),
        amplitude=jnp.concatenate([field.amplitude, -f[:, None]], axis=1),
        phase=jnp.concatenate([field.phase, jnp.zeros((3, 1))], axis=1),
    )


def _sampled_fields(bird, state, key, cfg: PlannerConfig, turbulence, wind):
    """(the ``cfg.air_samples`` turbulence fields the futures sample, or None; the key left):
    drawn from the turbulence's statistics (sigma, scale), conditioned on the probe's reading
    with ``cfg.condition_samples``."""
    if turbulence is None or cfg.air_samples == 0:
        return None, key
    k_air, key = jax.random.split(key)
    sigma, length = (jnp.asarray(x, jnp.float32) for x in turbulence)
    fields = jax.vmap(lambda k: turbulence_modes(k, sigma, length, cfg.sample_shells))(
        jax.random.split(k_air, cfg.air_samples)
    )
    if cfg.condition_samples:
        # the futures' fields are carried by the sensed wind: now, the mass centre is at
        # com - wind t in the air mass
        at = sim.mass_centre(bird, state.data) - wind * state.data.time
        fields = jax.vmap(lambda f: condition_on_probe(f, at))(fields)
    return fields, key


def plan(
    bird,
    state,
    cstate,
    points,
    key,
    cfg: PlannerConfig,
    ctrl,
    turbulence=None,
    n_beat=None,
    futures_air: Air | None = None,
):
    """The adjustment for the next wingbeat: (u (5,), its cost, the cost of u = 0).

    ``n_beat``: physics steps per wingbeat of the flight (``beat_steps``; None: at the physics'
    own frequency). ``turbulence``: None, or (sigma (3,), scale (3,)) of the flight's turbulence, whose
    statistics (not its field) the futures then sample (``PlannerConfig.air_samples``).
    ``futures_air``: None, or the ``Air`` every future flies instead (``track``'s ``oracle``).

    Generation 0 holds u = 0 (the cascade) among its futures; the best u of all futures flown
    is returned, so the plan is never worse than the cascade on the planner's own model."""
    from evosax.algorithms import CMA_ES

    dim = len(ADJUSTMENTS)
    scale = jnp.asarray(cfg.scale, jnp.float32)
    bound = jnp.asarray(cfg.bound, jnp.float32)
    wind = cstate[0].wind.astype(jnp.float32)  # what the vehicle's air probe measures now
    algo = CMA_ES(cfg.population, jnp.zeros(dim))
    params = algo.default_params.replace(std_init=jnp.asarray(1.0, jnp.float32))
    k0, key = jax.random.split(key)
    es = algo.init(k0, jnp.zeros(dim), params)

    fields, key = _sampled_fields(bird, state, key, cfg, turbulence, wind)

    def cost(z):
        u = jnp.clip(z * scale, -bound, bound)
        if fields is None:
            a = Air(steady=wind) if futures_air is None else futures_air
            f = future_cost(bird, state, cstate, u, points, a, wind, cfg, ctrl, n_beat)
        else:
            # the same sampled fields for every proposal (common random numbers)
            f = jnp.mean(
                jax.vmap(
                    lambda t: future_cost(
                        bird,
                        state,
                        cstate,
                        u,
                        points,
                        Air(steady=wind, turbulence=t),
                        wind,
                        cfg,
                        ctrl,
                        n_beat,
                    )
                )(fields)
            )
        return f, u

    def generation(carry, k):
        es, best_f, best_u, f0, first = carry
        k1, k2 = jax.random.split(k)
        z, es = algo.ask(k1, es, params)
        z = jnp.where(first, z.at[0].set(0.0), z)
        f, u = jax.vmap(cost)(z)
        es, _ = algo.tell(k2, z, f, es, params)
        i = jnp.argmin(f)
        better = f[i] < best_f
        f0 = jnp.where(first, f[0], f0)
        best_u = jnp.where(better, u[i], best_u)
        return (es, jnp.minimum(best_f, f[i]), best_u, f0, jnp.asarray(False)), None

    init = (es, jnp.asarray(jnp.inf), jnp.zeros(dim), jnp.asarray(jnp.inf), jnp.asarray(True))
    keys = jax.random.split(key, cfg.generations)
    (_, best_f, best_u, f0, _), _ = jax.lax.scan(generation, init, keys)
    return best_u, best_f, f0


def track(
    bird,
    points: np.ndarray,
    seconds: float,
    cfg: PlannerConfig = PlannerConfig(),
    gains: G.GuidanceGains | None = None,
    fgains: FollowerGains | None = None,
    air=None,
    progress: bool = False,
    check: bool = True,
    frequency: float | None = None,
    oracle: bool = False,
):
    """Fly the path from the perch with the predictive guidance for ``seconds`` rounded up to
    whole wingbeats, in still air or in the ``wind.AirSpec`` ``air``, at the wingbeat frequency
    ``frequency`` (Hz, held; None: the physics' own; the planner plans once per wingbeat of it,
    as ``guidance.frequency_controller``); returns (records, plan
    log): records like ``tracking.track``'s (NumPy, one row per step) and the log {time, u
    (beats, 5), cost, cost_cascade, wall_s, fail, fail_time}. A failed flight raises
    ``sim.SimulationCrashed`` with the records up to a crash, ``sim.SimulationDiverged`` on a
    numerical fault (``check``; else it ends at the failure and the log says so);
    ``oracle`` (a diagnostic, never a guidance: no vehicle knows the air ahead): the futures fly
    the flight's own air, gusts and turbulence ahead included, so the flight measures what the
    adjustments could do with a perfect forecast. Ctrl-C raises ``sim.SimulationInterrupted``
    with the records of the whole wingbeats flown."""
    cfg = cfg.validate()
    gains = gains or G.GuidanceGains()
    if G.varies_frequency(gains):
        raise ValueError(
            "the predictive guidance plans at a held wingbeat frequency: gains that vary it "
            "(k_f != 0) are not supported"
        )
    fgains = fgains or FollowerGains()
    pts = np.asarray(points, np.float32)
    ctrl = controller(path_follower(pts, fgains), gains)
    ctrl, frequency = G.frequency_controller(bird, ctrl, gains, frequency)
    n_beat = beat_steps(bird, frequency)
    true_air = None if air is None else air.air()
    if oracle and (true_air is None or cfg.air_samples):
        raise ValueError("the oracle planner needs an air and air_samples 0")
    turb = None
    if cfg.air_samples and air is not None and air.turbulence is not None:
        turb = tuple(np.asarray(x, np.float32) for x in air.turbulence.parameters())
    key = ("planner", id(bird.mx), bird.physics, pts.tobytes(), gains, fgains, cfg, frequency)
    fly, planner = _programs(key, ctrl, cfg, pts, n_beat, true_air is None, turb is None, oracle)
    state, cstate = sim.init(bird, frequency=frequency), init_state()
    n_beats = int(math.ceil(seconds / (n_beat * bird.dt)))
    futures_air = true_air if oracle else None
    t0 = time.perf_counter()
    state, out, log = _fly_planned(
        bird,
        fly,
        planner,
        state,
        cstate,
        n_beats,
        n_beat,
        cfg,
        turb,
        true_air,
        futures_air,
        progress,
        t0,
    )
    records = sim.concat_records(out)
    log = {k: np.asarray(v) for k, v in log.items()}
    log["wall_s"] = time.perf_counter() - t0
    log["fail"] = int(state.fail)
    log["fail_time"] = float(state.fail_time)
    if check:
        sim.check_flight(state, records, "planned flight")
    return records, log


def _programs(key, ctrl, cfg: PlannerConfig, pts, n_beat: int, still: bool, calm: bool, oracle):
    """(fly, plan) of ``track``, jitted once per ``key``: a wingbeat of the flight
    (``sim.rollout``, in still air or not) and the plan of the next one (``plan``, with
    sampled turbulence or not, for the oracle or not)."""
    cost_path = extended(pts)

    def make_fly():
        def fly(bird, state, cstate, air):
            return sim.rollout(bird, state, ctrl, cstate, n_beat, air=air)

        return fly

    def make_plan():
        def run(bird, state, cstate, k, turb, futures_air):
            return plan(
                bird, state, cstate, jnp.asarray(cost_path), k, cfg, ctrl, turb, n_beat, futures_air
            )

        return run

    fly = cached_jit(key + ("fly", still), make_fly)
    planner = cached_jit(key + ("plan", calm, oracle), make_plan)
    return fly, planner


def _fly_planned(
    bird,
    fly,
    planner,
    state,
    cstate,
    n_beats,
    n_beat,
    cfg,
    turb,
    true_air,
    futures_air,
    progress,
    t0,
):
    """``track``'s wingbeats, each planned from ``cfg.after_s`` on: (final state, records per
    wingbeat, plan log); stops at a failure. Ctrl-C raises ``sim.SimulationInterrupted`` with
    the whole wingbeats flown."""
    rng = jax.random.PRNGKey(cfg.seed)
    out, log = [], {"time": [], "u": [], "cost": [], "cost_cascade": []}
    try:
        for k in range(n_beats):
            t = float(state.data.time)
            if t >= cfg.after_s:
                args = (bird, state, cstate, jax.random.fold_in(rng, k), turb, futures_air)
                # compiled (in a thread an interrupt does not wait for) on the first wingbeat
                # planned; waited on in steps (interrupts.wait)
                u, f, f0 = interrupts.wait(compiled(planner, {}, *args)[0](*args))
                new_cstate = (*cstate[:3], u)
            else:
                u, f, f0, new_cstate = None, None, None, cstate
            args = (bird, state, new_cstate, true_air)
            new_state, new_cstate, rec = interrupts.wait(compiled(fly, {}, *args)[0](*args))
            rec = jax.tree.map(np.asarray, rec)
            # a wingbeat counts once it is whole on the host (as sim.simulate's chunks)
            out.append(rec)
            state, cstate = new_state, new_cstate
            if u is not None:
                log["time"].append(t)
                log["u"].append(np.asarray(u))
                log["cost"].append(float(f))
                log["cost_cascade"].append(float(f0))
            if progress and k % 15 == 0:
                wall = time.perf_counter() - t0
                print(f"planner: {t:6.1f} s simulated, {wall:6.1f} s wall", file=sys.stderr)
            if int(state.fail) != sim.OK:
                break
    except KeyboardInterrupt:
        done = len(out) * n_beat * bird.dt
        records = sim.concat_records(out) if out else None
        raise sim.SimulationInterrupted(
            f"planned flight interrupted after {done:.2f} of {n_beats * n_beat * bird.dt:.2f} s",
            records,
            state,
            cstate,
        ) from None
    return state, out, log
