"""Metrics of a flown path (NumPy), exactly as written in the CSVs and recomputable from
trajectory.csv.

For path point k: the mass-centre sample of closest approach to point k, searched forward from
the time of point k-1's closest approach (point 1 from release); error = that position minus
point k; TOF = its time. A point is "reached" when its closest approach is within
``reach_radius`` (1 m).
"""

from __future__ import annotations

import numpy as np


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
