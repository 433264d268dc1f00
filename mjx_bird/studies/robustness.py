"""Tracking in moving air: every path flown under a set of air conditions, each condition one
member of a batched population (one vectorised MJX program per path), and the report of it.

The conditions (``conditions``): still air; a steady crosswind; a vertical and a lateral 1 - cosine
gust fixed in space and met mid-turn; light and moderate Dryden turbulence (MIL-F-8785C low
altitude at the flight altitude) at several seeds. The vehicle is released at rest from the perch
in still air and flies into the steady wind and the turbulence after its take-off dive (onset
``presets.AIR_ONSET_S``, ramped in over ``presets.AIR_RAMP_S``):
released at rest into a 3 m/s crosswind it falls off the
perch before reaching flight speed. The guidance senses only the air at its own mass centre
(``guidance.command``); never the air ahead.

Each case's air is written as JSON so that ``mjx-bird track --path P --air case.json`` flies it
alone and writes its replayable record.
"""

from __future__ import annotations

import dataclasses
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.io import writers
from mjx_bird.physics import pytree, sim
from mjx_bird.physics.wind import AirSpec, GustSpec, TurbulenceSpec, population
from mjx_bird.runs import flight
from mjx_bird.runs.metrics import distance_to_path, path_metrics
from mjx_bird.runtime import parallel
from mjx_bird.runtime.executables import cached_jit

CROSSWIND_M_S = 3.0
VERTICAL_GUST_M_S = 2.0
LATERAL_GUST_M_S = 3.0
GUST_H_M = 25.0
SEEDS = (0, 1, 2)


def mid_turn(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(point, unit horizontal tangent) in the middle of the path's first turn: the middle of
    the longest run of points curved tighter than 1.5x the tightest radius (the path's middle
    if it is straight)."""
    r = paths.turn_radii(points)
    if not np.isfinite(r).any():
        i = len(points) // 2
    else:
        tight = np.flatnonzero(r < 1.5 * np.min(r)) + 1
        runs = np.split(tight, np.flatnonzero(np.diff(tight) > 1) + 1)
        i = int(np.median(runs[0]))
    t = points[min(i + 1, len(points) - 1)] - points[max(i - 1, 0)]
    t[2] = 0.0
    return points[i], t / np.linalg.norm(t)


def conditions(points: np.ndarray, altitude: float, seeds=SEEDS) -> dict[str, AirSpec]:
    """The air conditions of the report for this path (name -> ``AirSpec``). The crosswind blows
    across the path's first leg, from its right; a lateral gust blows across the path where it
    is met."""
    p, tang = mid_turn(points)
    first = (points[1] - points[0]) * np.array([1.0, 1.0, 0.0])
    first = first / np.linalg.norm(first)
    left = (-first[1], first[0], 0.0)  # a wind from the right of the first leg
    side = (-tang[1], tang[0], 0.0)
    front = tuple(float(c) for c in p - GUST_H_M * tang)  # the gust peaks at the mid-turn point
    normal = tuple(float(c) for c in tang)
    on = {"onset": presets.AIR_ONSET_S, "ramp": presets.AIR_RAMP_S}
    out = {
        "still": AirSpec(),
        "crosswind": AirSpec(steady=tuple(CROSSWIND_M_S * c for c in left), **on),
        "vertical_gust": AirSpec(
            gusts=(
                GustSpec(VERTICAL_GUST_M_S, GUST_H_M, (0.0, 0.0, 1.0), None, 7.85, front, normal),
            )
        ),
        "lateral_gust": AirSpec(
            gusts=(GustSpec(LATERAL_GUST_M_S, GUST_H_M, side, None, 7.85, front, normal),)
        ),
    }
    for intensity in ("light", "moderate"):
        for s in seeds:
            turb = TurbulenceSpec(intensity=intensity, seed=int(s), altitude=float(altitude))
            out[f"{intensity}_turbulence_s{s}"] = AirSpec(turbulence=turb, **on)
    return {k: v.validate() for k, v in out.items()}


def _batched_chunk(bird, points, n_steps: int, frequencies: bool = False):
    # The gains are traced arguments: one program flies any gains (and airs) at this batch.
    # With ``frequencies`` each member holds the wingbeat frequency of its own state (the
    # frequency law at k_f = 0 keeps ``State.freq``, target rates scaled by f / f0).
    def make():
        def run(bird, state, cstate, air, gains, fgains):
            law = frequencies or None  # None: the controller decides from the gains, as before
            ctrl = G.controller(path_follower(points, fgains), gains, vary_frequency=law)
            return sim.rollout(bird, state, ctrl, cstate, n_steps, air=air)

        return jax.vmap(run, in_axes=(None, 0, 0, 0, 0, 0))

    key = ("robustness.chunk", id(bird.mx), bird.physics, points.tobytes(), n_steps, frequencies)
    return cached_jit(key, make)


KEEP = ("time", "com", "qpos", "qvel", "theta", "air_velocity")


def fly_airs(bird, points, specs, seconds, variants=None, chunk_seconds: float = 4.0):
    """Fly the path from the perch once per ``AirSpec`` in ``specs``, all as one batched program;
    ``variants``: one dict per member of ``GuidanceGains`` and ``FollowerGains`` fields over the
    defaults (default: the defaults for all), and optionally ``frequency``: the member's wingbeat
    frequency (Hz, from the release; ``model.frequency_range`` says which the vehicle may fly).

    Returns (records, fail, fail_time): records {time, com, qpos, qvel, theta, air_velocity}
    with a leading member axis (NumPy), and per member the failure code (``sim.OK`` = 0 if it
    flew) and time."""
    n = len(specs)
    variants = [{}] * n if variants is None else list(variants)
    if len(variants) != n:
        raise ValueError(f"fly_airs: {n} airs but {len(variants)} gain variants")
    known = {f.name for cls in (G.GuidanceGains, FollowerGains) for f in dataclasses.fields(cls)}
    unknown = sorted({k for v in variants for k in v} - known - {"frequency"})
    if unknown:
        raise ValueError(f"fly_airs: unknown gain(s) {unknown}")
    gains = G.batched_gains(G.GuidanceGains, variants)
    fgains = G.batched_gains(FollowerGains, variants)
    air = population(specs)
    state = pytree.broadcast(sim.init(bird), n)
    f0 = bird.physics.flap_frequency_hz
    freqs = [v.get("frequency", f0) for v in variants]
    if not all(np.isfinite(f) and f > 0 for f in freqs):
        raise ValueError(f"fly_airs: wingbeat frequencies must be finite and > 0 Hz, got {freqs}")
    per_member = any(f != f0 for f in freqs)
    if per_member:
        f = jnp.asarray(freqs, state.freq.dtype)
        state = state.replace(freq=f, freq_cmd=f)
    cstate = pytree.broadcast((G.init_guidance(), jnp.asarray(0, jnp.int32)), n)
    # Split across the devices when there are several (``parallel.use_all_cores``) and the
    # population divides evenly (the vehicle's model on every device); otherwise each stays
    # where it is. Split or not, the members fly the same flights to float32 rounding (a 0.6 s
    # flight of 4 members on 2 devices: qpos within 1.5e-7, qvel within 5e-6 of one device).
    placed = bird
    if parallel.can_shard(n):
        state, cstate, air, gains, fgains = (
            parallel.shard(x) for x in (state, cstate, air, gains, fgains)
        )
        placed = parallel.replicate(bird)
    pts = np.asarray(points, np.float32)

    def run(take, state, cstate):
        chunk = _batched_chunk(bird, pts, take, per_member)
        return chunk(placed, state, cstate, air, gains, fgains)

    n_total = int(round(seconds / bird.dt))
    n_chunk = int(round(chunk_seconds / bird.dt))
    records, state, _ = sim.population_chunks(run, state, cstate, n_total, n_chunk, KEEP)
    return records, np.asarray(state.fail), np.asarray(state.fail_time)


def gain_trials(bird, points, variants: list[dict], spec=None, seconds=None):
    """Fly the path once per variant (a dict of ``GuidanceGains`` and ``FollowerGains`` fields
    over the defaults, and optionally ``frequency``; ``fly_airs``) in the air ``spec``: one
    ``AirSpec`` for all (default still air) or a list of one per variant; as one batched
    program. Returns one ``case_metrics`` dict per variant."""
    specs = list(spec) if isinstance(spec, (list, tuple)) else [spec or AirSpec()] * len(variants)
    seconds = seconds or paths_seconds(bird.morph.perch_height, points, specs)
    rec, fail, ft = fly_airs(bird, points, specs, seconds, variants)
    return [
        case_metrics(bird, points, {k: v[i] for k, v in rec.items()}, int(fail[i]), float(ft[i]))
        for i in range(len(variants))
    ]


def case_metrics(bird, points, rec: dict, fail: int, fail_time: float) -> dict:
    """Tracking figures of one member: path metrics up to any failure, the joints against their
    stops, the airspeed after the take-off."""
    t = rec["time"]
    keep = t < fail_time if fail != sim.OK else np.ones_like(t, bool)
    r = {k: v[keep] for k, v in rec.items()}
    m = path_metrics(r["time"], r["com"], points)
    joints = flight.joint_limit_report(bird, r)
    vel = r["qvel"][:, :3] - (r["air_velocity"].mean(1) if "air_velocity" in r else 0.0)
    late = r["time"] >= presets.AIR_ONSET_S + presets.AIR_RAMP_S
    airspeed = np.linalg.norm(vel[late], axis=1) if late.any() else np.array([np.nan])
    return {
        "mean_error_3d_m": m["mean_error_3d_m"],
        "max_error_3d_m": m["max_error_3d_m"],
        "n_points": int(len(points)),
        "n_reached": m["n_reached"],
        "all_reached_in_order": m["all_reached_in_order"],
        "crashed": bool(fail != sim.OK),
        "crash_time_s": float(fail_time) if fail != sim.OK else None,
        "crash_reason": sim.FAIL_REASON.get(int(fail)) if fail != sim.OK else None,
        "inside_joint_stops": joints["inside_mechanical_stops"],
        "max_joint_violation_deg": joints["max_violation_deg"],
        "min_airspeed_m_s": float(np.min(airspeed)),
        "mean_airspeed_m_s": float(np.mean(airspeed)),
        "ok": bool(
            m["all_reached_in_order"] and fail == sim.OK and joints["inside_mechanical_stops"]
        ),
        "_metrics": m,
    }


def report(
    out_dir: str,
    names=None,
    generalisation: bool = True,
    seeds=SEEDS,
    plot=True,
    rough: bool = True,
    only=None,
    aero: str = "paper",
) -> list:
    """Fly every path under every condition (or the conditions named in ``only``); write
    table.csv / table.md / table.json, one JSON air spec per case (airs/), the paths that are
    not built in (paths/NAME.csv), and per path the error vs time and flown vs desired figures.

    The vehicle flies the aerodynamic model ``aero`` with its settings for it (``presets.flight``:
    the wingbeat frequency and the calm-air gains). In turbulence it flies its preset's rough-air
    setting on that model (``presets.rough_air``: what ``mjx-bird track --air case.json`` flies
    there too; none on the unsteady model, which flies its calm-air setting everywhere);
    ``rough=False``: the calm-air setting everywhere."""
    from mjx_bird.physics import model
    from mjx_bird.runs.tracking import is_rough

    name = "seagull_vehicle"
    bird = model.build(physics=presets.physics(name, aero)).bird
    calm = presets.gain_fields(name, aero)
    setting = {**calm, **presets.rough_variant(name, aero)} if rough else calm
    z0 = bird.morph.perch_height
    jobs = paths.report_paths(z0, names, generalisation)
    rows = []
    os.makedirs(os.path.join(out_dir, "airs"), exist_ok=True)
    os.makedirs(os.path.join(out_dir, "paths"), exist_ok=True)
    for name, pts in jobs:
        if name not in paths.BUILTIN:  # for ``mjx-bird track --path FILE.csv``
            writers.write_path_csv(os.path.join(out_dir, "paths", f"{name}.csv"), pts)
        specs = conditions(pts, z0, seeds)
        if only is not None:
            specs = {k: v for k, v in specs.items() if k in only}
        variants = [setting if is_rough(s) else calm for s in specs.values()]
        seconds = paths_seconds(z0, pts, specs.values())
        t0 = time.time()
        rec, fail, fail_t = fly_airs(bird, pts, list(specs.values()), seconds, variants)
        wall = time.time() - t0
        per = {}
        for i, (cond, spec) in enumerate(specs.items()):
            r = {k: v[i] for k, v in rec.items()}
            c = case_metrics(bird, pts, r, int(fail[i]), float(fail_t[i]))
            per[cond] = (r, c)
            writers.write_json(
                os.path.join(out_dir, "airs", f"{name}__{cond}.json"), spec.to_dict()
            )
            rows.append(
                {
                    "path": name,
                    "condition": cond,
                    "setting": "rough air" if variants[i] != calm else "calm air",
                    **{k: v for k, v in c.items() if k[0] != "_"},
                }
            )
        rows[-1]["batch_wall_s"] = wall
        if plot:
            figure(os.path.join(out_dir, f"{name}.png"), name, pts, per, specs)
    writers.write_dicts(os.path.join(out_dir, "table.csv"), rows, "%.5g")
    writers.write_json(os.path.join(out_dir, "table.json"), rows)
    _write_markdown(os.path.join(out_dir, "table.md"), rows)
    return rows


def paths_seconds(perch_height: float, points, specs=()) -> float:
    """Simulated time of a path's flight for the slowest of ``specs`` over ground
    (``tracking.planned_seconds``: into the strongest steady wind)."""
    from mjx_bird.runs.tracking import planned_seconds

    return max(
        [planned_seconds(perch_height, points)]
        + [planned_seconds(perch_height, points, air=s) for s in specs]
    )


def summarise(rows: list[dict]) -> dict:
    """Per condition family: cases, cases flown without a crash, cases with every point reached
    in order, no crash and every joint inside its stops, and the mean / worst of the mean and
    max errors."""
    fam: dict[str, list] = {}
    for r in rows:
        key = r["condition"].split("_s")[0] if "turbulence" in r["condition"] else r["condition"]
        fam.setdefault(key, []).append(r)
    out = {}
    for k, rs in fam.items():
        out[k] = {
            "cases": len(rs),
            "flown": sum(not r["crashed"] for r in rs),
            "ok": sum(r["ok"] for r in rs),
            "mean_of_mean_error_m": float(np.mean([r["mean_error_3d_m"] for r in rs])),
            "worst_max_error_m": float(max(r["max_error_3d_m"] for r in rs)),
        }
    return out


def _write_markdown(path: str, rows: list[dict]) -> None:
    lines = [
        "# Tracking in moving air",
        "",
        "Produced by `python experiments/robustness.py`. Errors: mass centre at closest approach "
        "minus path point (m); ok = every point reached in order (within 1 m), no crash, every "
        "joint inside its stops.",
        "",
        "| condition | flown (no crash) | cases ok | mean of mean error (m) | worst max error (m) |",
        "|---|---|---|---|---|",
    ]
    for k, s in summarise(rows).items():
        lines.append(
            f"| {k} | {s['flown']}/{s['cases']} | {s['ok']}/{s['cases']} "
            f"| {s['mean_of_mean_error_m']:.3f} "
            f"| {s['worst_max_error_m']:.3f} |"
        )
    lines += [
        "",
        "| path | condition | setting | mean (m) | max (m) | reached | crashed | joints inside "
        "stops | min airspeed (m/s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        crash = f"{r['crash_reason']} at {r['crash_time_s']:.1f} s" if r["crashed"] else "no"
        lines.append(
            f"| {r['path']} | {r['condition']} | {r.get('setting', 'calm air')} | "
            f"{r['mean_error_3d_m']:.3f} | "
            f"{r['max_error_3d_m']:.3f} | {r['n_reached']}/{r['n_points']} | {crash} | "
            f"{r['inside_joint_stops']} | {r['min_airspeed_m_s']:.2f} |"
        )
    writers.write_text(path, "\n".join(lines) + "\n")


def _gust_peak_time(rec: dict, spec: AirSpec) -> float | None:
    """When the mass centre was deepest in the gust's peak (s = H), for the figure."""
    if not spec.gusts:
        return None
    g = spec.gusts[0]
    n = np.asarray(g.front_normal, float)
    s = (rec["com"] - np.asarray(g.front_point, float)) @ (n / np.linalg.norm(n))
    return float(rec["time"][int(np.argmin(np.abs(s - g.gradient_distance)))])


def figure(out: str, name: str, points: np.ndarray, per: dict, specs: dict) -> str:
    """Distance to the path vs time (gust peaks marked) and the top view of every flight, each
    drawn to its crash or to the end of its batch (the slowest member's time: past its own last
    point a flight flies on along the last segment, away from the path's end)."""
    from mjx_bird.viz.plots import new_figure, save_figure

    fig = new_figure(13.0, 5.0)
    ax, top = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    colours = {
        "still": "k",
        "crosswind": "tab:blue",
        "vertical_gust": "tab:green",
        "lateral_gust": "tab:olive",
        "light": "tab:orange",
        "moderate": "tab:red",
    }
    top.plot(points[:, 0], points[:, 1], "--", color="0.5", lw=2.0, label="desired")
    seen = set()
    for cond, (rec, c) in per.items():
        fam = cond.split("_turbulence")[0]
        col = colours.get(fam, "tab:purple")
        label = None if fam in seen else fam.replace("_", " ")
        seen.add(fam)
        t = rec["time"][::20]
        d = distance_to_path(rec["com"][::20], points)
        alive = t < (c["crash_time_s"] or np.inf)
        ax.plot(t[alive], d[alive], color=col, lw=1.0, alpha=0.85, label=label)
        top.plot(
            rec["com"][::20, 0][alive], rec["com"][::20, 1][alive], color=col, lw=0.9, alpha=0.8
        )
        tg = _gust_peak_time(rec, specs[cond])
        if tg is not None:
            ax.axvline(tg, color=col, ls=":", lw=1.2)
    ax.set_yscale("log")
    ax.set_ylim(1e-3, 30.0)
    ax.axhline(1.0, color="0.3", lw=0.8)
    ax.set_xlabel("time from release (s)")
    ax.set_ylabel("distance to the path (m)")
    ax.set_title("error vs time (dotted: gust peak)", fontsize=11)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    top.set_aspect("equal", adjustable="datalim")
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.grid(alpha=0.3)
    top.set_title("flown vs desired (top view)", fontsize=11)
    fig.suptitle(f"{name}: tracking in moving air", fontsize=13)
    return save_figure(fig, out)
