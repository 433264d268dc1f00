"""Desired 3D trajectories as Cartesian way-points (world frame, m), built-in and from CSV.

The paper's three paths (Sec. 5.2, Figs. 15-17, Tables 4-6) are rebuilt to match its figures and
tables in number of path points and flight time, for our vehicle's cruise speed (~7.5 m/s):

- ``straight_climb``: 70 points, a constant climb of 2.5 m; point 70 about a minute after release.
- ``turn_right``: 170 points, a straight lead, a 90 deg right turn of 60 m radius while climbing 2.5 m.
- ``turn_left``: 150 points, the mirror image (a tighter 50 m radius) to the left.
- ``combined`` (Fig. 18): stabilise after take-off, climb, turn left, turn right straight after,
  climb again.

"Reaching an altitude of 2-3 m" is read as an altitude gain of 2-3 m over the release height (the
vehicle is released from a perch; see README). Every path starts with a lead-in at the perch
height that the vehicle uses to dive to flight speed and recover (the paper's 10-15 s of
stabilisation); its first point is where the lead-in ends.
"""

from __future__ import annotations

import csv
import errno
import io
import math
import os
import re
import stat

import numpy as np

# The sharpest turn the vehicle can fly: radius of curvature (m) below which a path is refused.
# Banking is limited to 25 deg (GuidanceGains.phi_max); at 7.5 m/s that turns on R = V^2/(g tan phi)
# = 12 m. We ask for twice that.
MIN_TURN_RADIUS_M = 25.0
MIN_SPACING_M = 1e-6
#: Bounds of a path (a CSV or an array): the built-in paths have <= 170 points within 500 m of
#: the perch. 10,000 points keep the per-point metrics (a search per point over the flight) to
#: seconds; 20 km of extent is over 40 min of flight at 7.5 m/s; a CSV of 10,000 rows is < 1 MB.
MAX_POINTS = 10_000
MAX_EXTENT_M = 20_000.0
MAX_FILE_BYTES = 4 * 2**20

BUILTIN = ("straight_climb", "turn_right", "turn_left", "combined")


def _resample(poly: np.ndarray, n: int) -> np.ndarray:
    """n points at equal arc length along a dense polyline."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    t = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(t, s, poly[:, i]) for i in range(3)], axis=1)


def _arc(center_xy, radius, a0, a1, n=400):
    a = np.linspace(a0, a1, n)
    return np.stack([center_xy[0] + radius * np.cos(a), center_xy[1] + radius * np.sin(a)], 1)


def _climb(xy: np.ndarray, z0: float, dz: float) -> np.ndarray:
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
    return np.column_stack([xy, z0 + dz * s / s[-1]])


def builtin_path(name: str, z0: float = 10.0, x0: float = 100.0) -> np.ndarray:
    """The built-in path ``name`` (N x 3, m) starting at (x0, 0, z0)."""
    if name == "straight_climb":
        # 70 points over 380 m: at 7.5 m/s point 70 is reached ~64 s after release.
        xy = np.column_stack([np.linspace(x0, x0 + 380.0, 200), np.zeros(200)])
        return _resample(_climb(xy, z0, 2.5), 70)
    if name in ("turn_right", "turn_left"):
        sgn = -1.0 if name == "turn_right" else 1.0
        lead, R, n = (60.0, 60.0, 170) if name == "turn_right" else (30.0, 50.0, 150)
        straight = np.column_stack([np.linspace(x0, x0 + lead, 100), np.zeros(100)])
        c = (x0 + lead, sgn * R)
        a0 = -sgn * math.pi / 2
        arc = _arc(c, R, a0, a0 + sgn * math.pi / 2)
        tail_len = (400.0 if name == "turn_right" else 340.0) - lead - R * math.pi / 2
        out = np.column_stack([np.full(50, c[0] + R), sgn * R + sgn * np.linspace(0, tail_len, 50)])
        xy = np.concatenate([straight, arc[1:], out[1:]])
        return _resample(_climb(xy, z0, 2.5), n)
    if name == "combined":
        # Fig. 18: (a) stabilise and climb, (b) turn left, (c) turn right straight after, (d) climb.
        R = 50.0
        a = np.column_stack([np.linspace(x0, x0 + 100.0, 100), np.zeros(100)])
        left = _arc((x0 + 100.0, R), R, -math.pi / 2, 0.0)  # heading +x -> +y
        right = _arc((x0 + 100.0 + 2 * R, R), R, math.pi, math.pi / 2)  # heading +y -> +x
        d = np.column_stack([np.linspace(x0 + 200.0, x0 + 300.0, 100), np.full(100, 2 * R)])
        xy = np.concatenate([a, left[1:], right[1:], d[1:]])
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        # climb 1.5 m on the first leg, hold through the turns, climb 1.5 m on the last leg
        s1, s2 = 100.0, s[-1] - 100.0
        z = z0 + np.where(s < s1, 1.5 * s / s1, np.where(s < s2, 1.5, 1.5 + 1.5 * (s - s2) / 100.0))
        n = int(round(s[-1] / 3.0))
        return _resample(np.column_stack([xy, z]), n)
    raise ValueError(f"unknown path {name!r}; built-in paths are {BUILTIN} or a CSV file")


def turn_radii(points: np.ndarray) -> np.ndarray:
    """Horizontal radius of curvature at each interior point (circumscribed circle), m."""
    p = points[:, :2]
    a = np.linalg.norm(p[1:-1] - p[:-2], axis=1)
    b = np.linalg.norm(p[2:] - p[1:-1], axis=1)
    c = np.linalg.norm(p[2:] - p[:-2], axis=1)
    u, v = p[1:-1] - p[:-2], p[2:] - p[:-2]
    cross = np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])
    with np.errstate(divide="ignore", invalid="ignore"):
        r = a * b * c / (2.0 * cross)
    return np.where(cross < 1e-12, np.inf, r)


def validate(points: np.ndarray, source: str = "path", min_radius: float = MIN_TURN_RADIUS_M):
    """Raise ValueError naming the row of the first bad point. Rows are 1-based data rows."""
    pts = np.asarray(points, float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(
            f"{source}: need an N x 3 array of x,y,z way-points, got shape {pts.shape}"
        )
    if len(pts) < 2:
        raise ValueError(f"{source}: need at least 2 way-points, got {len(pts)}")
    if len(pts) > MAX_POINTS:
        raise ValueError(f"{source}: {len(pts):,} way-points, more than the {MAX_POINTS:,} allowed")
    bad = np.argwhere(~np.isfinite(pts))
    if len(bad):
        r, c = bad[0]
        raise ValueError(f"{source}: row {r + 1} column {'xyz'[c]} is not a finite number")
    far = np.argwhere(np.abs(pts) > MAX_EXTENT_M)
    if len(far):
        r, c = far[0]
        raise ValueError(
            f"{source}: row {r + 1} column {'xyz'[c]} = {pts[r, c]:g} m is farther than "
            f"{MAX_EXTENT_M:g} m from the origin"
        )
    low = np.argwhere(pts[:, 2] < 0.0)
    if len(low):
        raise ValueError(
            f"{source}: row {low[0][0] + 1} has z = {pts[low[0][0], 2]:g} m, below the ground"
        )
    step = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dup = np.argwhere(step < MIN_SPACING_M)
    if len(dup):
        r = int(dup[0][0]) + 2
        raise ValueError(f"{source}: row {r} repeats row {r - 1} (consecutive duplicate point)")
    if len(pts) >= 3:
        # Curvature over a window of ~10 m so that dense way-points do not fake sharp turns.
        radii = turn_radii(_resample_for_curvature(pts))
        k = int(np.argmin(radii))
        if radii[k] < min_radius:
            # map back to the nearest original row
            dense = _resample_for_curvature(pts)
            row = int(np.argmin(np.linalg.norm(pts - dense[k + 1], axis=1))) + 1
            raise ValueError(
                f"{source}: turn near row {row} has radius {radii[k]:.1f} m, sharper than the "
                f"vehicle can fly (allowed radius >= {min_radius:.0f} m)"
            )
    return pts


def _resample_for_curvature(pts: np.ndarray, spacing: float = 10.0) -> np.ndarray:
    length = np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    n = max(3, int(length / spacing) + 1)
    return _resample(pts, n)


#: A coordinate as a path file may spell it: decimal notation only (no ``1_00``, no hex, no
#: ``nan`` or ``inf``).
_DECIMAL = re.compile(r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?")


def _read_path_file(path: str) -> str:
    """The text of a path file: a regular file (a FIFO, a device or a folder is refused
    without being opened) of at most ``MAX_FILE_BYTES``, UTF-8 (a byte-order mark dropped)."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"path file {path!r} does not exist") from None
    except OSError as e:
        why = "a loop of symbolic links" if e.errno == errno.ELOOP else e.strerror or str(e)
        raise ValueError(f"path file {path}: cannot be read ({why})") from None
    if stat.S_ISDIR(st.st_mode):
        raise ValueError(f"path file {path!r} is a folder, not a CSV file")
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"path file {path} is not a regular file (a pipe, socket or device)")
    if st.st_size > MAX_FILE_BYTES:
        raise ValueError(
            f"{path}: {st.st_size / 2**20:.1f} MiB, larger than a path file of {MAX_POINTS:,} "
            f"points may be ({MAX_FILE_BYTES / 2**20:.0f} MiB)"
        )
    with open(path, "rb") as f:
        data = f.read(MAX_FILE_BYTES + 1)
    if len(data) > MAX_FILE_BYTES:
        raise ValueError(f"{path}: larger than {MAX_FILE_BYTES / 2**20:.0f} MiB")
    try:
        # utf-8-sig: a byte-order mark (spreadsheets write one) is not part of the header.
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise ValueError(f"{path}: not a UTF-8 text file (byte {e.start})") from None


def load_csv(path: str) -> np.ndarray:
    """Way-points from a CSV with header ``x,y,z`` (m, world frame, >= 2 rows), validated: no
    column named twice, every coordinate a decimal number."""
    text = _read_path_file(path)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as e:
        raise ValueError(f"{path}: not a CSV file ({e})") from None
    if not rows:
        raise ValueError(f"{path}: empty file; expected a header x,y,z and at least 2 rows")
    header = [h.strip().lower() for h in rows[0]]
    missing = [c for c in ("x", "y", "z") if c not in header]
    if missing:
        raise ValueError(f"{path}: header {rows[0]} lacks column(s) {missing}; expected x,y,z")
    twice = sorted({h for h in header if h and header.count(h) > 1})
    if twice:
        raise ValueError(f"{path}: the header names column {twice[0]!r} twice")
    idx = [header.index(c) for c in ("x", "y", "z")]
    pts = []
    for r, row in enumerate(rows[1:], start=1):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) < len(header):
            raise ValueError(f"{path}: row {r} has {len(row)} fields, expected {len(header)}")
        if len(pts) >= MAX_POINTS:
            raise ValueError(f"{path}: more than the {MAX_POINTS:,} points a path may have")
        vals = []
        for i, c in zip(idx, "xyz"):
            cell = row[i].strip()
            if not _DECIMAL.fullmatch(cell):
                raise ValueError(f"{path}: row {r} column {c} = {row[i]!r} is not a number")
            vals.append(float(cell))
        pts.append(vals)
    return validate(np.array(pts, float).reshape(-1, 3), path)


def get_path(spec: str, z0: float = 10.0) -> tuple[str, np.ndarray]:
    """A built-in path name or a CSV file -> (name, validated points)."""
    if spec in BUILTIN:
        return spec, validate(builtin_path(spec, z0), spec)
    if not os.path.lexists(spec):
        near = [b for b in BUILTIN if b == spec.strip().lower().replace("-", "_")]
        hint = f" (did you mean {near[0]}?)" if near else ""
        raise FileNotFoundError(
            f"--path {spec!r} is neither a built-in path ({', '.join(BUILTIN)}) nor a CSV "
            f"file{hint}"
        )
    return os.path.splitext(os.path.basename(spec))[0], load_csv(spec)


def generalisation_paths(z0: float = 10.0, x0: float = 100.0) -> dict:
    """Paths the guidance was not tuned on: an S-curve, a descending turn, a generous helix."""
    t = np.linspace(0, 1, 400)
    s_curve = np.column_stack([x0 + 400 * t, 30.0 * np.sin(2 * math.pi * t), z0 + 1.0 * t])
    R = 60.0
    a = np.linspace(-math.pi / 2, math.pi / 2, 300)
    lead = np.column_stack([np.linspace(x0, x0 + 80, 80), np.zeros(80), np.full(80, z0)])
    desc = np.column_stack(
        [x0 + 80 + R * np.cos(a), R + R * np.sin(a), z0 - 2.0 * (a + math.pi / 2) / math.pi]
    )
    descending_turn = np.concatenate([lead, desc[1:]])
    a = np.linspace(0, 2 * math.pi * 1.25, 600)
    R = 70.0
    helix = np.column_stack([x0 + 80 + R * np.sin(a), R - R * np.cos(a), z0 + 3.0 * a / a[-1]])
    helix = np.concatenate([lead, helix[1:]])
    return {
        "s_curve": _resample(s_curve, 130),
        "descending_turn": _resample(descending_turn, 110),
        "helix": _resample(helix, 230),
    }


def held_out_paths(z0: float = 10.0, x0: float = 100.0) -> dict:
    """Paths no gain was chosen on (the generalisation paths were looked at while the guidance
    gains were set): a wider climbing S-curve and a descending right-hand circle."""
    t = np.linspace(0, 1, 500)
    climbing_s = np.column_stack([x0 + 500 * t, -40.0 * np.sin(2 * math.pi * t), z0 + 3.0 * t])
    R = 80.0
    a = np.linspace(0.0, 2 * math.pi, 600)
    lead = np.column_stack([np.linspace(x0, x0 + 60, 60), np.zeros(60), np.full(60, z0)])
    circle = np.column_stack([x0 + 60 + R * np.sin(a), -R + R * np.cos(a), z0 - 3.0 * a / a[-1]])
    descending_circle = np.concatenate([lead, circle[1:]])
    return {
        "climbing_s": _resample(climbing_s, 170),
        "descending_circle": _resample(descending_circle, 190),
    }


def report_paths(z0: float = 10.0, names=None, generalisation: bool = True) -> list:
    """(name, points) of the reports' paths: the built-in ``names`` (default all), then, with
    ``generalisation``, the generalisation and the held-out paths."""
    jobs = [(n, get_path(n, z0)[1]) for n in (names or BUILTIN)]
    if generalisation:
        jobs += list(generalisation_paths(z0).items()) + list(held_out_paths(z0).items())
    return jobs
