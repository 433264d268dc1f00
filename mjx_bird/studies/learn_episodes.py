"""The training episodes of the evolved guidance (``studies.learn``): where they start, the paths
and the air they fly, and one batched program that flies a population's members through them
and scores each flight.

- **Start states**: the cascade flown from the perch along ``straight_climb`` in still air, at
  the calm-air setting and at the rough-air setting (``presets.rough_air``), its state and
  guidance state taken at ``START_S`` s and a few steps of wingbeat phase after: the vehicle in
  cruise, past the take-off dive.
- **Paths**: way-points from the vehicle's position and heading, built like the paper's paths
  from legs: straights, turns of 35-90 m radius, S-curves (two opposite turns), each leg
  climbing or descending at up to ``MAX_SLOPE``; a random offset of the vehicle from the first
  point; ``N_POINTS`` points at equal spacing.
- **Air**: still, a steady wind, a 1 - cosine gust in time (vertical or lateral), light or
  moderate Dryden turbulence, drawn by ``AIR_KINDS``; turbulence seeds from ``MIN_TRAIN_SEED``
  on (seeds 0-2 are the evaluation's). Turbulent episodes fly the rough-air setting, the others
  the calm-air one, as ``mjx-bird track --rough-air auto`` does.
- **Score** (lower is better): the mean distance of the mass centre to the path segment the
  follower is on, plus ``W_STOPS`` per degree of the mean joint excursion past its stops, plus
  ``W_POWER`` per watt of mean absolute actuator power, plus ``CRASH_COST`` (and as much again
  times the fraction of the episode lost) if the flight fails.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine import policy as PL
from mjx_bird.cosine.follower import FollowerGains, PathFollower
from mjx_bird.physics import pytree, sim
from mjx_bird.physics.wind import AirSpec, GustSpec, TurbulenceSpec, population
from mjx_bird.runtime.executables import cached_jit

#: s after the release at which the episodes start (the take-off dive is over by ~6 s).
START_S = 10.0
#: Start states per setting: START_S and this many steps apart after it (wingbeat phase).
START_PHASES = 4
PHASE_STEPS = 61
N_POINTS = 40
MAX_SLOPE = 0.05
#: Turbulence seeds of the training start here (0-2 are the evaluation's).
MIN_TRAIN_SEED = 1000
#: Probability of each kind of air in an episode.
AIR_KINDS = {"still": 0.15, "wind": 0.1, "gust": 0.1, "light": 0.4, "moderate": 0.25}
W_STOPS = 0.2
W_POWER = 0.005
CRASH_COST = 10.0


def settings(morphology: str = "seagull_vehicle"):
    """(calm, rough): each (frequency Hz, GuidanceGains, FollowerGains) of the preset."""
    calm_gains = presets.gains(morphology)
    f0 = presets.flight(morphology).flap_frequency_hz
    calm = (f0, calm_gains, FollowerGains())
    rough = presets.rough_air(morphology, calm_gains) or calm
    return calm, rough


def _start_program(bird, points: np.ndarray, n0: int):
    """One program for the start flight: ``n0`` steps of the cascade, then ``START_PHASES - 1``
    times ``PHASE_STEPS`` more, returning the states (and guidance states) after each, stacked
    on a leading axis of ``START_PHASES`` (then the settings' axis)."""

    def make():
        def run(bird, state, cstate, gains, fgains, freq):
            w = PL.zero_weights(PL.PolicySpec())
            follower = PathFollower(jnp.asarray(points, jnp.float32), fgains)
            ctrl = PL.PolicyController(follower, gains, PL.PolicySpec(), w, "range", freq)
            state, cstate = sim.rollout(bird, state, ctrl, cstate, n0, record=False)[:2]

            def phase(carry, _):
                s, c = carry
                s, c = sim.rollout(bird, s, ctrl, c, PHASE_STEPS, record=False)[:2]
                return (s, c), (s, c)

            _, (later, clater) = jax.lax.scan(phase, (state, cstate), None, length=START_PHASES - 1)
            first = jax.tree.map(lambda a: a[None], (state, cstate))
            return jax.tree.map(lambda a, b: jnp.concatenate([a, b]), first, (later, clater))

        return jax.vmap(run, in_axes=(None, 0, 0, 0, 0, 0), out_axes=1)

    key = (
        "learn.start",
        id(bird.mx),
        bird.physics,
        points.tobytes(),
        n0,
        START_PHASES,
        PHASE_STEPS,
    )
    return cached_jit(key, make)


_STARTS: dict = {}


def start_states(bird, morphology: str = "seagull_vehicle"):
    """The start states: (state, controller state), each with a leading axis of
    2 x START_PHASES (the calm-air setting's first), flown by the zero policy (the cascade);
    made once per model and preset in a process."""
    key = (id(bird.mx), bird.physics, morphology, START_S, START_PHASES, PHASE_STEPS)
    if key not in _STARTS:
        _STARTS[key] = _start_states(bird, morphology)
    return _STARTS[key]


def _start_states(bird, morphology: str):
    calm, rough = settings(morphology)
    pts = paths.builtin_path("straight_climb", bird.morph.perch_height).astype(np.float32)
    gains = G.batched_gains(G.GuidanceGains, [fields_of(calm[1]), fields_of(rough[1])])
    fgains = G.batched_gains(FollowerGains, [fields_of(calm[2]), fields_of(rough[2])])
    freq = jnp.asarray([calm[0], rough[0]], jnp.float32)
    state = pytree.broadcast(sim.init(bird), 2)
    state = state.replace(freq=freq, freq_cmd=freq)
    cstate = pytree.broadcast(PL.init_controller(), 2)
    n0 = int(round(START_S / bird.dt))
    states, cstates = _start_program(bird, pts, n0)(bird, state, cstate, gains, fgains, freq)
    # (phase, setting) -> setting-major (the calm phases, then the rough ones)
    flat = lambda a: jnp.swapaxes(a, 0, 1).reshape((a.shape[0] * a.shape[1],) + a.shape[2:])  # noqa: E731
    states, cstates = jax.tree.map(flat, states), jax.tree.map(flat, cstates)
    sim.check(states, "the cascade's start flight (calm-air setting first, then rough)")
    return states, cstates


def fields_of(obj) -> dict:
    """A dataclass's fields as a dict (a row of ``guidance.batched_gains``)."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}


def random_path(rng: np.random.Generator, start, heading: float, length: float) -> np.ndarray:
    """``N_POINTS`` way-points (m) over ``length`` m from near ``start`` (3,) along
    ``heading`` (rad): legs of straights, turns and S-curves, each climbing or descending."""
    lat = rng.uniform(-1.5, 1.5)
    c, s = math.cos(heading), math.sin(heading)
    p = np.asarray(start, float) + np.array([3.0 * c - lat * s, 3.0 * s + lat * c, 0.0])
    p[2] += rng.uniform(-0.5, 0.5)
    pts, psi, done, step = [p.copy()], heading, 0.0, 0.5
    while done < length:
        kind = rng.choice(["straight", "turn", "s_curve"], p=[0.35, 0.4, 0.25])
        slope = rng.uniform(-MAX_SLOPE, MAX_SLOPE)
        if kind == "straight":
            turns = [(rng.uniform(15.0, 40.0), 0.0)]
        else:
            r = rng.uniform(35.0, 90.0)
            ang = rng.uniform(20.0, 100.0) * math.pi / 180.0 * rng.choice([-1.0, 1.0])
            turns = [(r * abs(ang), ang / (r * abs(ang)))]
            if kind == "s_curve":
                turns.append(turns[0][:1] + (-turns[0][1],))
        for leg, curv in turns:
            for _ in range(int(leg / step)):
                psi += curv * step
                p = p + step * np.array([math.cos(psi), math.sin(psi), slope])
                pts.append(p.copy())
            done += leg
    poly = np.asarray(pts)
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    sc = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, min(length, sc[-1]), N_POINTS)
    return np.stack([np.interp(t, sc, poly[:, i]) for i in range(3)], axis=1)


def random_air(rng: np.random.Generator, t0: float, seconds: float, shells: int) -> AirSpec:
    """One episode's air (``AIR_KINDS``), starting at ``t0`` s and ``seconds`` long."""
    kinds = list(AIR_KINDS)
    kind = kinds[rng.choice(len(kinds), p=list(AIR_KINDS.values()))]
    if kind in ("light", "moderate"):
        seed = int(rng.integers(MIN_TRAIN_SEED, 2**31))
        return AirSpec(turbulence=TurbulenceSpec(kind, seed, 10.0, shells))
    if kind == "wind":
        a = rng.uniform(0, 2 * math.pi)
        v = rng.uniform(1.0, 3.0)
        return AirSpec(steady=(v * math.cos(a), v * math.sin(a), 0.0))
    if kind == "gust":
        up = rng.random() < 0.5
        a = rng.uniform(0, 2 * math.pi)
        d = (0.0, 0.0, 1.0) if up else (math.cos(a), math.sin(a), 0.0)
        u = rng.uniform(1.0, 2.5) * rng.choice([-1.0, 1.0])
        start = t0 + rng.uniform(0.3, max(0.5, seconds - 1.5))
        return AirSpec(gusts=(GustSpec(u, rng.uniform(10.0, 30.0), d, start),))
    return AirSpec()


@pytree.dataclass
class Episodes:
    """K episodes (leading axis K): start states, paths, air, the setting's gains, follower
    gains and wingbeat frequency."""

    state: object
    cstate: object
    points: jax.Array  # (K, N_POINTS, 3)
    air: object
    gains: object
    fgains: object
    freq: jax.Array  # (K,)


def sample_episodes(bird, rng, starts, k: int, seconds: float, morphology: str, shells: int):
    """K episodes drawn with ``rng`` from the start states ``starts`` (``start_states``).
    Returns (Episodes, one dict per episode describing it)."""
    state0, cstate0 = starts
    times = np.asarray(state0.data.time)
    coms = np.asarray(state0.data.subtree_com)[:, bird.trunk_id]
    vels = np.asarray(state0.data.qvel)[:, :3]
    calm, rough = settings(morphology)
    specs, pts, picks, rows, gains, fgains, freq = [], [], [], [], [], [], []
    for _ in range(k):
        spec = random_air(rng, float(times[0]), seconds, shells)
        rough_air = spec.turbulence is not None
        j = (START_PHASES if rough_air else 0) + int(rng.integers(START_PHASES))
        setting = rough if rough_air else calm
        length = seconds * 12.0 + 45.0
        heading = math.atan2(vels[j, 1], vels[j, 0])
        pts.append(random_path(rng, coms[j], heading, length))
        specs.append(spec)
        picks.append(j)
        gains.append(fields_of(setting[1]))
        fgains.append(fields_of(setting[2]))
        freq.append(setting[0])
        rows.append({"start": j, "air": _air_kind(spec), "rough_air": rough_air})
    air = _stacked_air(specs, shells)
    take = jnp.asarray(picks)
    cstate = jax.tree.map(lambda x: x[take], cstate0)
    # the follower starts on the first segment of the new path
    cstate = (cstate[0], jnp.zeros(k, jnp.int32), cstate[2])
    ep = Episodes(
        state=jax.tree.map(lambda x: x[take], state0),
        cstate=cstate,
        points=jnp.asarray(np.stack(pts), jnp.float32),
        air=air,
        gains=G.batched_gains(G.GuidanceGains, gains),
        fgains=G.batched_gains(FollowerGains, fgains),
        freq=jnp.asarray(freq, jnp.float32),
    )
    return ep, rows


def _air_kind(spec: AirSpec) -> str:
    if spec.turbulence is not None:
        return spec.turbulence.intensity
    if spec.gusts:
        return "gust"
    return "wind" if any(spec.steady) else "still"


def _stacked_air(specs, shells: int):
    """``wind.population`` of the specs with every component present (a gust and turbulence of
    zero amplitude where absent), so that every draw is one program."""
    dummy = AirSpec(
        gusts=(GustSpec(0.0),),
        turbulence=TurbulenceSpec(sigma=(0.0,) * 3, scale=(1.0,) * 3, n_shells=shells),
    )
    air = population(list(specs) + [dummy])
    return jax.tree.map(lambda x: x[:-1], air)


def _seg_distance(points, seg, com):
    """Distance (m) of ``com`` to the path segment ``seg`` (clipped to the segment)."""
    a, b = points[seg], points[seg + 1]
    ab = b - a
    u = jnp.clip(jnp.dot(com - a, ab) / jnp.maximum(jnp.dot(ab, ab), 1e-9), 0.0, 1.0)
    return jnp.linalg.norm(com - (a + u * ab))


def _episode(bird, spec: PL.PolicySpec, weights, ep: Episodes, n_steps: int):
    """One member's flight of one episode: (score, mean distance m, failed, mean stop excess
    deg, mean |power| W)."""
    follower = PathFollower(ep.points, ep.fgains)
    ctrl = PL.PolicyController(follower, ep.gains, spec, weights, "range", ep.freq)
    q_lo, q_hi = bird.q_min, bird.q_max
    qpos_adr, dof_adr = np.asarray(bird.qpos_adr), np.asarray(bird.dof_adr)

    def body(carry, _):
        s, cs, acc = carry
        (q_d, qd_dot, f), cs = ctrl(bird, s, cs, ep.air)
        s1, info = sim.step(bird, s, q_d, qd_dot, True, ep.air, f)
        alive = (s1.fail == sim.OK).astype(jnp.float32)
        q = s.data.qpos[qpos_adr]
        over = jnp.max(jnp.maximum(q - q_hi, 0.0) + jnp.maximum(q_lo - q, 0.0))
        power = jnp.sum(jnp.abs(info["ctrl"] * s.data.qvel[dof_adr]))
        terms = jnp.stack([_seg_distance(ep.points, cs[1], info["com"]), over, power])
        terms = jnp.where(jnp.isfinite(terms), terms, 0.0) * alive
        return (s1, cs, acc + jnp.concatenate([terms, alive[None]])), None

    acc0 = jnp.zeros(4, jnp.float32)
    (s, _, acc), _ = jax.lax.scan(body, (ep.state, ep.cstate, acc0), None, length=n_steps)
    n_alive = jnp.maximum(acc[3], 1.0)
    dist, stop_deg, power = acc[0] / n_alive, jnp.degrees(acc[1] / n_alive), acc[2] / n_alive
    failed = s.fail != sim.OK
    lost = 1.0 - acc[3] / n_steps
    score = dist + W_STOPS * stop_deg + W_POWER * power
    score = score + jnp.where(failed, CRASH_COST * (1.0 + lost), 0.0)
    return score, dist, failed, stop_deg, power


def batch_program(bird, spec: PL.PolicySpec, n_steps: int):
    """jit: (weights (M, n), Episodes with a leading axis M) -> the ``_episode`` figures, each
    (M,): every member of the population flies its episode in one vmapped batch."""

    def make():
        def run(weights, ep):
            return jax.vmap(lambda w, e: _episode(bird, spec, w, e, n_steps))(weights, ep)

        return run

    return cached_jit(("learn.batch", id(bird.mx), bird.physics, spec, n_steps), make)


def flatten(weights, ep: Episodes):
    """(weights, episodes) of every (member, episode) pair, member-major: the population x
    episodes flattened into one batch axis of M = members x K."""
    m, k = weights.shape[0], ep.freq.shape[0]
    w = jnp.repeat(weights, k, axis=0)
    e = jax.tree.map(lambda x: jnp.tile(x, (m,) + (1,) * (jnp.ndim(x) - 1)), ep)
    return w, e
