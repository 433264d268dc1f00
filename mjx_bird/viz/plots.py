"""Figures of a flight: paths (Figs. 15-18), time series, joint angles over a wingbeat (Fig. 5),
the aerodynamic coefficients (Fig. 7), per-surface forces and GA convergence.

Each function writes one PNG and returns its path. Figures are drawn with matplotlib's
object-oriented API on the Agg canvas (no pyplot, no global backend switch), so they work
headless and from threads. Angles are shown in degrees, everything else in SI units.

``rec`` arguments take a record dict (``record.load_record``), a record path or folder, or a
``(rec, mj_model)`` pair.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjx_bird.io import writers
from mjx_bird.physics.constants import JOINT_NAMES, ROOT_JOINT, SITE_NAMES, SURFACES, TAIL_JOINTS
from mjx_bird.viz.render import pick_wingbeat

_DPI = 130
_UPSTROKE = (90.0, 270.0)  # Eq. (4): bottom of the down-stroke at 90 deg, top at 270 deg


def new_figure(w_in: float, h_in: float) -> Figure:
    fig = Figure(figsize=(w_in, h_in), dpi=_DPI, facecolor="white")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, out: str) -> str:
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with writers.atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=_DPI, facecolor="white")
    return out


def _as_record(rec, mj_model=None):
    """(rec dict, MjModel or None) from a dict, a path/folder or a (rec, mj) pair."""
    if isinstance(rec, (str, os.PathLike)):
        from mjx_bird.io.record import load_record

        rec, mj = load_record(os.fspath(rec))
        return rec, mj_model if mj_model is not None else mj
    if isinstance(rec, tuple):
        rec, mj = rec
        return dict(rec), mj_model if mj_model is not None else mj
    return dict(rec), mj_model


def _default_model() -> mujoco.MjModel:
    from mjx_bird.physics.model import build_mjcf

    return mujoco.MjModel.from_xml_string(build_mjcf())


def euler_rpy_np(quat: np.ndarray) -> np.ndarray:
    """NumPy twin of ``frames.euler_rpy``: (roll, pitch, yaw), rad, of quaternions (w, x, y, z)."""
    q = np.asarray(quat, float)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = -np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw], axis=-1)


def continuous_rpy(rpy: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (n, 3) rad made continuous in time, through the pitch = +/-90 deg gimbal.

    (r, p, y) and (r + pi, pi - p, y + pi) are the same attitude; at each sample we keep the
    equivalent triple (each angle shifted by whole turns) nearest to the previous one. A loop
    then shows as pitch running past 90 deg instead of roll and yaw jumping by 180 deg.
    """
    rpy = np.asarray(rpy, float).reshape(-1, 3)
    out = np.empty_like(rpy)
    if len(rpy) == 0:
        return out
    out[0] = rpy[0]
    two_pi = 2 * math.pi
    for i in range(1, len(rpy)):
        r, p, y = rpy[i]
        best, dist = None, np.inf
        for c in (np.array([r, p, y]), np.array([r + math.pi, math.pi - p, y + math.pi])):
            c = c + two_pi * np.round((out[i - 1] - c) / two_pi)
            dd = float(np.sum((c - out[i - 1]) ** 2))
            if dd < dist:
                best, dist = c, dd
        out[i] = best
    return out


def _shade_upstroke(ax) -> None:
    ax.axvspan(*_UPSTROKE, color="0.92", zorder=0, lw=0)


def _wingbeat_axis(ax, label: bool = True) -> None:
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 90))
    if label:
        ax.set_xlabel("wingbeat angle \u0398 (deg)")


# ----------------------------------------------------------------------------------------------
# Paths, Figs. 15-18
# ----------------------------------------------------------------------------------------------


def path_3d(
    desired_xyz,
    flown_xyz,
    out: str,
    via_points: dict | None = None,
    title: str = "Desired and flown path of the mass centre",
) -> str:
    """Desired (dashed blue) vs flown (red) mass-centre path in 3D, with a top view beside it.

    ``desired_xyz`` (N, 3) m or None, ``flown_xyz`` (M, 3) m, ``via_points`` {label: (x, y, z)}
    (the A, B, C of Figs. 15-17). x and y share a scale unless the track is nearly straight.
    """
    flown = np.asarray(flown_xyz, float).reshape(-1, 3)
    des = None if desired_xyz is None else np.asarray(desired_xyz, float).reshape(-1, 3)
    via = {k: np.asarray(v, float).reshape(3) for k, v in (via_points or {}).items()}
    fig = new_figure(12.0, 5.6)
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    top = fig.add_subplot(1, 2, 2)
    if des is not None:
        ax.plot(*des.T, "--", color="tab:blue", lw=1.6, label="desired")
        top.plot(des[:, 0], des[:, 1], "--", color="tab:blue", lw=1.6, label="desired")
    ax.plot(*flown.T, color="tab:red", lw=1.8, label="flown")
    top.plot(flown[:, 0], flown[:, 1], color="tab:red", lw=1.8, label="flown")
    ax.scatter(*flown[0], color="k", s=25, marker="o", label="start")
    top.scatter(*flown[0, :2], color="k", s=25, marker="o", label="start", zorder=5)
    for k, p in via.items():
        ax.scatter(*p, color="tab:green", s=45, marker="^", depthshade=False)
        ax.text(*p, f"  {k}", color="darkgreen", fontsize=12, weight="bold")
        top.scatter(*p[:2], color="tab:green", s=45, marker="^", zorder=6)
        top.annotate(
            k,
            p[:2],
            xytext=(5, 5),
            textcoords="offset points",
            color="darkgreen",
            fontsize=12,
            weight="bold",
        )
    pts = flown if des is None else np.vstack([flown, des])
    if via:
        pts = np.vstack([pts, np.stack(list(via.values()))])
    lo, hi = pts.min(0), pts.max(0)
    span = np.maximum(hi - lo, 1e-6)
    c = (lo + hi) / 2
    # Equal x-y scale, so turns keep their shape; but a nearly straight track (lateral extent
    # under 10 % of the longer one) gets its own lateral scale, or its drift would be invisible.
    # Altitude always has its own scale (metres of climb over tens of metres of track).
    equal_xy = min(span[0], span[1]) >= 0.1 * max(span[0], span[1])
    if equal_xy:
        r = max(span[0], span[1]) / 2 * 1.05 + 0.1
        rx = ry = r
    else:
        rx, ry = span[0] / 2 * 1.05 + 0.1, span[1] / 2 * 1.3 + 0.05
    ax.set_xlim(c[0] - rx, c[0] + rx)
    ax.set_ylim(c[1] - ry, c[1] + ry)
    ax.set_zlim(lo[2] - 0.05 * span[2] - 0.05, hi[2] + 0.05 * span[2] + 0.05)
    ax.set_box_aspect((1, 1, 0.55))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    ax.view_init(elev=22, azim=-60)
    ax.legend(loc="upper left", fontsize=9)
    ax.set_title("3D", fontsize=11)
    if equal_xy:
        top.set_aspect("equal", adjustable="datalim")
    else:
        top.set_ylim(c[1] - ry, c[1] + ry)
    top.set_xlabel("x (m)")
    top.set_ylabel("y (m)")
    top.grid(alpha=0.3)
    top.set_title("top view" + ("" if equal_xy else " (y scale exaggerated)"), fontsize=11)
    fig.suptitle(title, fontsize=13)
    fig.subplots_adjust(left=0.02, right=0.98, top=0.88, bottom=0.1, wspace=0.15)
    return save_figure(fig, out)


# ----------------------------------------------------------------------------------------------
# Time series
# ----------------------------------------------------------------------------------------------


def _root_qpos(mj) -> int:
    if mj is None:
        return 0  # build_mjcf puts the free joint first
    j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    return int(mj.jnt_qposadr[j]) if j >= 0 else -1


def time_series(rec, out: str, mj_model=None) -> str:
    """Mass-centre position (m) and trunk attitude (roll, pitch, yaw in deg) vs time (s)."""
    rec, mj = _as_record(rec, mj_model)
    t = np.asarray(rec["time"], float)
    qpos = np.asarray(rec["qpos"], float)
    adr = _root_qpos(mj)
    if adr < 0 or qpos.shape[1] < adr + 7:
        raise ValueError("time_series needs a free-flying record (a 'root' free joint)")
    com = np.asarray(rec["com"], float) if "com" in rec else qpos[:, adr : adr + 3]
    rpy = np.degrees(continuous_rpy(euler_rpy_np(qpos[:, adr + 3 : adr + 7])))
    fig = new_figure(10.0, 8.6)
    axes = fig.subplots(4, 1, sharex=True, gridspec_kw={"height_ratios": (1.0, 1.0, 1.0, 1.6)})
    # One panel per coordinate: tens of metres of track would flatten centimetres of drift.
    for ax, i, col in zip(axes[:3], range(3), ("tab:blue", "tab:orange", "tab:green"), strict=True):
        ax.plot(t, com[:, i], color=col, lw=1.4)
        ax.set_ylabel(f"{'xyz'[i]} (m)")
        ax.grid(alpha=0.3)
    axes[0].set_title("Mass-centre position and attitude", fontsize=12)
    ax2 = axes[3]
    att = zip(("roll", "pitch", "yaw"), ("tab:purple", "tab:red", "tab:gray"), strict=True)
    for i, (lab, col) in enumerate(att):
        ax2.plot(t, rpy[:, i], color=col, label=lab, lw=1.3)
    ax2.set_ylabel("attitude (deg)")
    ax2.set_title(
        "ZYX Euler angles, kept continuous through pitch = \u00b190\u00b0",
        fontsize=8.5,
        color="0.35",
        loc="right",
        pad=3,
    )
    ax2.set_xlabel("time (s)")
    ax2.legend(ncol=3, fontsize=9, loc="best")
    ax2.grid(alpha=0.3)
    fig.subplots_adjust(left=0.09, right=0.98, top=0.95, bottom=0.07, hspace=0.14)
    return save_figure(fig, out)


# ----------------------------------------------------------------------------------------------
# Joint angles over a wingbeat, Fig. 5
# ----------------------------------------------------------------------------------------------


def _panel_layout(names) -> tuple[int, int, list[tuple[int, int]]]:
    if all(n in JOINT_NAMES for n in names):
        # Fig. 5's arrangement: one row per joint kind, right wing | left wing | tail.
        cells = []
        for n in names:
            i = JOINT_NAMES.index(n)
            cells.append((i % 6, 0) if i < 6 else (i - 6, 1) if i < 12 else (i - 12, 2))
        nrow = max(r for r, _ in cells) + 1
        return nrow, 3, cells
    ncol = 3
    return math.ceil(len(names) / ncol), ncol, [(i // ncol, i % ncol) for i in range(len(names))]


def joints_wingbeat(
    rec, out: str, names=JOINT_NAMES, wingbeat: int | None = None, mj_model=None
) -> str:
    """Joint angle q (solid) vs its target q_d (dashed) over one wingbeat (default the last
    complete one) against the wingbeat angle, one panel per joint; the model's joint ranges
    (``jnt_range``: the mechanical stops, u_min/u_max widened by ``Morphology.stop_margin``) as
    grey dotted lines, the up-stroke (90-270 deg) shaded."""
    rec, mj = _as_record(rec, mj_model)
    mj = mj if mj is not None else _default_model()
    theta = np.asarray(rec["theta"], float)
    a, b, complete = pick_wingbeat(theta, wingbeat)
    th = np.degrees(np.mod(theta[a:b], 2 * math.pi))
    order = np.argsort(th, kind="stable")
    th = th[order]
    qpos = np.asarray(rec["qpos"], float)[a:b][order]
    q_d = np.asarray(rec["q_d"], float)[a:b][order] if "q_d" in rec else None
    nrow, ncol, cells = _panel_layout(list(names))
    fig = new_figure(11.0, 1.85 * nrow + 0.9)
    axes = fig.subplots(nrow, ncol, squeeze=False)
    used = set(cells)
    for r in range(nrow):
        for c in range(ncol):
            if (r, c) not in used:
                axes[r, c].set_axis_off()
    for n, (r, c) in zip(names, cells, strict=True):
        ax = axes[r, c]
        j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)
        if j < 0:
            raise ValueError(f"model has no joint {n!r}")
        _shade_upstroke(ax)
        lo, hi = np.degrees(mj.jnt_range[j])
        ax.axhline(lo, color="0.45", ls=":", lw=1.0)
        ax.axhline(hi, color="0.45", ls=":", lw=1.0)
        q = np.degrees(qpos[:, mj.jnt_qposadr[j]])
        ax.plot(th, q, color="tab:blue", lw=1.5, label="q")
        ylo, yhi = min(lo, q.min()), max(hi, q.max())
        if q_d is not None and n in JOINT_NAMES:
            qd = np.degrees(q_d[:, JOINT_NAMES.index(n)])
            ax.plot(th, qd, "--", color="tab:red", lw=1.2, label="q_d")
            ylo, yhi = min(ylo, qd.min()), max(yhi, qd.max())
        num = JOINT_NAMES.index(n) + 1 if n in JOINT_NAMES else ""
        ax.set_title(f"{num}  {n}", fontsize=9.5, pad=3)
        pad = 0.08 * max(yhi - ylo, 1.0)
        ax.set_ylim(ylo - pad, yhi + pad)
        _wingbeat_axis(ax, label=(r == nrow - 1) or (c == 2 and n == TAIL_JOINTS[-1]))
        ax.tick_params(labelsize=8)
        if c == 0:
            ax.set_ylabel("deg", fontsize=8)
    # Legend in a spare cell if there is one.
    spare = [(r, c) for r in range(nrow) for c in range(ncol) if (r, c) not in used]
    h, lab = axes[cells[0]].get_legend_handles_labels()
    h += [axes[cells[0]].axhline(np.nan, color="0.45", ls=":", lw=1.0)]
    lab += ["joint range (model jnt_range)"]
    import matplotlib.patches as mpatches

    h += [mpatches.Patch(color="0.92")]
    lab += ["up-stroke"]
    if spare:
        sa = axes[spare[0]]
        sa.legend(h, lab, loc="center", fontsize=10, frameon=False)
    else:
        fig.legend(h, lab, loc="lower center", ncol=4, fontsize=9)
    t = np.asarray(rec.get("time", np.arange(len(theta))), float)
    note = "" if complete else " (no complete wingbeat: whole record)"
    fig.suptitle(
        f"Joint angles over the wingbeat at t = {t[a]:.2f}-{t[b - 1]:.2f} s{note}", fontsize=12
    )
    fig.subplots_adjust(
        left=0.07,
        right=0.98,
        top=1 - 0.55 / (1.85 * nrow + 0.9),
        bottom=0.06,
        hspace=0.55,
        wspace=0.22,
    )
    return save_figure(fig, out)


# ----------------------------------------------------------------------------------------------
# Aerodynamics
# ----------------------------------------------------------------------------------------------


def coefficients(out: str) -> str:
    """c_l(alpha) and c_d(alpha) of ``aero`` (PCHIP) with Fig. 7's control points marked."""
    from mjx_bird.physics.aero import paper as aero

    alpha = np.linspace(-90.0, 90.0, 721)
    cl = np.asarray(aero.lift_coefficient(np.radians(alpha)))
    cd = np.asarray(aero.drag_coefficient(np.radians(alpha)))
    fig = new_figure(8.0, 4.8)
    ax = fig.subplots()
    ax.axhline(0, color="0.6", lw=0.8)
    ax.axvline(0, color="0.6", lw=0.8)
    ax.plot(alpha, cl, color="tab:blue", lw=2, label="$c_l$ (lift)")
    ax.plot(alpha, cd, color="tab:red", lw=2, label="$c_d$ (drag)")
    lp, dp = np.array(aero.LIFT_POINTS), np.array(aero.DRAG_POINTS)
    ax.plot(
        lp[:, 0],
        lp[:, 1],
        "o",
        mfc="white",
        mec="tab:blue",
        mew=1.8,
        ms=7,
        label="lift control points",
    )
    ax.plot(
        dp[:, 0],
        dp[:, 1],
        "s",
        mfc="white",
        mec="tab:red",
        mew=1.8,
        ms=7,
        label="drag control points",
    )
    for x, y in lp:
        right = x < 90  # label to the right of the point, except at the right edge
        ax.annotate(
            f"({x:g}, {y:g})",
            (x, y),
            xytext=(8 if right else -8, -14 if y > 0 else 8),
            textcoords="offset points",
            fontsize=8,
            color="tab:blue",
            ha="left" if right else "right",
        )
    for x, y in dp:
        ax.annotate(
            f"({x:g}, {y:g})",
            (x, y),
            xytext=(-8 if x > 0 else 8, 8 if x else -14),
            textcoords="offset points",
            fontsize=8,
            color="tab:red",
            ha="right" if x > 0 else "left",
        )
    ax.set_xlim(-95, 95)
    ax.set_ylim(-1.45, 2.3)
    ax.set_xticks(range(-90, 91, 30))
    ax.set_xlabel("angle of attack \u03b1 (deg)")
    ax.set_ylabel("coefficient")
    ax.set_title(
        "Lift and drag coefficients (Fig. 7), shape-preserving cubic through the control points",
        fontsize=10.5,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=9, loc="lower right")
    fig.subplots_adjust(left=0.1, right=0.97, top=0.91, bottom=0.12)
    return save_figure(fig, out)


def surface_forces(rec: dict, mj_model) -> np.ndarray:
    """(n, 9, 3) aerodynamic force (N, world frame) per surface from the recorded
    ``xfrc_applied`` rows of the bodies carrying the ``aero_<surface>`` sites."""
    x = np.asarray(rec["xfrc_applied"], float)
    out = []
    for name in SITE_NAMES:
        s = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, name)
        if s < 0:
            raise ValueError(f"model has no site {name!r}")
        out.append(x[:, mj_model.site_bodyid[s], :3])
    return np.stack(out, axis=1)


def aero_per_surface(rec, mj_model, out: str, wingbeat: int | None = None) -> str:
    """|F_aero| per surface (N) over one wingbeat (default the last complete one) vs wingbeat
    angle: right wing, left wing, tail, and the total force's forward and vertical components
    against the weight."""
    rec, mj = _as_record(rec, mj_model)
    mj = mj if mj is not None else _default_model()
    theta = np.asarray(rec["theta"], float)
    a, b, complete = pick_wingbeat(theta, wingbeat)
    th = np.degrees(np.mod(theta[a:b], 2 * math.pi))
    order = np.argsort(th, kind="stable")
    th = th[order]
    F = surface_forces(rec, mj)[a:b][order]
    mag = np.linalg.norm(F, axis=-1)
    total = F.sum(axis=1)
    weight = float(np.sum(mj.body_mass)) * float(-mj.opt.gravity[2])
    fig = new_figure(12.0, 7.5)
    axes = fig.subplots(2, 2, sharex=True).ravel()
    colors = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    groups = (("right wing", range(0, 4)), ("left wing", range(4, 8)), ("tail", range(8, 9)))
    for ax, (title, idx) in zip(axes, groups, strict=False):  # axes[3]: totals
        _shade_upstroke(ax)
        for c, i in zip(colors, idx, strict=False):
            ax.plot(th, mag[:, i], color=c, lw=1.6, label=SURFACES[i])
        ax.set_title(title, fontsize=11)
        ax.set_ylabel("|F| (N)")
        ax.legend(fontsize=8.5, loc="upper right")
        ax.grid(alpha=0.3)
    ax = axes[3]
    _shade_upstroke(ax)
    ax.plot(th, total[:, 0], color="tab:purple", lw=1.6, label="$F_x$ (world x)")
    ax.plot(th, total[:, 2], color="tab:brown", lw=1.6, label="$F_z$ (up)")
    ax.axhline(weight, color="k", ls="--", lw=1, label=f"weight {weight:.1f} N")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_title("total aerodynamic force", fontsize=11)
    ax.set_ylabel("N")
    ax.legend(fontsize=8.5, loc="upper right")
    ax.grid(alpha=0.3)
    for ax in axes[2:]:
        _wingbeat_axis(ax)
    t = np.asarray(rec.get("time", np.arange(len(theta))), float)
    note = "" if complete else " (no complete wingbeat: whole record)"
    fig.suptitle(
        f"Aerodynamic force per surface, wingbeat at t = {t[a]:.2f}-{t[b - 1]:.2f} s"
        f"{note}  (shaded: up-stroke)",
        fontsize=12,
    )
    fig.subplots_adjust(left=0.07, right=0.98, top=0.91, bottom=0.08, hspace=0.22, wspace=0.18)
    return save_figure(fig, out)


# ----------------------------------------------------------------------------------------------
# GA
# ----------------------------------------------------------------------------------------------

_DEG_COLS = ("degree", "deg", "theta_deg", "theta", "wingbeat_angle")
_FIT_COLS = ("best_fitness", "best", "fitness", "mse", "error")
_GEN_COLS = ("generation", "gen")


def _load_ga(csv_or_array):
    """(degrees (D,), best (D,), history (D, G) or None) from an array or a CSV file.

    Arrays: (D,) best per degree; (D, G) best so far per generation for each degree. CSV: with a
    header naming a degree column and a fitness column (and optionally a generation column, long
    format; a GA run's ``per_degree.csv`` reads as degree, best_fitness_m2), or
    plain numbers: one column (best per degree) or two (degree, best).
    """
    if isinstance(csv_or_array, (str, os.PathLike)):
        path = os.fspath(csv_or_array)
        with open(path) as f:
            first = f.readline()
        has_header = any(
            ch.isalpha()
            for ch in first.replace("e-", "")
            .replace("e+", "")
            .replace("nan", "")
            .replace("inf", "")
        )
        if has_header:
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
            cols = {n.lower(): n for n in data.dtype.names}
            dcol = next((cols[c] for c in _DEG_COLS if c in cols), None)
            fcol = next((cols[c] for c in _FIT_COLS if c in cols), None)
            if fcol is None:  # e.g. a GA run's per_degree.csv: best_fitness_m2
                fcol = next((cols[c] for c in cols if "fitness" in c), None)
            gcol = next((cols[c] for c in _GEN_COLS if c in cols), None)
            if fcol is None:
                raise ValueError(f"{path}: no fitness column (one of {_FIT_COLS})")
            fit = np.atleast_1d(data[fcol])
            deg = np.atleast_1d(data[dcol]) if dcol else np.arange(len(fit), dtype=float)
            if gcol is None:
                return deg, fit, None
            gen = np.atleast_1d(data[gcol]).astype(int)
            degs = np.unique(deg)
            G = gen.max() - gen.min() + 1
            hist = np.full((len(degs), G), np.nan)
            for d_, g_, f_ in zip(deg, gen - gen.min(), fit, strict=True):
                hist[np.searchsorted(degs, d_), g_] = f_
            hist = np.fmin.accumulate(np.where(np.isnan(hist), np.inf, hist), axis=1)
            return degs, hist.min(axis=1), hist
        arr = np.atleast_1d(np.loadtxt(path, delimiter=","))
        if arr.ndim == 2 and arr.shape[1] >= 2:
            return arr[:, 0], arr[:, 1], None
        arr = arr.reshape(-1)
        return np.arange(len(arr), dtype=float), arr, None
    arr = np.asarray(csv_or_array, float)
    if arr.ndim == 1:
        return np.arange(len(arr), dtype=float), arr, None
    if arr.ndim == 2:
        hist = np.fmin.accumulate(np.where(np.isnan(arr), np.inf, arr), axis=1)
        return np.arange(arr.shape[0], dtype=float), hist[:, -1], hist
    raise ValueError(
        f"GA fitness array must be (degrees,) or (degrees, generations), got {arr.shape}"
    )


def ga_fitness(csv_or_array, out: str) -> str:
    """GA best fitness (minimised: mean squared position error, m^2) per degree of wingbeat
    angle, log y; with a per-generation history, convergence curves of some degrees beside it."""
    deg, best, hist = _load_ga(csv_or_array)
    floor = 1e-12
    fig = new_figure(12.0 if hist is not None else 8.0, 4.6)
    axes = fig.subplots(1, 2 if hist is not None else 1, squeeze=False)[0]
    ax = axes[0]
    ok = np.isfinite(best)
    ax.semilogy(deg[ok], np.maximum(best[ok], floor), color="tab:blue", lw=1.4, marker=".", ms=3)
    ax.set_xlabel("wingbeat angle \u0398 (deg)")
    ax.set_ylabel("best fitness (MSE, m$^2$)")
    ax.set_title("GA best fitness per degree", fontsize=11)
    ax.grid(alpha=0.3, which="both")
    if len(deg) > 1 and 45 < deg.max() <= 360:
        ax.set_xlim(0, 360)
        ax.set_xticks(range(0, 361, 45))
    if hist is not None:
        ax2 = axes[1]
        pick = np.unique(np.linspace(0, len(deg) - 1, min(8, len(deg))).round().astype(int))
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        for n, i in enumerate(pick):
            h = hist[i]
            g = np.flatnonzero(np.isfinite(h))
            ax2.semilogy(
                g,
                np.maximum(h[g], floor),
                color=cmap(n / max(len(pick) - 1, 1)),
                lw=1.3,
                label=f"\u0398 = {deg[i]:g}\u00b0",
            )
        ax2.set_xlabel("generation")
        ax2.set_ylabel("best fitness so far")
        ax2.set_title("convergence", fontsize=11)
        ax2.grid(alpha=0.3, which="both")
        ax2.legend(fontsize=8, ncol=2)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.13, wspace=0.25)
    return save_figure(fig, out)


def error_vs_evaluations(out: str, curves, title: str = "") -> str:
    """RMS position error (m, sqrt of the best loss so far) against evaluations, log-log, one
    line per method. ``curves``: (label, evaluations, best loss m^2, note, degrees done) each; a
    single point is a marker, an "x" where the method diverged (``note``)."""
    fig = Figure(figsize=(8.5, 7.0), facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for label, evals, best, note, n_done in curves:
        x = np.asarray(evals, float)
        y = np.sqrt(np.maximum(np.asarray(best, float), 1e-30))
        if len(x) > 1:
            ax.loglog(x, y, "-", label=label)
        elif note:
            ax.loglog(
                x,
                y,
                "x",
                ms=9,
                mew=2,
                label=f"{label}: diverged after {n_done} deg (RMS over those)",
            )
        else:
            ax.loglog(x, y, "o", ms=8, label=label)
    ax.set(
        xlabel="evaluations (vehicle advanced one degree)",
        ylabel="RMS position error over the wingbeat (m), best so far",
        title=title,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    path = os.path.join(out, "error_vs_evaluations.png")
    with writers.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def ga_trajectory(out_dir: str, ga, ref, fitness, title: str = "") -> str:
    """A GA run beside its reference: side and top views of the mass centre (m), the distance
    between them per degree and the best fitness per degree (m^2). ``ga``/``ref`` (n, 3);
    writes ``out_dir/trajectory.png``."""
    ga, ref, fitness = np.asarray(ga), np.asarray(ref), np.asarray(fitness)
    deg = np.arange(len(ga))
    fig = new_figure(11.0, 8.0)
    ax = fig.subplots(2, 2)
    ax[0, 0].plot(ref[:, 0], ref[:, 2], label="reference (desired)", lw=2)
    ax[0, 0].plot(ga[:, 0], ga[:, 2], "--", label="GA")
    ax[0, 0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0, 0].legend()
    ax[0, 1].plot(ref[:, 0], ref[:, 1], lw=2)
    ax[0, 1].plot(ga[:, 0], ga[:, 1], "--")
    ax[0, 1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    ax[1, 0].semilogy(deg, np.maximum(np.linalg.norm(ga - ref, axis=1), 1e-12))
    ax[1, 0].set(xlabel="degree of wingbeat", ylabel="|GA - reference| (m)", title="position error")
    ax[1, 1].semilogy(deg, np.maximum(fitness, 1e-20))
    ax[1, 1].set(xlabel="degree of wingbeat", ylabel="best fitness (m^2)", title="per-degree best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, os.path.join(out_dir, "trajectory.png"))


def ga_comparison(out_dir: str, rows: list[dict], highlight: str | None = None) -> list[str]:
    """Figures of the GA-vs-cosine comparison (``ga_runs.load_run`` rows): the highlighted
    (default: most accurate) run against the reference, side and top views; every run's error
    per degree; max error against cost in simulated degrees. Returns the paths."""
    best = next((r for r in rows if r["case"] == highlight), None) or min(
        rows, key=lambda r: r["max_error_m"]
    )
    t = best["trajectory"]  # degree, time, reference xyz, GA xyz, error
    fig = new_figure(12.0, 4.2)
    ax = fig.subplots(1, 2)
    ax[0].plot(t[:, 2], t[:, 4], lw=3, alpha=0.5, label="reference (cosine + guidance)")
    ax[0].plot(t[:, 5], t[:, 7], "--", label=f"GA ({best['case']})")
    ax[0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0].legend()
    ax[1].plot(t[:, 2], t[:, 3], lw=3, alpha=0.5)
    ax[1].plot(t[:, 5], t[:, 6], "--")
    ax[1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    fig.tight_layout()
    paths = [save_figure(fig, os.path.join(out_dir, "ga_vs_reference.png"))]

    fig = new_figure(9.0, 4.5)
    ax = fig.subplots()
    for r in rows:
        tr = r["trajectory"]
        ax.semilogy(tr[:, 0], np.maximum(tr[:, 8], 1e-6), lw=1, label=r["case"])
    ax.set(
        xlabel="degree since the start",
        ylabel="|GA - reference| (m)",
        title="position error per degree",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(save_figure(fig, os.path.join(out_dir, "error_per_degree.png")))

    fig = new_figure(7.5, 4.8)
    ax = fig.subplots()
    for r in rows:
        ax.loglog(r["simulated_degrees"], r["max_error_m"], "o")
        ax.annotate(r["case"], (r["simulated_degrees"], r["max_error_m"]), fontsize=7)
    ax.set(
        xlabel="cost (simulated degrees)",
        ylabel="max error over every degree (m)",
        title="GA error against cost (cosine: 360 degrees per wingbeat, error 0)",
    )
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    paths.append(save_figure(fig, os.path.join(out_dir, "error_vs_cost.png")))
    return paths
