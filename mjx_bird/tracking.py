"""Path tracking with the cosine generator (Sec. 5.2): path follower, flight and metrics.

Path follower (pure JAX, a reference for ``guidance.command``): it keeps the index of the path
segment the mass centre is on (advancing when the projection passes the segment's end), projects
the mass centre onto it, and aims at the point ``lookahead`` metres further along the path:

- heading psi_ref = direction from the mass centre to the look-ahead point (pure pursuit);
- altitude z_ref  = path altitude at the projection plus ``z_lead`` metres of look-ahead;
- climb rate vz_ref = path slope there times the speed.

Metrics (exactly as written in the CSVs, recomputable from trajectory.csv): for path point k, the
mass-centre sample of closest approach to point k, searched forward from the time of point k-1's
closest approach (point 1 from release); error = that position minus point k; TOF = its time.
A point is "reached" when its closest approach is within ``reach_radius`` (1 m).
"""

from __future__ import annotations

import json
import os
import time

import jax.numpy as jnp
import numpy as np
from flax import struct

from mjx_bird import flight, paths, sim
from mjx_bird.cosine import guidance as G


@struct.dataclass
class FollowerGains:
    lookahead: float = 17.28  # m, pure-pursuit distance along the path
    z_lead: float = 3.0  # m of look-ahead for the altitude reference


def path_follower(points: np.ndarray, fg: FollowerGains | None = None):
    """A stateful reference for ``guidance.controller``; state = segment index (int32)."""
    fg = fg or FollowerGains()
    P = jnp.asarray(points, jnp.float32)
    seg_len = jnp.linalg.norm(P[1:] - P[:-1], axis=1)
    S = jnp.concatenate([jnp.zeros(1), jnp.cumsum(seg_len)])
    nseg = len(points) - 1

    def point_at(s):
        # extrapolate beyond the ends along the first/last segment
        j = jnp.clip(jnp.searchsorted(S, s, side="right") - 1, 0, nseg - 1)
        u = (s - S[j]) / seg_len[j]
        return P[j] + u * (P[j + 1] - P[j]), (P[j + 1] - P[j]) / seg_len[j]

    def ref_fn(bird, state, i):
        com = state.data.subtree_com[bird.trunk_id]
        a, b = P[i], P[i + 1]
        t = jnp.dot(com - a, b - a) / seg_len[i] ** 2
        i = jnp.where((t > 1.0) & (i < nseg - 1), i + 1, i)
        a, b = P[i], P[i + 1]
        t = jnp.clip(jnp.dot(com - a, b - a) / seg_len[i] ** 2, -10.0, 10.0)
        s_c = S[i] + t * seg_len[i]
        target, _ = point_at(s_c + fg.lookahead)
        zt, tang = point_at(s_c + fg.z_lead)
        _, tang_far = point_at(s_c + fg.lookahead)
        psi = jnp.arctan2(target[1] - com[1], target[0] - com[0])
        vel = state.data.qvel[0:3]
        speed = jnp.linalg.norm(vel[:2])
        horiz = jnp.maximum(jnp.linalg.norm(tang[:2]), 1e-3)
        vz = tang[2] / horiz * speed
        # curvature between here and the look-ahead point -> coordinated-turn bank, right-down +
        dpsi = jnp.arctan2(
            tang[0] * tang_far[1] - tang[1] * tang_far[0],
            tang[0] * tang_far[0] + tang[1] * tang_far[1],
        )
        kappa = dpsi / (fg.lookahead - fg.z_lead)
        phi = -jnp.arctan(speed**2 * kappa / bird.physics.gravity)
        return G.Reference(z=zt[2], psi=psi, vz=vz, phi=phi), i

    return ref_fn


def path_metrics(t: np.ndarray, com: np.ndarray, points: np.ndarray, reach_radius: float = 1.0):
    """Per-point closest approach (see module docstring) and the summary figures."""
    start = 0
    rows = []
    for k, p in enumerate(points):
        d = np.linalg.norm(com[start:] - p, axis=1)
        j = start + int(np.argmin(d))
        e = com[j] - p
        rows.append((k + 1, e[0], e[1], e[2], t[j], float(np.linalg.norm(e))))
        start = j
    arr = np.array(rows)
    err3 = arr[:, 5]
    return {
        "path_point": arr[:, 0].astype(int),
        "error_x_m": arr[:, 1],
        "error_y_m": arr[:, 2],
        "error_z_m": arr[:, 3],
        "tof_s": arr[:, 4],
        "error_3d_m": err3,
        "mean_error_3d_m": float(err3.mean()),
        "max_error_3d_m": float(err3.max()),
        "all_reached_in_order": bool(np.all(err3 <= reach_radius)),
        "n_reached": int(np.sum(err3 <= reach_radius)),
        "reach_radius_m": reach_radius,
    }


def distance_to_path(com: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance (m) from each sample to the nearest point of the path polyline."""
    a, b = points[:-1], points[1:]
    ab = b - a
    out = np.empty(len(com))
    for i in range(0, len(com), 2048):
        p = com[i : i + 2048, None, :]
        t = np.clip(np.sum((p - a) * ab, -1) / np.sum(ab * ab, -1), 0.0, 1.0)
        out[i : i + 2048] = np.min(np.linalg.norm(p - (a + t[..., None] * ab), axis=-1), axis=1)
    return out


def stabilisation_time(t, com, points, t_end=None, tol=0.5, every: int = 10):
    """Time after release from which the mass centre stays within tol (m) of the path (until
    ``t_end``, the time of the last point). None if it never settles. Sampled every ``every``
    steps.
    """
    keep = slice(None) if t_end is None else t <= t_end
    t, com = t[keep][::every], com[keep][::every]
    bad = distance_to_path(com, points) > tol
    if not bad.any():
        return float(t[0])
    last = int(np.nonzero(bad)[0][-1])
    return None if last == len(t) - 1 else float(t[last + 1])


def flight_time(bird, points: np.ndarray, v_cruise: float = 7.5, extra_s: float = 8.0) -> float:
    """Simulated time needed to fly the path from the perch at about v_cruise."""
    start = np.array([0.0, 0.0, bird.morph.perch_height])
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
):
    """Fly the path from rest at the perch (or from ``state``); returns (records, metrics, summary)."""
    points = paths.validate(points, name)
    gains = gains or G.GuidanceGains()
    fgains = fgains or FollowerGains()
    seconds = seconds or flight_time(bird, points)
    ctrl = G.controller(path_follower(points, fgains), gains, eq5)
    t0 = time.time()
    cstate = (G.init_guidance(), jnp.asarray(0, jnp.int32))
    _, _, records = flight.simulate(
        bird,
        sim.init(bird) if state is None else state,
        ctrl,
        cstate,
        seconds,
        controller_key=("track", name, points.tobytes(), gains, fgains, eq5),
        progress=progress,
        desc=f"track {name}",
    )
    wall = time.time() - t0
    m = path_metrics(records["time"], records["com"], points)
    summary = {
        "command": "track",
        "path": name,
        "n_points": int(len(points)),
        "seconds": seconds,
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
        "versions": flight.versions(),
    }
    return records, m, summary


def write_track_outputs(out_dir, bird, points, records, metrics, summary):
    os.makedirs(out_dir, exist_ok=True)
    paths.save_csv(os.path.join(out_dir, "path.csv"), points)
    flight.write_csv(
        os.path.join(out_dir, "path_points.csv"),
        {k: metrics[k] for k in ("path_point", "error_x_m", "error_y_m", "error_z_m", "tof_s")},
    )
    flight.write_outputs(out_dir, bird, records, summary)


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


def summary_json(summary) -> str:
    return json.dumps(summary, indent=2, default=float)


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


def tracking_report(
    out_dir: str, names=None, generalisation: bool = True, progress=True, plot: bool = True
) -> dict:
    """Fly each path, write its folder, and one report (report.md + report.csv) in out_dir."""
    from mjx_bird import model

    c = model.build()
    bird = c.bird
    names = list(names or paths.BUILTIN)
    jobs = [(n, paths.get_path(n, bird.morph.perch_height)[1]) for n in names]
    if generalisation:
        jobs += list(paths.generalisation_paths(bird.morph.perch_height).items())
    results, table_rows = {}, []
    for name, pts in jobs:
        rec, m, summary = track(bird, pts, progress=progress, name=name)
        sub = os.path.join(out_dir, name)
        write_track_outputs(sub, bird, pts, rec, m, summary)
        if plot:
            from mjx_bird import plots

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
        _write_table_csv(os.path.join(out_dir, "report.csv"), table_rows)
    _write_markdown(os.path.join(out_dir, "report.md"), results, table_rows)
    with open(os.path.join(out_dir, "report.json"), "w") as f:
        json.dump(results, f, indent=2, default=float)
    return results


def _write_table_csv(path, rows):
    import csv

    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.5g}" if isinstance(v, float) else v) for k, v in r.items()})


PAPER_MAXIMA = {
    "straight_climb": (0.101, 0.080, 0.005),
    "turn_right": (0.026, 0.113, 0.032),
    "turn_left": (0.263, 0.213, 0.005),
}


def _write_markdown(path, results, rows):
    lines = [
        "# Path tracking with the cosine generator (Sec. 5.2, Tables 4-6)",
        "",
        "Produced by `python experiments/tracking.py`. Errors are mass-centre position at "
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
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")
