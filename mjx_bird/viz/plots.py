"""Figures of a flight: paths (Figs. 15-18), time series, joint angles over a wingbeat (Fig. 5),
the aerodynamic coefficients (Fig. 7) and per-surface forces. The GA's and the studies' figures
are in ``mjx_bird.viz.ga_plots``; what the figures share in ``mjx_bird.viz.figures``.

Each function writes one PNG and returns its path. Figures are drawn with matplotlib's
object-oriented API on the Agg canvas (no pyplot, no global backend switch), so they work
headless and from threads. Angles are shown in degrees, everything else in SI units.

``rec`` arguments take a record dict (``record.load_record``), a record path or folder, or a
``(rec, mj_model)`` pair.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from mjx_bird.physics.constants import JOINT_NAMES, ROOT_JOINT, SITE_NAMES, SURFACES, TAIL_JOINTS
from mjx_bird.viz.figures import (
    as_record,
    continuous_rpy,
    default_model,
    euler_rpy_np,
    new_figure,
    save_figure,
    shade_upstroke,
    wingbeat_axis,
)

# The GA's figures, by their old names here: ``mjx_bird.cli`` (render, optimize) draws them
# through this module.
from mjx_bird.viz.ga_plots import error_vs_evaluations, ga_fitness  # noqa: F401
from mjx_bird.viz.wingbeats import pick_wingbeat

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
    rec, mj = as_record(rec, mj_model)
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
    rec, mj = as_record(rec, mj_model)
    mj = mj if mj is not None else default_model()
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
        shade_upstroke(ax)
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
        wingbeat_axis(ax, label=(r == nrow - 1) or (c == 2 and n == TAIL_JOINTS[-1]))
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
    rec, mj = as_record(rec, mj_model)
    mj = mj if mj is not None else default_model()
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
        shade_upstroke(ax)
        for c, i in zip(colors, idx, strict=False):
            ax.plot(th, mag[:, i], color=c, lw=1.6, label=SURFACES[i])
        ax.set_title(title, fontsize=11)
        ax.set_ylabel("|F| (N)")
        ax.legend(fontsize=8.5, loc="upper right")
        ax.grid(alpha=0.3)
    ax = axes[3]
    shade_upstroke(ax)
    ax.plot(th, total[:, 0], color="tab:purple", lw=1.6, label="$F_x$ (world x)")
    ax.plot(th, total[:, 2], color="tab:brown", lw=1.6, label="$F_z$ (up)")
    ax.axhline(weight, color="k", ls="--", lw=1, label=f"weight {weight:.1f} N")
    ax.axhline(0, color="0.6", lw=0.8)
    ax.set_title("total aerodynamic force", fontsize=11)
    ax.set_ylabel("N")
    ax.legend(fontsize=8.5, loc="upper right")
    ax.grid(alpha=0.3)
    for ax in axes[2:]:
        wingbeat_axis(ax)
    t = np.asarray(rec.get("time", np.arange(len(theta))), float)
    note = "" if complete else " (no complete wingbeat: whole record)"
    fig.suptitle(
        f"Aerodynamic force per surface, wingbeat at t = {t[a]:.2f}-{t[b - 1]:.2f} s"
        f"{note}  (shaded: up-stroke)",
        fontsize=12,
    )
    fig.subplots_adjust(left=0.07, right=0.98, top=0.91, bottom=0.08, hspace=0.22, wspace=0.18)
    return save_figure(fig, out)
