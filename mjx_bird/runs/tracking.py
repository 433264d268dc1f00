"""Path tracking with the cosine generator (Sec. 5.2): fly a path, write its results, and the
report over the paper's paths (Tables 4-6) and a few paths not tuned on.

The path follower is ``cosine.follower``; the per-point metrics are ``metrics``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths
from mjx_bird.cosine.follower import FollowerGains, path_follower
from mjx_bird.io import runinfo, writers
from mjx_bird.io.runfolder import RunFolder
from mjx_bird.physics import sim
from mjx_bird.runs import flight
from mjx_bird.runs.metrics import path_metrics, stabilisation_time
from mjx_bird.runtime import interrupts

#: The guidance a path can be tracked with (``track``).
GUIDANCE = ("cascade", "predictive", "policy")


def is_rough(air) -> bool:
    """Whether the ``wind.AirSpec`` ``air`` holds turbulence (the air a rough-air setting is
    for; gusts and steady wind alone are not)."""
    return air is not None and air.turbulence is not None


def flight_time(bird, points: np.ndarray, v_cruise: float = 7.5, extra_s: float = 8.0) -> float:
    """Simulated time needed to fly the path from the perch at about v_cruise."""
    return path_time(bird.morph.perch_height, points, v_cruise, extra_s)


def path_time(perch_height: float, points, v_cruise: float = 7.5, extra_s: float = 8.0) -> float:
    """``flight_time`` from a perch at ``perch_height`` (m), before any model is built."""
    points = np.asarray(points, float)
    start = np.array([0.0, 0.0, perch_height])
    length = np.linalg.norm(points[0] - start) + np.sum(
        np.linalg.norm(np.diff(points, axis=0), axis=1)
    )
    return float(length / v_cruise + extra_s)


def track(
    bird,
    points: np.ndarray,
    seconds: float | None = None,
    gains: G.GuidanceGains | None = None,
    fgains: FollowerGains | None = None,
    eq5: str = "range",
    progress: bool = True,
    name: str = "path",
    state=None,
    air=None,
    frequency: float | None = None,
    guidance: str = "cascade",
    planner_config=None,
    policy=None,
):
    """Fly the path from rest at the perch (or from ``state``), in still air or in the
    ``wind.AirSpec`` ``air``, from the wingbeat frequency ``frequency`` (Hz; None: the physics'
    own; ``guidance.frequency_controller``); returns (records, metrics, summary).

    ``guidance``: ``cascade`` (the guidance law alone) or ``predictive`` (``planner``: the
    cascade adjusted every wingbeat by a search over simulated futures, with
    ``planner_config``; from the perch) or ``policy`` (``cosine.policy``: the cascade with the
    residual policy ``policy``, a (PolicySpec, weights) pair).

    On Ctrl-C raises ``sim.SimulationInterrupted`` whose ``summary`` and ``metrics`` describe the
    flight simulated so far (``partial: true``); on a crash ``sim.SimulationCrashed``, the same
    of the flight up to it (``crashed: true``); ``write_track_outputs`` saves either.
    """
    points = paths.validate(points, name)
    gains = gains or G.GuidanceGains()
    fgains = fgains or FollowerGains()
    seconds = seconds or planned_seconds(bird.morph.perch_height, points, air=air)
    if guidance not in GUIDANCE:
        raise ValueError(f"guidance must be one of {GUIDANCE}, got {guidance!r}")
    if guidance == "predictive":
        rest = (eq5, progress, name, state, air, frequency, planner_config)
        return _track_predictive(bird, points, seconds, gains, fgains, *rest)
    ctrl = G.controller(path_follower(points, fgains), gains, eq5)
    ctrl, frequency = G.frequency_controller(bird, ctrl, gains, frequency)
    cstate = (G.init_guidance(), jnp.asarray(0, jnp.int32))
    if guidance == "policy":
        ctrl, cstate = _policy_controller(bird, points, gains, fgains, eq5, frequency, policy)
    if state is None:
        state = sim.init(bird, frequency=frequency)
    elif frequency is not None:
        state = state.replace(freq=jnp.asarray(frequency, state.freq.dtype))
        state = state.replace(freq_cmd=state.freq)
    t0 = time.time()
    try:
        _, _, records = sim.simulate(
            bird,
            state,
            ctrl,
            cstate,
            seconds,
            progress=progress,
            desc=f"track {name}",
            air=None if air is None else air.air(),
        )
    except sim.SimulationInterrupted as e:
        if e.records is not None:
            with interrupts.saving():
                e.metrics, s = _summary(
                    bird, points, e.records, seconds, gains, fgains, name, t0, air
                )
                e.summary = flight.interrupted_summary(e, s)
        raise
    except sim.SimulationCrashed as e:
        if e.records is not None:
            e.metrics, s = _summary(bird, points, e.records, seconds, gains, fgains, name, t0, air)
            e.summary = flight.crashed_summary(e, s)
        raise
    m, summary = _summary(bird, points, records, seconds, gains, fgains, name, t0, air)
    if guidance == "policy":
        summary["guidance"] = "policy"
        summary["policy"] = {"n_params": int(np.size(policy[1])), **policy[0].to_dict()}
        summary["policy"]["wall_s_per_simulated_s"] = summary["wall_time_s"] / seconds
    return records, m, summary


def _policy_controller(bird, points, gains, fgains, eq5, frequency, policy):
    """The ``cosine.policy`` controller over the cascade of these settings, and its state."""
    from mjx_bird.cosine import policy as PL

    if policy is None:
        raise ValueError("guidance 'policy' needs a policy (PolicySpec, weights)")
    if G.varies_frequency(gains):
        raise ValueError("the policy flies a held wingbeat frequency (gains with k_f = 0)")
    spec, weights = policy
    weights = PL.concrete_weights(weights)
    if weights.size != spec.n_params:
        raise ValueError(f"the policy has {weights.size} weights, its spec {spec.n_params}")
    ctrl = PL.PolicyController(path_follower(points, fgains), gains, spec, weights, eq5, frequency)
    return ctrl, PL.init_controller()


def _track_predictive(
    bird, points, seconds, gains, fgains, eq5, progress, name, state, air, frequency, cfg
):
    from mjx_bird.cosine import planner

    if state is not None or eq5 != "range":
        raise ValueError("the predictive guidance flies from the perch with eq5='range'")
    cfg = cfg or planner.PlannerConfig()
    t0 = time.time()
    try:
        records, log = planner.track(
            bird, points, seconds, cfg, gains, fgains, air, progress, frequency=frequency
        )
    except sim.SimulationInterrupted as e:
        if e.records is not None:
            with interrupts.saving():
                e.metrics, s = _summary(
                    bird, points, e.records, seconds, gains, fgains, name, t0, air
                )
                e.summary = flight.interrupted_summary(e, s)
        raise
    except sim.SimulationCrashed as e:
        if e.records is not None:
            e.metrics, s = _summary(bird, points, e.records, seconds, gains, fgains, name, t0, air)
            e.summary = flight.crashed_summary(e, s)
        raise
    flown = float(len(records["time"]) * bird.dt)
    m, summary = _summary(bird, points, records, flown, gains, fgains, name, t0, air)
    improved = log["cost"] < log["cost_cascade"]
    summary["guidance"] = "predictive"
    summary["planner"] = {
        **{k: (list(v) if isinstance(v, tuple) else v) for k, v in cfg.__dict__.items()},
        "wall_s_per_simulated_s": summary["wall_time_s"] / flown,
        "wingbeats_planned": int(len(improved)),
        "wingbeats_adjusted": int(improved.sum()),
    }
    return records, m, summary


def planned_seconds(
    perch_height: float, points: np.ndarray, limit: float | None = None, air=None
) -> float:
    """``flight_time`` of the path, refused (ValueError) beyond ``limit`` (default
    ``flight.MAX_SECONDS``): a longer flight must be asked for with an explicit duration. In
    the ``wind.AirSpec`` ``air`` the cruise is taken as 7.5 m/s less the steady wind speed (the
    ground speed into a headwind of that speed; at least 2.5 m/s)."""
    limit = flight.MAX_SECONDS if limit is None else limit
    v = 7.5
    if air is not None:
        v = max(v - float(np.linalg.norm(np.asarray(air.steady, float))), 2.5)
    t = path_time(perch_height, points, v_cruise=v)
    if t > limit:
        raise ValueError(
            f"the path needs about {t:,.0f} s of flight (at {v:g} m/s), more than {limit:g} s; "
            "shorten it, or give --seconds to fly only its beginning"
        )
    return t


def _summary(bird, points, records, seconds, gains, fgains, name, t0, air=None) -> tuple:
    wall = time.time() - t0
    m = path_metrics(records["time"], records["com"], points)
    summary = {
        "command": "track",
        "path": name,
        "n_points": int(len(points)),
        "seconds": seconds,
        "air": flight.air_summary(air),
        "wall_time_s": wall,
        "mean_error_3d_m": m["mean_error_3d_m"],
        "max_error_3d_m": m["max_error_3d_m"],
        "all_reached_in_order": m["all_reached_in_order"],
        "n_reached": m["n_reached"],
        "stabilisation_time_s": stabilisation_time(
            records["time"], records["com"], points, t_end=float(m["tof_s"][-1])
        ),
        "flight": flight.flight_summary(bird, records),
        "gains": {k: float(v) for k, v in gains.__dict__.items()},
        "follower": {k: float(v) for k, v in fgains.__dict__.items()},
        "versions": runinfo.versions(),
    }
    return m, summary


def write_track_outputs(out, bird, points, records, metrics, summary, finish: bool = True):
    """path.csv, path_points.csv and the flight's files (``flight.write_outputs``) into ``out``
    (a folder name or a ``RunFolder``); returns the RunFolder."""
    folder = out if isinstance(out, RunFolder) else RunFolder(out, "track")
    writers.write_path_csv(folder.file("path.csv"), points)
    writers.write_columns(
        folder.file("path_points.csv"),
        {k: metrics[k] for k in ("path_point", "error_x_m", "error_y_m", "error_z_m", "tof_s")},
    )
    return flight.write_outputs(folder, bird, records, summary, finish=finish)


def via_points(points: np.ndarray, name: str) -> dict:
    """The figures' via points A, B, C: path points 10/40/70 (straight), 20/70/170 (right),
    10/120/150 (left); thirds of the path otherwise."""
    idx = {
        "straight_climb": (10, 40, 70),
        "turn_right": (20, 70, 170),
        "turn_left": (10, 120, 150),
    }.get(name)
    n = len(points)
    if idx is None:
        idx = (max(1, n // 3), max(1, 2 * n // 3), n)
    return {lab: points[min(i, n) - 1] for lab, i in zip("ABC", idx)}


def tracking_before_after(
    bird,
    tuned: dict,
    names: Sequence[str] | None = None,
    generalisation: str = "s_curve",
    progress: bool = False,
) -> list[dict]:
    """``tracking.track`` with the default and the tuned gains on the paper's three paths and
    one path not used for tuning (``paths.generalisation_paths``): one row per (path, gains)."""

    names = list(names or ("straight_climb", "turn_right", "turn_left"))
    jobs = [(n, paths.get_path(n, bird.morph.perch_height)[1], "paper") for n in names]
    if generalisation:
        jobs.append(
            (
                generalisation,
                paths.generalisation_paths(bird.morph.perch_height)[generalisation],
                "generalisation",
            )
        )
    rows = []
    for name, pts, kind in jobs:
        for label, g, f in (("default", None, None), ("tuned", tuned["gains"], tuned["follower"])):
            row = {"path": name, "kind": kind, "gains": label}
            try:
                _, m, s = track(bird, pts, gains=g, fgains=f, progress=progress, name=name)
                row.update(
                    {
                        k: s[k]
                        for k in (
                            "mean_error_3d_m",
                            "max_error_3d_m",
                            "n_reached",
                            "all_reached_in_order",
                            "stabilisation_time_s",
                            "wall_time_s",
                        )
                    },
                    n_points=len(pts),
                    crashed=False,
                )
            except sim.SimulationDiverged as e:
                row.update(crashed=True, reason=str(e), n_points=len(pts))
            rows.append(row)
    return rows


# ----------------------------------------------------------------------------------------------
# The paper's Tables 4-6 beside ours
# ----------------------------------------------------------------------------------------------


def paper_table() -> dict:
    """The paper's Tables 4-6 (packaged data): name -> rows (point, ex, ey, ez, tof)."""
    import csv
    from importlib import resources

    text = resources.files("mjx_bird").joinpath("data/paper_tables.csv").read_text()
    rows = [r for r in csv.reader(line for line in text.splitlines() if not line.startswith("#"))]
    header, body = rows[0], rows[1:]
    out: dict = {}
    for r in body:
        rec = dict(zip(header, r))
        out.setdefault(rec["trajectory"], []).append(
            (
                int(rec["path_point"]),
                float(rec["error_x_m"]),
                float(rec["error_y_m"]),
                float(rec["error_z_m"]),
                float(rec["tof_s"]),
            )
        )
    return out


def compare_with_paper(name: str, metrics: dict) -> list[dict]:
    """Our error and TOF at the paper's tabled path points of ``name``."""
    rows = []
    for k, ex, ey, ez, tof in paper_table().get(name, []):
        rows.append(
            {
                "path_point": k,
                "ours_error_x_m": float(metrics["error_x_m"][k - 1]),
                "ours_error_y_m": float(metrics["error_y_m"][k - 1]),
                "ours_error_z_m": float(metrics["error_z_m"][k - 1]),
                "ours_tof_s": float(metrics["tof_s"][k - 1]),
                "paper_error_x_m": ex,
                "paper_error_y_m": ey,
                "paper_error_z_m": ez,
                "paper_tof_s": tof,
            }
        )
    return rows


def tabled_max_error_3d(rows) -> float | None:
    """The largest 3D error (m) over rows of ``compare_with_paper`` (or of its CSV, whose cells
    are text), NaN rows aside; None if there are none."""
    if not rows:
        return None
    e = [np.sqrt(sum(float(r[f"ours_error_{a}_m"]) ** 2 for a in "xyz")) for r in rows]
    return float(np.nanmax(e))


def tracking_report(
    out_dir: str,
    names=None,
    generalisation: bool = True,
    progress=True,
    plot: bool = True,
    aero: str = "paper",
) -> dict:
    """Fly each path, write its folder, and one report (report.md + report.csv) in out_dir, on
    the aerodynamic model ``aero`` with the vehicle's settings for it (``presets.flight``: its
    wingbeat frequency and guidance gains; ``mjx-bird track --aero``'s)."""
    from mjx_bird import presets
    from mjx_bird.physics import model

    setting = presets.flight("seagull_vehicle", aero)
    bird = model.build(physics=presets.physics("seagull_vehicle", aero)).bird
    jobs = paths.report_paths(bird.morph.perch_height, names, generalisation)
    results, table_rows = {}, []
    for name, pts in jobs:
        rec, m, summary = track(bird, pts, gains=setting.gains, progress=progress, name=name)
        sub = os.path.join(out_dir, name)
        write_track_outputs(sub, bird, pts, rec, m, summary)
        if plot:
            from mjx_bird.viz import plots

            plots.path_3d(
                pts,
                rec["com"],
                os.path.join(sub, "path_3d.png"),
                via_points=via_points(pts, name),
                title=f"{name}: desired vs flown",
            )
        cmp_rows = compare_with_paper(name, m)
        for r in cmp_rows:
            table_rows.append({"trajectory": name, **r})
        tab_max = None
        if cmp_rows:
            tab_max = {ax: max(abs(r[f"ours_error_{ax}_m"]) for r in cmp_rows) for ax in "xyz"}
        results[name] = {
            "n_points": len(pts),
            "mean_error_3d_m": m["mean_error_3d_m"],
            "max_error_3d_m": m["max_error_3d_m"],
            "all_reached_in_order": m["all_reached_in_order"],
            "stabilisation_time_s": summary["stabilisation_time_s"],
            "tof_last_s": float(m["tof_s"][-1]),
            "tabled_max_abs_error_m": tab_max,
            "wall_time_s": summary["wall_time_s"],
            "crashed": False,
        }
    os.makedirs(out_dir, exist_ok=True)
    if table_rows:
        writers.write_dicts(os.path.join(out_dir, "report.csv"), table_rows, "%.5g")
    _write_markdown(os.path.join(out_dir, "report.md"), results, table_rows, aero)
    writers.write_json(os.path.join(out_dir, "report.json"), results)
    return results


PAPER_MAXIMA = {
    "straight_climb": (0.101, 0.080, 0.005),
    "turn_right": (0.026, 0.113, 0.032),
    "turn_left": (0.263, 0.213, 0.005),
}


def _write_markdown(path, results, rows, aero: str = "paper"):
    cmd = "python experiments/tracking.py" + ("" if aero == "paper" else f" --aero {aero}")
    which = "" if aero == "paper" else f" (the {aero} aerodynamic model)"
    lines = [
        "# Path tracking with the cosine generator (Sec. 5.2, Tables 4-6)",
        "",
        f"Produced by `{cmd}`{which}. Errors are mass-centre position at "
        "closest approach minus the path point (m); TOF from release (s).",
        "",
        "| path | points | mean 3D err (m) | max 3D err (m) | all reached in order | "
        "stabilised after (s) | TOF last point (s) | tabled max abs err x/y/z (m) | "
        "paper max x/y/z (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, r in results.items():
        tm = r["tabled_max_abs_error_m"]
        tms = "/".join(f"{tm[a]:.3f}" for a in "xyz") if tm else "-"
        pm = PAPER_MAXIMA.get(name)
        pms = "/".join(f"{v:.3f}" for v in pm) if pm else "-"
        st = r["stabilisation_time_s"]
        lines.append(
            f"| {name} | {r['n_points']} | {r['mean_error_3d_m']:.3f} | "
            f"{r['max_error_3d_m']:.3f} | {r['all_reached_in_order']} | "
            f"{'-' if st is None else f'{st:.1f}'} | {r['tof_last_s']:.1f} | {tms} | {pms} |"
        )
    if rows:
        lines += [
            "",
            "## At the paper's tabled path points",
            "",
            "| path | point | ours x | ours y | ours z | ours TOF | paper x | paper y | "
            "paper z | paper TOF |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            lines.append(
                f"| {r['trajectory']} | {r['path_point']} | {r['ours_error_x_m']:.4f} | "
                f"{r['ours_error_y_m']:.4f} | {r['ours_error_z_m']:.4f} | {r['ours_tof_s']:.1f} | "
                f"{r['paper_error_x_m']:.4f} | {r['paper_error_y_m']:.4f} | "
                f"{r['paper_error_z_m']:.4f} | {r['paper_tof_s']:.0f} |"
            )
    writers.write_text(path, "\n".join(lines) + "\n")
