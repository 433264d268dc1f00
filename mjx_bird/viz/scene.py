"""The scene of a flight record: the model dressed for drawing (``load``, ``Replay``), the
decorations added to MuJoCo's scene, one offscreen painter (``Painter``) and one picture
(``frame``). Contact sheets and videos are drawn from it by ``mjx_bird.viz.render``.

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
``Painter.frame``).
"""

from __future__ import annotations

import os
import sys

os.environ.setdefault("MUJOCO_GL", "egl")

import copy  # noqa: E402
import dataclasses  # noqa: E402
import itertools  # noqa: E402
import math  # noqa: E402
import xml.etree.ElementTree as ET  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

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


def add_tail_fan(scene, rp: Replay, d: mujoco.MjData) -> None:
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


def camera(lookat, azimuth, elevation, distance, fovy=None) -> mujoco.MjvCamera:
    # fovy (vertical field of view, deg) is a model setting, applied by Painter.frame.
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.azimuth, cam.elevation, cam.distance = azimuth, elevation, distance
    return cam


class Painter:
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
            add_tail_fan(sc, rp, d)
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
    p = Painter(rp, width, height)
    try:
        des = None if desired_path is None else np.asarray(desired_path, float).reshape(-1, 3)
        v = {**ISO_VIEW, **(view or {})}
        return p.frame(k, camera(p.com[k], **v), des, 0.0035 * v["distance"], v.get("fovy"))
    finally:
        p.close()
