"""What every figure of ``mjx_bird.viz`` shares: the Agg figure and its atomic save, a record
argument read as (rec, model), the default model, the attitude angles of a record (NumPy) and the
wingbeat-angle axis with the up-stroke shaded.

Figures are drawn with matplotlib's object-oriented API on the Agg canvas (no pyplot, no global
backend switch), so they work headless and from threads.
"""

from __future__ import annotations

import math
import os

import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjx_bird.io import writers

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


def as_record(rec, mj_model=None):
    """(rec dict, MjModel or None) from a dict, a path/folder or a (rec, mj) pair."""
    if isinstance(rec, (str, os.PathLike)):
        from mjx_bird.io.record import load_record

        rec, mj = load_record(os.fspath(rec))
        return rec, mj_model if mj_model is not None else mj
    if isinstance(rec, tuple):
        rec, mj = rec
        return dict(rec), mj_model if mj_model is not None else mj
    return dict(rec), mj_model


def default_model() -> mujoco.MjModel:
    from mjx_bird.physics.mjcf import build_mjcf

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


def shade_upstroke(ax) -> None:
    ax.axvspan(*_UPSTROKE, color="0.92", zorder=0, lw=0)


def wingbeat_axis(ax, label: bool = True) -> None:
    ax.set_xlim(0, 360)
    ax.set_xticks(range(0, 361, 90))
    if label:
        ax.set_xlabel("wingbeat angle \u0398 (deg)")
