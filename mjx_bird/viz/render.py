"""Contact sheets (Figs. 12-14) and follow-camera videos of flight records, drawn from the scene
of ``mjx_bird.viz.scene`` (the model dressed for drawing, its painter and cameras; see there for the
OpenGL backend and what is drawn beyond the model's geoms).
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import itertools  # noqa: E402
import math  # noqa: E402
import warnings  # noqa: E402
from collections.abc import Iterator  # noqa: E402

import numpy as np  # noqa: E402

from mjx_bird.io import writers  # noqa: E402
from mjx_bird.viz.scene import (  # noqa: E402
    FOLLOW_VIEW,
    ISO_VIEW,
    SIDE_VIEW,
    Painter,
    Replay,
    camera,
    load,
)
from mjx_bird.viz.wingbeats import pick_wingbeat, steps_at_angles  # noqa: E402


def _stroke(theta_deg: float) -> str:
    # Eq. (4): Theta = 90 deg is the bottom of the down-stroke, 270 deg the top of the up-stroke.
    t = theta_deg % 360.0
    if t == 90.0:
        return "bottom"
    if t == 270.0:
        return "top"
    return "up-stroke" if 90.0 < t < 270.0 else "down-stroke"


# ----------------------------------------------------------------------------------------------
# Contact sheet (Figs. 12-14)
# ----------------------------------------------------------------------------------------------

SHEET_ANGLES = tuple(range(0, 360, 45))


def contact_sheet(
    record_path_or_dir,
    out_png: str,
    wingbeat: int | None = None,
    width: int = 400,
    height: int = 320,
    angles_deg=SHEET_ANGLES,
    side_view: dict | None = None,
    iso_view: dict | None = None,
) -> str:
    """One wingbeat at eight wingbeat angles: side view (top row) and isometric view (bottom).

    Frames are the steps of the chosen wingbeat (default: the last complete one) whose recorded
    Theta is nearest to 0, 45, ..., 315 deg; each panel is ``width`` x ``height`` pixels, the
    camera looks at the mass centre. Returns ``out_png``.
    """

    rp = load(record_path_or_dir)
    theta = np.asarray(rp.rec.get("theta", np.zeros(rp.n)))
    a, b, complete = pick_wingbeat(theta, wingbeat)
    ks = steps_at_angles(theta, a, b, angles_deg)
    views = [
        ("side view", {**SIDE_VIEW, **(side_view or {})}),
        ("isometric view", {**ISO_VIEW, **(iso_view or {})}),
    ]
    p = Painter(rp, width, height)
    try:
        com = p.com
        imgs = [[p.frame(k, camera(com[k], **v), fovy=v.get("fovy")) for k in ks] for _, v in views]
    finally:
        p.close()

    t = np.asarray(rp.rec.get("time", np.arange(rp.n)))
    beat = "" if complete else " (no complete wingbeat in the record: nearest angles shown)"
    titles = []
    for k in ks:
        th = round(math.degrees(theta[k])) % 360
        titles.append(f"\u0398 = {th}\u00b0  ({_stroke(th)})")
    header = f"Wingbeat at t = {t[a]:.2f}-{t[b - 1]:.2f} s{beat}"
    _sheet(imgs, [label for label, _ in views], titles, header, out_png, width, height)
    return out_png


def _sheet(imgs, row_labels, titles, header, out_png, width, height) -> str:
    """Panels ``imgs[row][col]`` (each width x height px) under one header, a label per row and
    a title per column; written atomically to ``out_png``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ncol, nrow = len(titles), len(row_labels)
    dpi = 100
    left, top, bottom, gap = 0.32, 0.62, 0.12, 0.04  # inches
    W, H = width / dpi, height / dpi
    fig_w = left + ncol * W + (ncol - 1) * gap + 0.1
    fig_h = top + nrow * H + (nrow - 1) * gap + bottom
    fig = Figure(figsize=(fig_w, fig_h), dpi=dpi, facecolor="white")
    FigureCanvasAgg(fig)
    fig.text(0.5, 1 - 0.18 / fig_h, header, ha="center", va="center", fontsize=13, weight="bold")
    for r, label in enumerate(row_labels):
        y0 = bottom + (nrow - 1 - r) * (H + gap)
        fig.text(
            0.16 / fig_w,
            (y0 + H / 2) / fig_h,
            label,
            rotation=90,
            ha="center",
            va="center",
            fontsize=12,
        )
        for c in range(ncol):
            x0 = left + c * (W + gap)
            ax = fig.add_axes((x0 / fig_w, y0 / fig_h, W / fig_w, H / fig_h))
            ax.imshow(imgs[r][c], interpolation="none")
            ax.set_axis_off()
            if r == 0:
                ax.set_title(titles[c], fontsize=11, pad=4)
    os.makedirs(os.path.dirname(os.path.abspath(out_png)), exist_ok=True)
    with writers.atomic_path(out_png) as tmp:
        fig.savefig(tmp, dpi=dpi, facecolor="white")
    return out_png


def time_sheet(
    record_path_or_dir,
    out_png: str,
    times,
    width: int = 400,
    height: int = 320,
    header: str | None = None,
    views: dict | None = None,
) -> str:
    """The recorded steps nearest ``times`` (s), side view (top row) and following view
    (bottom), each titled with its time, the mass centre's height and the speed (e.g. a
    landing's flare to touchdown). Returns ``out_png``."""
    rp = load(record_path_or_dir)
    t = np.asarray(rp.rec["time"])
    ks = [int(np.argmin(np.abs(t - float(x)))) for x in times]
    views = views or {"side view": SIDE_VIEW, "following view": FOLLOW_VIEW}
    p = Painter(rp, width, height)
    try:
        com = p.com
        imgs = [
            [p.frame(k, camera(com[k], **v), fovy=v.get("fovy")) for k in ks]
            for v in views.values()
        ]
    finally:
        p.close()
    speed = np.linalg.norm(np.asarray(rp.rec["qvel"])[:, 0:3], axis=1)
    titles = [f"t = {t[k]:.2f} s, z = {com[k][2]:.2f} m, {speed[k]:.1f} m/s" for k in ks]
    header = header or f"t = {t[ks[0]]:.2f}-{t[ks[-1]]:.2f} s"
    return _sheet(imgs, list(views), titles, header, out_png, width, height)


# ----------------------------------------------------------------------------------------------
# Video
# ----------------------------------------------------------------------------------------------


def frame_indices(time: np.ndarray, fps: float, speed: float = 1.0) -> np.ndarray:
    """Record steps shown at ``fps`` frames per second of video, ``speed`` s of flight per s.

    Frame i shows the step nearest to t_0 + i speed / fps; n = floor((t_end - t_0) fps / speed) + 1.
    """
    time = np.asarray(time, float)
    if fps <= 0 or speed <= 0:
        raise ValueError(f"fps and speed must be > 0, got {fps}, {speed}")
    if len(time) == 0:
        return np.zeros(0, int)
    n = int(math.floor((time[-1] - time[0]) * fps / speed + 1e-9)) + 1
    tf = time[0] + np.arange(n) * speed / fps
    k = np.clip(np.searchsorted(time, tf), 0, len(time) - 1)
    prev = np.clip(k - 1, 0, len(time) - 1)
    return np.where(np.abs(time[prev] - tf) <= np.abs(time[k] - tf), prev, k)


def _fit_view(pts: np.ndarray, azimuth: float, elevation: float, fovy_deg: float = 45.0):
    lo, hi = pts.min(0), pts.max(0)
    centre = (lo + hi) / 2
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1.5)
    dist = radius / math.tan(math.radians(fovy_deg) / 2) * 1.1
    return centre, {"azimuth": azimuth, "elevation": elevation, "distance": dist}


def iter_frames(
    record,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    follow: bool = True,
    desired_path=None,
    speed: float = 1.0,
    trail: bool = True,
    view: dict | None = None,
) -> Iterator[np.ndarray]:
    """The video's frames (h, w, 3) uint8, one at a time (a long flight's frames would not fit
    in memory together); see ``video`` for the arguments."""
    rp = record if isinstance(record, Replay) else load(record)
    t = np.asarray(rp.rec.get("time", np.arange(rp.n) * 1.0 / fps))
    ks = frame_indices(t, fps, speed)
    desired = None if desired_path is None else np.asarray(desired_path, float).reshape(-1, 3)
    com = rp.com()
    if follow:
        v = {**FOLLOW_VIEW, **(view or {})}
        radius = 0.0035 * v["distance"] if trail else 0.0
    else:
        pts = com if desired is None else np.vstack([com, desired])
        v = {"azimuth": FOLLOW_VIEW["azimuth"], "elevation": -25.0, **(view or {})}
        centre, fit = _fit_view(pts, v["azimuth"], v["elevation"], float(rp.mj.vis.global_.fovy))
        v = {**fit, **(view or {})}
        radius = 0.0025 * v["distance"] if trail else 0.0
        cam = camera(centre, **v)
        # Push the fog and far plane out with the camera, or a long flight vanishes in haze.
        # (Fog is copied into the GL context when the renderer is made: set it before.)
        ext = float(rp.mj.stat.extent)
        rp.mj.vis.map.fogstart = max(25.0, 2.0 * v["distance"]) / ext
        rp.mj.vis.map.fogend = max(400.0, 8.0 * v["distance"]) / ext
        rp.mj.vis.map.zfar = max(2000.0, 20.0 * v["distance"]) / ext
    p = Painter(rp, width, height)
    try:
        for k in ks:
            c = camera(com[k], **v) if follow else cam
            yield p.frame(k, c, desired, radius, v.get("fovy"))
    finally:
        p.close()


def render_frames(*args, **kw) -> list[np.ndarray]:
    """All frames of ``iter_frames`` in a list (short records only)."""
    return list(iter_frames(*args, **kw))


def write_video(frames, out_path: str, fps: float = 30.0) -> str:
    """Write frames (an iterable of (h, w, 3) uint8) to ``.gif`` (Pillow, looping; all frames
    are held in memory) or ``.mp4`` (H.264 by imageio-ffmpeg's bundled ffmpeg binary, no system
    ffmpeg needed; streamed). Returns ``out_path``."""
    ext = os.path.splitext(out_path)[1].lower()
    if ext not in (".gif", ".mp4"):
        raise ValueError(f"video format must be .gif or .mp4, got {out_path!r}")
    frames = iter(frames)
    first = next(frames, None)
    if first is None:
        raise ValueError("no frames to write")
    frames = itertools.chain([first], frames)
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    if ext == ".gif":
        import imageio.v3 as iio3

        stack = np.stack(list(frames))
        with writers.atomic_path(out_path) as tmp:
            iio3.imwrite(tmp, stack, extension=".gif", duration=1000.0 / fps, loop=0)
    else:
        h, w = first.shape[:2]
        if h % 2 or w % 2:  # yuv420p needs even sizes
            frames = (f[: h - h % 2, : w - w % 2] for f in frames)
        # imageio-ffmpeg starts its bundled ffmpeg with fork+exec; JAX's fork warning does not
        # apply to a child that execs at once.
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", "os.fork", RuntimeWarning)
            with writers.atomic_path(out_path) as tmp:
                _write_mp4(frames, tmp, fps)
    return out_path


def _write_mp4(frames, out_path: str, fps: float) -> None:
    import imageio.v2 as iio

    with iio.get_writer(
        out_path,
        format="FFMPEG",
        mode="I",
        fps=fps,
        codec="libx264",
        quality=8,
        pixelformat="yuv420p",
        macro_block_size=1,
        ffmpeg_log_level="error",
    ) as wr:
        for f in frames:
            wr.append_data(f)


def video(
    record,
    out_path_gif_or_mp4: str,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    follow: bool = True,
    desired_path=None,
    speed: float = 1.0,
    trail: bool = True,
    view: dict | None = None,
) -> str:
    """Replay a record as a GIF or MP4 (chosen by the file extension).

    ``follow``: a free camera tracking the mass centre (``FOLLOW_VIEW`` az/el/distance, override
    with ``view``); else a fixed camera framing the whole flight. ``desired_path``: (N, 3) m,
    drawn as a translucent blue tube; ``trail``: the flown mass-centre path so far (orange).
    ``speed``: seconds of flight per second of video. ``record``: path, folder, (rec, mj) or a
    ``Replay``. Frame count: ``len(frame_indices(time, fps, speed))``. Returns the path.
    """
    frames = iter_frames(record, fps, width, height, follow, desired_path, speed, trail, view)
    return write_video(frames, out_path_gif_or_mp4, fps)


def _downscale(img: np.ndarray, s: int) -> np.ndarray:
    if s <= 1:
        return img
    h, w = (img.shape[0] // s) * s, (img.shape[1] // s) * s
    x = img[:h, :w].reshape(h // s, s, w // s, s, -1).astype(np.float32).mean((1, 3))
    return np.round(x).astype(np.uint8)


def render_all(
    record_dir: str,
    out_dir: str,
    desired_path=None,
    fps: float = 30.0,
    width: int = 640,
    height: int = 480,
    speed: float = 1.0,
    sheet_size: tuple[int, int] = (400, 320),
    gif_fps: float = 10.0,
) -> dict:
    """Write ``contact_sheet.png``, ``flight.mp4`` (follow camera, ``width`` x ``height`` at
    ``fps``) and ``flight.gif`` (half size at ``gif_fps``, to stay small) into ``out_dir``;
    returns {"contact_sheet", "mp4", "gif": path}."""
    os.makedirs(out_dir, exist_ok=True)
    sheet = os.path.join(out_dir, "contact_sheet.png")
    out = {"contact_sheet": contact_sheet(record_dir, sheet, None, *sheet_size)}
    stride = max(1, round(fps / gif_fps))
    gif = []

    def frames():  # one rendering pass for both files
        for i, f in enumerate(
            iter_frames(record_dir, fps, width, height, True, desired_path, speed)
        ):
            if i % stride == 0:
                gif.append(_downscale(f, 2))
            yield f

    out["mp4"] = write_video(frames(), os.path.join(out_dir, "flight.mp4"), fps)
    out["gif"] = write_video(gif, os.path.join(out_dir, "flight.gif"), fps / stride)
    return out
