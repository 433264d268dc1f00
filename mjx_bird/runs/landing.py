"""Landing on a target: the flight (take-off, cruise, approach, flare, touchdown) with contact, and
its figures.

The vehicle is released from the perch at the origin (heading +x) as in ``flight.fly``, dives to
flight speed and cruises at ``cruise_z``; ``approach_distance`` (100 m) before the target it
follows the landing guidance of ``cosine.landing`` down to the ground or the perch bar. The model
has contact (``Physics.contact``): the only forces are gravity, the aerodynamics and MuJoCo's
contact. ``landing_metrics`` reads a record: where and how fast the first contact came, the
attitude then, the peak contact force and whether a wing touched a surface (``runs.touchdown``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import landing as L
from mjx_bird.io import runinfo, writers
from mjx_bird.io.record import save_record
from mjx_bird.io.runfolder import RunFolder
from mjx_bird.physics import pytree, sim
from mjx_bird.physics.wind import population
from mjx_bird.runs.touchdown import (
    GOAL,
    RESOLVE,
    approach_table,
    landing_metrics,
    replay_touchdown,
)

#: Horizontal distance (m) from the take-off point to the target the command line accepts: the
#: vehicle reaches cruise ~90 m after release and starts the approach 100 m before the target.
MIN_DISTANCE, MAX_DISTANCE = 190.0, 2000.0
#: Target heights (m) accepted: the ground (0) up to a perch 20 m high.
MIN_Z, MAX_Z = 0.0, 20.0
#: Perch bar: radius and half length (m), along the world y axis, its top at the target height.
PERCH_RADIUS, PERCH_HALF_LENGTH = 0.05, 1.0
#: Simulated time after the expected touchdown (s): the flare, the touchdown and its settling.
SETTLE_S = 6.0
#: The ground-target start cases (name -> target (x, y, z) m, cruise altitude m): level cruise
#: 100 m before the target, and from 20 m to the side, 5 m higher and 2 m lower.
START_CASES = {
    "ground": ((200.0, 0.0, 0.0), 10.0),
    "lateral_20m": ((200.0, 20.0, 0.0), 10.0),
    "higher_5m": ((200.0, 0.0, 0.0), 15.0),
    "lower_2m": ((200.0, 0.0, 0.0), 8.0),
}

#: The landing plan ``land`` and ``mjx-bird land`` fly: its fields over ``L.LandingPlan``'s own
#: defaults (the straight approach, every option off; ``docs/results/landing/plan_straight.json``).
#: An orbit of 25 m down to 1.5 m, one-wing yaw, a floor at 0.88 m, and a flare that pitches up
#: into a balloon and stalls onto the ground, the wings lowered once down. Found by
#: ``experiments/landing_search.py`` (the approach) and ``experiments/flare_search.py`` (the
#: flare) over the four ``START_CASES`` at once (docs/results/landing); full precision: these
#: landings are sensitive to the gains' fourth digit.
PLAN = {
    "ground_height": 0.1369926988876951,
    "v_approach": 4.686741121001371,
    "theta_approach": -0.02416701869625963,
    "k_zt_approach": 0.21799922938638797,
    "k_z_approach": 0.028778952158776173,
    "k_v_approach": 0.33752259954609853,
    "delta_min_approach": 0.0238166786151555,
    "heading_approach": 0.515525085834595,
    "floor_height": 0.8791831172959226,
    "flare_to_go": 7.516879202540559,
    "theta_flare": 0.8001197889457147,
    "tau_flare": 0.22477546603518142,
    "hold_height": 2.4387058610320227,
    "k_zt_flare": 2.645836903080397,
    "dihedral_ground": 0.2532920558662158,
    "dihedral_touch": -0.4506521609464613,
    "roll_flare": -0.38104326626106116,
    "yaw_one_wing": 1.0,
    "orbit_radius": 25.0,
    "orbit_exit": 1.5,
    "orbit_lookahead": 20.0,
}


def perch_geometry(target) -> tuple[float, float, float, float, float]:
    """``Physics.perch`` of a bar whose top is at the target: (x, y, z, radius, half_length)."""
    x, y, z = (float(v) for v in target)
    return (x, y, z - PERCH_RADIUS, PERCH_RADIUS, PERCH_HALF_LENGTH)


def check_target(target, cruise_z: float) -> None:
    """Raise ValueError (naming the allowed range) for a target the flight cannot reach."""
    x, y, z = (float(v) for v in target)
    r = math.hypot(x, y)
    if not all(math.isfinite(v) for v in (x, y, z)):
        raise ValueError(f"--target must be finite numbers, got {tuple(target)}")
    if not MIN_DISTANCE <= r <= MAX_DISTANCE:
        raise ValueError(
            f"--target must lie {MIN_DISTANCE:g}-{MAX_DISTANCE:g} m (horizontally) from the "
            f"take-off point at the origin, got {r:.1f} m"
        )
    if not MIN_Z <= z <= MAX_Z:
        raise ValueError(f"--target Z must be in [{MIN_Z:g}, {MAX_Z:g}] m, got {z:g}")
    if not z + 3.0 <= cruise_z <= 40.0:
        raise ValueError(
            f"--cruise-z must be in [Z + 3, 40] m = [{z + 3.0:g}, 40] m, got {cruise_z:g}"
        )


def flight_seconds(target, speed: float = 7.0, plan: L.LandingPlan | None = None) -> float:
    """Simulated time of a landing flight: the distance at cruise speed plus the take-off dive and
    ``SETTLE_S``; with an orbit in ``plan`` (None: ``PLAN``'s), half as long again as its
    descent at ``orbit_sink`` (the vehicle lags the sinking reference) and one more turn of the
    circle."""
    t = math.hypot(float(target[0]), float(target[1])) / speed + 3.0 + SETTLE_S
    if plan is None:
        plan = L.LandingPlan(target=np.asarray(target, np.float32), **PLAN)
    if float(plan.orbit_radius) > 0.0:
        drop = float(plan.cruise_z) - float(np.asarray(target)[2]) - float(plan.orbit_exit)
        t += 1.5 * max(drop, 0.0) / max(float(plan.orbit_sink), 0.05)
        t += 2.0 * math.pi * float(plan.orbit_radius) / speed
    return t


def landing_physics(aero: str = "paper", perch=None, preset: str = "seagull_vehicle"):
    """The ``mjcf.Physics`` of a landing on aerodynamic model ``aero``: the preset's wingbeat
    frequency on that model (``presets.physics``), contact (MJX's own pipeline) and the perch bar
    ``perch`` (None: the ground alone). ``mjx-bird land`` and ``experiments/landing.py`` build
    their vehicle from it; it flies ``preset_gains`` under the landing plan (``PLAN``, found on
    the paper's model)."""
    return presets.physics(preset, aero, contact=True, dynamics="mjx", perch=perch)


def preset_gains(bird) -> G.GuidanceGains:
    """The guidance gains a landing flies unless given: its preset's on the vehicle's
    aerodynamic model (``presets.gains``; ``GuidanceGains()`` on the paper's)."""
    return presets.gains(bird.morph.name, bird.physics.aero)


def rough_cruise(preset: str = "seagull_vehicle", gains: G.GuidanceGains | None = None):
    """``fly_landing``'s ``cruise`` at the preset's rough-air setting (``presets.rough_air``):
    (frequency Hz, GuidanceGains over ``gains``, default the landing's own)."""

    f, g, _ = presets.rough_air(preset, gains or G.GuidanceGains())
    return f, g


def turbulence(intensity: str, seed: int, cruise_z: float, onset: float | None = None):
    """The ``wind.AirSpec`` of a landing in Dryden turbulence: MIL-F-8785C low altitude at the
    cruise altitude, from ``onset`` s (default ``presets.AIR_ONSET_S`` after the release, as the
    robustness report's; ``start_time``: where the landing starts), ramped in over
    ``presets.AIR_RAMP_S``."""
    from mjx_bird.physics import wind

    turb = wind.TurbulenceSpec(intensity, seed=seed, altitude=cruise_z)
    onset = presets.AIR_ONSET_S if onset is None else float(onset)
    return wind.AirSpec(turbulence=turb, onset=onset, ramp=presets.AIR_RAMP_S).validate()


def landing_plan(bird, target, cruise_z: float, plan_overrides: dict | None = None):
    """The plan ``land`` flies: ``PLAN`` with ``plan_overrides`` over it, to ``target`` from the
    cruise altitude ``cruise_z``, released at the perch's height."""
    return L.LandingPlan(
        target=np.asarray(target, np.float32),
        cruise_z=float(cruise_z),
        release_z=bird.morph.perch_height,
        **{**PLAN, **(plan_overrides or {})},
    )


def start_time(bird, target, cruise_z: float, plan_overrides: dict | None = None) -> float:
    """The time (s) at which the still-air flight under ``PLAN`` (with ``plan_overrides``)
    reaches the landing's start, ``approach_distance`` (100 m) before ``target`` horizontally, in
    level cruise at the calm-air setting: the cruise up to there does not depend on the plan's
    other fields."""
    plan = landing_plan(bird, target, cruise_z, plan_overrides)
    # the release is at the origin; the cruise flies faster than 4 m/s
    seconds = max(float(np.hypot(target[0], target[1])) - float(plan.approach_distance), 0.0) / 4.0
    records, _, _ = fly_landings(bird, stack_plans([plan]), seconds=seconds + 6.0)
    com = np.asarray(records["com"][0], float)
    r = np.hypot(com[:, 0] - float(target[0]), com[:, 1] - float(target[1]))
    inside = np.flatnonzero(r <= float(plan.approach_distance))
    if len(inside) == 0:
        raise ValueError("start_time: the still-air flight never reached the landing's start")
    return float(np.asarray(records["time"][0])[inside[0]])


def fly_landing(
    bird,
    plan: L.LandingPlan,
    gains: G.GuidanceGains | None = None,
    seconds: float | None = None,
    progress: bool = True,
    air=None,
    cruise=None,
    orbit_in_cruise: bool = False,
    in_cruise: bool = True,
):
    """Release from the perch and land under ``plan``, in still air or in the ``wind.AirSpec``
    ``air``; returns the records (``sim.rollout``'s, with ``contact_force`` and
    ``contact_dist``; in moving air ``air_velocity``). ``bird`` must have ``Physics.contact``.

    ``cruise``: None (the cruise flies ``gains`` at the physics' frequency) or (frequency Hz,
    GuidanceGains) of the cruise up to the approach (the rough-air setting:
    ``presets.rough_air``'s first two), and with ``orbit_in_cruise`` of the orbit too (with
    ``in_cruise`` False: of the orbit alone, the cruise flying ``gains``); the straight approach
    on flies ``gains`` at the physics' frequency (``cosine.landing.controller``)."""
    if not bird.physics.contact:
        raise ValueError("fly_landing needs a model with contact (Physics(contact=True))")
    gains = gains or preset_gains(bird)
    seconds = seconds or flight_seconds(np.asarray(plan.target), plan=plan)
    plan = jax_plan(plan)
    _, _, records = sim.simulate(
        bird,
        sim.init(bird, frequency=_start_frequency(cruise, in_cruise)),
        _controller(gains, cruise, orbit_in_cruise, in_cruise),
        L.init_state(plan),
        seconds,
        progress=progress,
        desc="land",
        air=None if air is None else air.air(),
    )
    return records


#: Record fields a population of landings keeps (what ``landing_metrics`` reads).
KEEP = ("time", "com", "qpos", "contact_force", "contact_dist")


def _start_frequency(cruise, in_cruise: bool) -> float | None:
    """The wingbeat frequency at the release: the cruise setting's where it flies the cruise,
    else (None) the physics' own."""
    return cruise[0] if cruise is not None and in_cruise else None


def _controller(gains: G.GuidanceGains, cruise, orbit_in_cruise: bool, in_cruise: bool = True):
    """The landing controller of ``gains`` with the cruise setting ``cruise`` (``fly_landing``)."""
    f_cruise, g_cruise = (None, None) if cruise is None else cruise
    return L.controller(
        gains,
        cruise=g_cruise,
        cruise_frequency=f_cruise,
        orbit_in_cruise=orbit_in_cruise,
        in_cruise=in_cruise,
    )


@functools.lru_cache(maxsize=8)
def landings_chunk(
    n_steps: int, gains: G.GuidanceGains, cruise=None, orbit_in_cruise=False, in_cruise=True
):
    """The jitted flight of ``n_steps`` of a population of landings (vmapped over state,
    controller state and air; ``KEEP`` recorded) under ``gains`` and the cruise setting
    (``fly_landing``); cached, so every chunk of one length is one program."""
    ctrl = _controller(gains, cruise, orbit_in_cruise, in_cruise)

    def member(bird, state, cstate, air):
        state, cstate, recs = sim.rollout(bird, state, ctrl, cstate, n_steps, air=air)
        return state, cstate, {k: recs[k] for k in KEEP}

    return jax.jit(jax.vmap(member, in_axes=(None, 0, 0, 0)))


def fly_landings(
    bird,
    plans: L.LandingPlan,
    gains: G.GuidanceGains | None = None,
    seconds: float | None = None,
    chunk_seconds: float = 4.0,
    airs=None,
    cruise=None,
    orbit_in_cruise: bool = False,
    in_cruise: bool = True,
):
    """A population of landings in one vmapped flight, one member per plan (``plans``: every
    field with a leading member axis; ``stack_plans``), all released from the perch; ``airs``:
    None (still air) or one ``wind.AirSpec`` per member; ``cruise`` and ``orbit_in_cruise`` as
    in ``fly_landing``.

    Returns (records, fail, fail_time): records ``KEEP`` with a leading member axis (NumPy; a
    member's records after its failure mean nothing; the flight stops early once every member
    failed), each member's failure code (``sim.OK``) and time. ``seconds``: default the longest
    ``flight_seconds`` of the targets."""
    if not bird.physics.contact:
        raise ValueError("fly_landings needs a model with contact (Physics(contact=True))")
    gains = gains or preset_gains(bird)
    targets = np.asarray(plans.target)
    n = len(targets)
    seconds = seconds or max(
        flight_seconds(t, plan=jax.tree.map(lambda v, j=j: np.asarray(v)[j], plans))
        for j, t in enumerate(targets)
    )
    state = pytree.broadcast(sim.init(bird, frequency=_start_frequency(cruise, in_cruise)), n)
    cstate = jax.vmap(L.init_state)(jax_plan(plans))
    if airs is not None and len(airs) != n:
        raise ValueError(f"fly_landings: {n} plans but {len(airs)} airs")
    air = None if airs is None else population(airs)

    def run(take, state, cstate):
        fn = landings_chunk(take, gains, cruise, orbit_in_cruise, in_cruise)
        return fn(bird, state, cstate, air)

    n_total = int(round(seconds / bird.dt))
    n_chunk = int(round(chunk_seconds / bird.dt))
    records, state, _ = sim.population_chunks(run, state, cstate, n_total, n_chunk, KEEP)
    return records, np.asarray(state.fail), np.asarray(state.fail_time)


def stack_plans(plans: list[L.LandingPlan]) -> L.LandingPlan:
    """One LandingPlan whose fields hold the plans' values along a leading member axis."""
    return jax.tree.map(lambda *v: np.stack([np.asarray(x, np.float32) for x in v]), *plans)


def jax_plan(plan: L.LandingPlan) -> L.LandingPlan:
    """The plan with every field a float32 array (one compiled flight for every plan)."""
    return L.LandingPlan(
        **{
            f.name: jnp.asarray(getattr(plan, f.name), jnp.float32)
            for f in dataclasses.fields(plan)
        }
    )


#: LandingPlan fields a plan file may not set (the command's own options set them)
_PLAN_FIXED = ("target", "cruise_z", "release_z")


def plan_overrides(d) -> dict:
    """A plan's fields (``L.LandingPlan``) to fly over ``PLAN``, checked: a JSON object whose keys
    are plan fields other than the target, cruise and release heights, each a finite number.
    ValueError, one line, on anything else."""
    if not isinstance(d, dict):
        raise ValueError(f"a plan is a JSON object of LandingPlan fields, got {type(d).__name__}")
    names = [f.name for f in dataclasses.fields(L.LandingPlan) if f.name not in _PLAN_FIXED]
    out = {}
    for k, v in d.items():
        if k in _PLAN_FIXED:
            raise ValueError(f"plan field {k!r} is set by the command's options, not the plan")
        if k not in names:
            raise ValueError(
                f"unknown plan field {k!r}; allowed: {', '.join(names)} "
                "(mjx_bird.cosine.landing.LandingPlan)"
            )
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"plan field {k!r} must be a finite number, got {v!r}")
        out[k] = float(v)
    return out


def land(
    bird,
    mj,
    target,
    perch: bool = False,
    cruise_z: float | None = None,
    gains: G.GuidanceGains | None = None,
    plan_overrides: dict | None = None,
    out_dir: str | RunFolder | None = None,
    progress: bool = True,
    air=None,
    cruise=None,
    orbit_in_cruise: bool = False,
    in_cruise: bool = True,
) -> tuple[dict, dict]:
    """Fly a landing on ``target`` (x, y, z m) under ``PLAN`` with ``plan_overrides`` over it,
    in still air or in the ``wind.AirSpec`` ``air``, and measure it; returns (records, summary)
    and writes out_dir (trajectory.csv, record.npz + model.xml replayable in C MuJoCo,
    summary.json with the plan and the air spec). ``cruise``, ``orbit_in_cruise`` and
    ``in_cruise``: where the rough-air setting flies (``fly_landing``)."""
    cruise_z = bird.morph.perch_height if cruise_z is None else float(cruise_z)
    check_target(target, cruise_z)
    plan = landing_plan(bird, target, cruise_z, plan_overrides)
    t0 = time.time()
    records = fly_landing(
        bird,
        plan,
        gains,
        progress=progress,
        air=air,
        cruise=cruise,
        orbit_in_cruise=orbit_in_cruise,
        in_cruise=in_cruise,
    )
    weight = float(np.sum(mj.body_mass)) * bird.physics.gravity
    metrics = landing_metrics(mj, records, target, bird.dt, weight)
    replay = replay_touchdown(mj, records, weight)
    summary = {
        "command": "land",
        "settings": _settings(
            bird, target, perch, cruise_z, plan, air, cruise, orbit_in_cruise, in_cruise
        ),
        "landing": metrics,
        "c_replay_of_touchdown": replay,
        "goal_thresholds": GOAL,
        "resolve_thresholds": RESOLVE,
        "wall_time_s": time.time() - t0,
        "versions": runinfo.versions(),
    }
    if out_dir:
        _write_landing(out_dir, bird, records, summary)
    return records, summary


def _settings(bird, target, perch, cruise_z, plan, air, cruise, orbit_in_cruise, in_cruise):
    """The ``settings`` of ``land``'s summary: target, perch, cruise, plan, air, cruise setting."""
    return {
        "target_m": [float(v) for v in target],
        "perch": bool(perch),
        "perch_bar": list(bird.physics.perch) if bird.physics.perch else None,
        "cruise_z_m": cruise_z,
        "plan": {
            f.name: np.asarray(getattr(plan, f.name)).tolist() for f in dataclasses.fields(plan)
        },
        "contact_iterations": bird.physics.contact_iterations,
        "dynamics": bird.physics.dynamics,
        "aero": bird.physics.aero,
        "air": None if air is None else air.to_dict(),
        "cruise_setting": None
        if cruise is None
        else {
            "frequency_hz": float(cruise[0]),
            "gains": {
                f.name: float(getattr(cruise[1], f.name)) for f in dataclasses.fields(cruise[1])
            },
            "orbit_in_cruise": bool(orbit_in_cruise),
            "in_cruise": bool(in_cruise),
        },
    }


def _write_landing(out_dir, bird, records: dict, summary: dict) -> None:
    """``land``'s folder: trajectory.csv, record.npz + model.xml and summary.json."""
    folder = out_dir if isinstance(out_dir, RunFolder) else RunFolder(out_dir, "land")
    writers.write_columns(folder.file("trajectory.csv"), approach_table(records, bird.dt))
    save_record(folder.dir, records, bird.xml)
    folder.file("record.npz")
    folder.file("model.xml")
    folder.finish(summary)
