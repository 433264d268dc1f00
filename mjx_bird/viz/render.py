"""Offscreen rendering of flight records: contact sheets (Figs. 12-14) and follow-camera videos.

Rendering only: every frame sets ``qpos`` from the record and calls ``mj_forward`` (no physics is
stepped), so a picture shows exactly the state that was recorded.

OpenGL backend: ``MUJOCO_GL`` defaults to ``egl`` (headless, no display needed), set here before
``mujoco`` is imported. Set ``MUJOCO_GL`` yourself (``osmesa``, ``glfw``) to choose another
backend. If ``mujoco`` was imported before this module with ``MUJOCO_GL`` unset, it picked GLFW;
we then switch the renderer's context class to EGL so that headless machines still work.

What is drawn beyond the model's own geoms (all as user geoms added to the MjvScene):

- the tail fan: the model's tail is one box, while its aerodynamic area follows Eqs. (11)-(12)
  (``aero.tail_area``). We hide the box and draw ``TAIL_FEATHERS`` feathers fanning out from the
  tail root in the tail's plane over an opening phi = gain q15 + u_bar_14 (degrees; 30 deg closed,
  101 deg at q15 = 40 deg), so the fan opens and closes with the spread joint;
- the desired path (a translucent blue tube around a thin line) and the flown trail of the mass
  centre (orange tube).

The loaded model also gets a sky (gradient skybox, horizon haze, fog) and clip planes suited to a
2.2 m vehicle in a 1 km world; the ``qpos`` layout is untouched. Shadows are off (see
``_Painter.frame``).
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import copy  # noqa: E402
import dataclasses  # noqa: E402
import itertools  # noqa: E402
import math  # noqa: E402
import warnings  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402
from collections.abc import Iterator  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from mjx_bird.io import writers  # noqa: E402
from mjx_bird.io.record import read_record  # noqa: E402
from mjx_bird.physics.constants import ROOT_JOINT, TRUNK_BODY  # noqa: E402
from mjx_bird.physics.morphology import seagull_vehicle  # noqa: E402


def _ensure_gl_backend() -> None:
    # mujoco reads MUJOCO_GL once, at import; honour the variable if an earlier import missed it.
    if os.environ.get("MUJOCO_GL", "").lower() != "egl" or not sys.platform.startswith("linux"):
        return
    try:
        from mujoco.rendering.classic import gl_context
    except ImportError:
        return
    cls = getattr(gl_context, "GLContext", None)
    if cls is None or getattr(cls, "__module__", "") != "mujoco.egl":
        try:
            from mujoco.egl import GLContext
        except ImportError:
            return
        gl_context.GLContext = GLContext


_ensure_gl_backend()

# ----------------------------------------------------------------------------------------------
# Views (MuJoCo free-camera convention: azimuth in degrees about +z, 90 looks along +y, so the
# vehicle flying along +x crosses the image left to right; negative elevation looks down)
# ----------------------------------------------------------------------------------------------

#: Side view of Figs. 12-13: seen from its right, slightly from above. Distance in m, fits the
#: 2.2 m span with the wings at +/- 90 deg dihedral; a long lens (fovy in deg) keeps the near
#: wing from looming when it points at the camera.
SIDE_VIEW = {"azimuth": 90.0, "elevation": -6.0, "distance": 4.2, "fovy": 28.0}
#: Isometric view of Fig. 14: from above, ahead and to the right.
ISO_VIEW = {"azimuth": 140.0, "elevation": -28.0, "distance": 3.0}
#: Follow camera of the videos: behind and to the right, above.
FOLLOW_VIEW = {"azimuth": 45.0, "elevation": -18.0, "distance": 4.5}

TAIL_FEATHERS = 11
TRAIL_SEGMENTS = 600  # most cylinders in the flown trail
_SKY_RGB = ((0.42, 0.62, 0.86), (0.88, 0.92, 0.97))  # zenith, horizon
_DESIRED_RGBA = (0.15, 0.35, 0.95, 0.13)  # tube
_DESIRED_LINE_RGBA = (0.1, 0.25, 0.9, 0.8)  # its core line
_TRAIL_RGBA = (1.0, 0.45, 0.05, 1.0)
_FEATHER_RGBA = ((0.97, 0.97, 0.98, 1.0), (0.86, 0.87, 0.9, 1.0))


# ----------------------------------------------------------------------------------------------
# Loading a record into a render-ready model
# ----------------------------------------------------------------------------------------------


def _dress_xml(xml: str) -> str:
    """Add a sky to the MJCF (textures can only be added before compiling)."""
    root = ET.fromstring(xml)
    asset = root.find("asset")
    if asset is None:
        asset = ET.SubElement(root, "asset")
    if not any(t.get("type") == "skybox" for t in asset.findall("texture")):
        ET.SubElement(
            asset,
            "texture",
            {
                "name": "render_sky",
                "type": "skybox",
                "builtin": "gradient",
                "rgb1": " ".join(f"{c:g}" for c in _SKY_RGB[0]),
                "rgb2": " ".join(f"{c:g}" for c in _SKY_RGB[1]),
                "width": "64",
                "height": "384",
            },
        )
    return ET.tostring(root, encoding="unicode")


@dataclasses.dataclass
class Replay:
    """A record and the model to draw it with, plus the indices the drawing needs."""

    rec: dict
    mj: mujoco.MjModel
    root_qpos: int  # qpos address of the free joint (-1 if the trunk is welded)
    trunk: int
    tail_body: int  # -1 if the model has no tail
    spread_qpos: int  # qpos address of tail_spread (-1 if absent)
    tail_length: float  # fan radius R, m
    phi_closed: float  # fan opening at q15 = 0, rad (u_bar_14)
    phi_gain: float  # d phi / d q15 (Eq. 12)
    spread_pos: np.ndarray  # spread hinge anchor in the tail body frame, m
    n: int

    def com(self) -> np.ndarray:
        """(n, 3) mass centre, m: recorded, else the trunk position."""
        if "com" in self.rec:
            return np.asarray(self.rec["com"], float)
        if self.root_qpos >= 0:
            return np.asarray(self.rec["qpos"][:, self.root_qpos : self.root_qpos + 3], float)
        return np.zeros((self.n, 3))


def _name2id(mj, obj, name) -> int:
    return mujoco.mj_name2id(mj, obj, name)


def load(record, tail_fan: bool = True) -> Replay:
    """Load a record for rendering.

    ``record`` is a ``record.npz`` path or its folder (the ``model.xml`` beside it is compiled
    with a sky added), a pair ``(rec, mj_model)`` (the model is copied), or a ``Replay``.
    """
    if isinstance(record, (str, os.PathLike)):
        rec, _, xml_path = read_record(record)
        with open(xml_path) as f:
            mj = mujoco.MjModel.from_xml_string(_dress_xml(f.read()))
    elif isinstance(record, Replay):
        return record
    else:
        rec, mj = record
        rec = dict(rec)
        mj = copy.deepcopy(mj)  # the settings below must not leak into the caller's model
    if "qpos" not in rec:
        raise ValueError("record lacks 'qpos'")
    qpos = np.asarray(rec["qpos"])
    if qpos.ndim != 2 or qpos.shape[1] != mj.nq:
        raise ValueError(f"record qpos has shape {qpos.shape}, the model needs (n, {mj.nq})")

    jroot = _name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
    trunk = max(_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY), 1 if mj.nbody > 1 else 0)
    tail = _name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "tail")
    jspread = _name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, "tail_spread")
    stail = _name2id(mj, mujoco.mjtObj.mjOBJ_SITE, "aero_tail")
    morph = seagull_vehicle()
    R = 2.0 * float(mj.site_size[stail, 0]) if stail >= 0 else morph.tail_length
    # Eq. (12)'s gain and u_bar_14 (rad): from a <numeric name="tail_phi" data="gain u_bar_14"/>
    # if the model carries one, else the morphology defaults (jnt_range holds the mechanical
    # stops, u_bar_14 + stop_margin, not u_bar_14).
    gain, phi0 = morph.tail_phi_gain, morph.tail_limits[1][1]
    nid = _name2id(mj, mujoco.mjtObj.mjOBJ_NUMERIC, "tail_phi")
    if nid >= 0 and mj.numeric_size[nid] >= 2:
        gain, phi0 = (float(v) for v in mj.numeric_data[mj.numeric_adr[nid] :][:2])
    fan = tail_fan and tail >= 0 and jspread >= 0
    if fan:
        # The fan replaces the tail box (which turns with the spread hinge): move the box to a
        # hidden geom group.
        for g in np.flatnonzero(mj.geom_bodyid == tail):
            mj.geom_group[g] = 3

    # Render settings sized for a 2 m vehicle inside a 1 km world (extent ~100 m).
    ext = float(mj.stat.extent)
    mj.vis.map.znear = 0.05 / ext  # 5 cm
    mj.vis.map.zfar = 2000.0 / ext
    mj.vis.map.fogstart = 25.0 / ext
    mj.vis.map.fogend = 400.0 / ext
    mj.vis.map.haze = 0.4
    mj.vis.rgba.fog[:] = (*_SKY_RGB[1], 1.0)
    mj.vis.headlight.ambient[:] = (0.35, 0.35, 0.37)
    mj.vis.headlight.diffuse[:] = (0.35, 0.35, 0.35)
    mj.vis.headlight.specular[:] = (0.1, 0.1, 0.1)
    return Replay(
        rec=rec,
        mj=mj,
        root_qpos=int(mj.jnt_qposadr[jroot]) if jroot >= 0 else -1,
        trunk=trunk,
        tail_body=tail if fan else -1,
        spread_qpos=int(mj.jnt_qposadr[jspread]) if jspread >= 0 else -1,
        tail_length=R,
        phi_closed=phi0,
        phi_gain=gain,
        spread_pos=np.array(mj.jnt_pos[jspread], float) if jspread >= 0 else np.zeros(3),
        n=qpos.shape[0],
    )


# ----------------------------------------------------------------------------------------------
# Scene decoration: user geoms
# ----------------------------------------------------------------------------------------------


def _add_geom(scene, gtype, size, pos, mat, rgba) -> bool:
    if scene.ngeom >= scene.maxgeom:
        return False
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g,
        gtype,
        np.asarray(size, np.float64),
        np.asarray(pos, np.float64),
        np.asarray(mat, np.float64).reshape(9),
        np.asarray(rgba, np.float32),
    )
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1
    return True


def _add_connector(scene, gtype, width: float, a, b, rgba) -> None:
    if np.linalg.norm(b - a) < 1e-9 or scene.ngeom >= scene.maxgeom:
        return
    g = scene.geoms[scene.ngeom]
    mujoco.mjv_initGeom(
        g, gtype, np.zeros(3), np.zeros(3), np.eye(3).reshape(9), np.asarray(rgba, np.float32)
    )
    mujoco.mjv_connector(g, gtype, width, a, b)
    g.category = mujoco.mjtCatBit.mjCAT_DECOR
    scene.ngeom += 1


def _subsample(pts: np.ndarray, max_segments: int) -> np.ndarray:
    pts = np.asarray(pts, np.float64)
    stride = max(1, math.ceil((len(pts) - 1) / max_segments))
    return pts[np.unique(np.r_[np.arange(0, len(pts), stride), len(pts) - 1])]


def _add_polyline(scene, pts: np.ndarray, radius: float, rgba, max_segments: int = 200) -> None:
    """A tube of cylinders (capsule ends would overlap and bead a translucent tube)."""
    if len(pts) < 2:
        return
    pts = _subsample(pts, max_segments)
    for a, b in itertools.pairwise(pts):
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_CYLINDER, radius, a, b, rgba)


def _add_desired(scene, pts: np.ndarray, radius: float) -> None:
    """Desired path: a faint translucent tube (depth cue) around a crisp 2 px line."""
    if len(pts) < 2:
        return
    _add_polyline(scene, pts, radius, _DESIRED_RGBA, max_segments=80)
    for a, b in itertools.pairwise(_subsample(pts, 400)):
        _add_connector(scene, mujoco.mjtGeom.mjGEOM_LINE, 2.0, a, b, _DESIRED_LINE_RGBA)


def fan_opening(rp: Replay, qpos: np.ndarray) -> float:
    """Tail fan opening phi (rad), Eq. (12): phi = gain q15 + u_bar_14, within [0, 2 pi]."""
    q15 = float(qpos[rp.spread_qpos]) if rp.spread_qpos >= 0 else 0.0
    return float(np.clip(rp.phi_gain * q15 + rp.phi_closed, 0.0, 2 * math.pi))


def _rotz(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _add_tail_fan(scene, rp: Replay, d: mujoco.MjData) -> None:
    """Feathers fanning out from the tail root over the Eq. (12) opening, in the tail's plane.

    Drawn in the tail frame before the spread rotation (bend and twist applied): the spread hinge
    turns the body about its own z axis at ``spread_pos``, so R_pre = R_body Rz(-q15) and the root
    sits where the anchor maps back to.
    """
    b = rp.tail_body
    q15 = float(d.qpos[rp.spread_qpos])
    Rb = d.xmat[b].reshape(3, 3)
    Rpre = Rb @ _rotz(-q15)
    anchor = d.xpos[b] + Rb @ rp.spread_pos
    root = anchor - Rpre @ rp.spread_pos
    phi = fan_opening(rp, d.qpos)
    R = rp.tail_length
    n = TAIL_FEATHERS
    dpsi = phi / (n - 1)
    # Ellipsoid feathers, widest at mid-length; 0.65 R dpsi half-width closes the gaps to ~0.85 R,
    # leaving the rounded, scalloped tips of a spread tail.
    half_w = max(0.012, 0.65 * R * dpsi)
    mid = (n - 1) / 2
    for j in range(n):
        psi = -phi / 2 + j * dpsi
        Rf = Rpre @ _rotz(-psi)  # feather x axis along -(tail direction), symmetric shape
        # Central feathers on top (like a real tail), staggered 1 mm to avoid z-fighting.
        dz = -0.0012 * abs(j - mid)
        centre = root + Rf @ np.array([-0.5 * R, 0.0, dz])
        _add_geom(
            scene,
            mujoco.mjtGeom.mjGEOM_ELLIPSOID,
            (0.5 * R, half_w, 0.004),
            centre,
            Rf,
            _FEATHER_RGBA[j % 2],
        )


# ----------------------------------------------------------------------------------------------
# Frames
# ----------------------------------------------------------------------------------------------


def _camera(lookat, azimuth, elevation, distance, fovy=None) -> mujoco.MjvCamera:
    # fovy (vertical field of view, deg) is a model setting, applied by _Painter.frame.
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    return cam


class _Painter:
    """One offscreen renderer for a replay; draws frame k from a camera."""

    def __init__(self, rp: Replay, width: int, height: int):
        self.rp = rp
        mj = rp.mj
        mj.vis.global_.offwidth = max(int(mj.vis.global_.offwidth), width)
        mj.vis.global_.offheight = max(int(mj.vis.global_.offheight), height)
        self.r = mujoco.Renderer(mj, height, width, max_geom=mj.ngeom + 2000)
        self.d = mujoco.MjData(mj)
        self.opt = mujoco.MjvOption()
        self.com = rp.com()
        self.fovy = float(mj.vis.global_.fovy)
        # The trail uses the same record steps in every frame (no flicker as it grows).
        self.trail_stride = max(1, math.ceil(len(self.com) / TRAIL_SEGMENTS))

    def close(self):
        self.r.close()

    def frame(
        self, k: int, cam: mujoco.MjvCamera, desired=None, trail_radius=0.0, fovy=None
    ) -> np.ndarray:
        rp, d = self.rp, self.d
        rp.mj.vis.global_.fovy = self.fovy if fovy is None else fovy
        d.qpos[:] = rp.rec["qpos"][k]
        mujoco.mj_forward(rp.mj, d)
        self.r.update_scene(d, cam, self.opt)
        sc = self.r.scene
        # No shadows: the sun is overhead and the ground ~10 m below the vehicle, so they fall
        # out of view, and the shadow pass costs ~40 % of a software-rendered (llvmpipe) frame.
        sc.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        sc.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 1
        sc.flags[mujoco.mjtRndFlag.mjRND_FOG] = 1
        sc.flags[mujoco.mjtRndFlag.mjRND_HAZE] = 1
        if rp.tail_body >= 0:
            _add_tail_fan(sc, rp, d)
        if desired is not None:
            _add_desired(sc, desired, max(trail_radius, 1e-3) * 3.0)
        if trail_radius > 0 and k > 0:
            pts = np.vstack([self.com[: k : self.trail_stride], self.com[k]])
            _add_polyline(sc, pts, trail_radius, _TRAIL_RGBA, max_segments=len(pts))
        return self.r.render().copy()


def frame(
    record,
    step: int = -1,
    width: int = 640,
    height: int = 480,
    view: dict | None = None,
    desired_path=None,
) -> np.ndarray:
    """One picture (height, width, 3) uint8 of record step ``step``, the camera on the mass
    centre (``view``: azimuth/elevation/distance, default ``ISO_VIEW``)."""
    rp = record if isinstance(record, Replay) else load(record)
    k = int(np.arange(rp.n)[step])
    p = _Painter(rp, width, height)
    try:
        des = None if desired_path is None else np.asarray(desired_path, float).reshape(-1, 3)
        v = {**ISO_VIEW, **(view or {})}
        return p.frame(k, _camera(p.com[k], **v), des, 0.0035 * v["distance"], v.get("fovy"))
    finally:
        p.close()


# ----------------------------------------------------------------------------------------------
# Wingbeats
# ----------------------------------------------------------------------------------------------


def wingbeats(theta: np.ndarray) -> list[tuple[int, int]]:
    """Complete wingbeats of a record as [start, stop) step ranges.

    A wingbeat starts where the wingbeat angle wraps from ~360 deg to ~0 (or at step 0 if the
    record starts at Theta = 0) and is complete if the next wrap follows.
    """
    th = np.mod(np.asarray(theta, float), 2 * math.pi)
    if len(th) < 2:
        return []
    wraps = np.flatnonzero(np.diff(th) < -math.pi) + 1
    dth = np.median(np.abs(np.diff(np.unwrap(th))))
    starts = list(wraps)
    if th[0] <= 1.5 * dth + 1e-9:
        starts = [0] + starts
    # Consecutive starts bound complete beats; the tail after the last wrap is partial.
    return [(int(a), int(b)) for a, b in itertools.pairwise(starts)]


def pick_wingbeat(theta: np.ndarray, wingbeat: int | None = None) -> tuple[int, int, bool]:
    """(start, stop, complete) of wingbeat number ``wingbeat`` (default the last complete one).

    Without a complete wingbeat, the whole record (complete = False).
    """
    beats = wingbeats(theta)
    if not beats:
        if wingbeat not in (None, 0, -1):
            raise ValueError("the record holds no complete wingbeat")
        return 0, len(theta), False
    if wingbeat is None:
        wingbeat = -1
    try:
        a, b = beats[wingbeat]
    except IndexError:
        raise ValueError(
            f"wingbeat {wingbeat} out of range: the record holds {len(beats)} complete wingbeats"
        ) from None
    return a, b, True


def steps_at_angles(theta: np.ndarray, start: int, stop: int, angles_deg) -> np.ndarray:
    """Step index in [start, stop) whose Theta is nearest (on the circle) to each angle."""
    th = np.mod(np.asarray(theta[start:stop], float), 2 * math.pi)
    out = []
    for a in np.radians(np.asarray(angles_deg, float)):
        diff = np.abs(np.angle(np.exp(1j * (th - a))))
        out.append(start + int(np.argmin(diff)))
    return np.array(out)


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
    p = _Painter(rp, width, height)
    try:
        com = p.com
        imgs = [
            [p.frame(k, _camera(com[k], **v), fovy=v.get("fovy")) for k in ks] for _, v in views
        ]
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
    p = _Painter(rp, width, height)
    try:
        com = p.com
        imgs = [
            [p.frame(k, _camera(com[k], **v), fovy=v.get("fovy")) for k in ks]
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
        cam = _camera(centre, **v)
        # Push the fog and far plane out with the camera, or a long flight vanishes in haze.
        # (Fog is copied into the GL context when the renderer is made: set it before.)
        ext = float(rp.mj.stat.extent)
        rp.mj.vis.map.fogstart = max(25.0, 2.0 * v["distance"]) / ext
        rp.mj.vis.map.fogend = max(400.0, 8.0 * v["distance"]) / ext
        rp.mj.vis.map.zfar = max(2000.0, 20.0 * v["distance"]) / ext
    p = _Painter(rp, width, height)
    try:
        for k in ks:
            c = _camera(com[k], **v) if follow else cam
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
