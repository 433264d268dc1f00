"""MJCF generation from the morphology, compilation, and the JAX-side model (``BirdModel``).

This is the only module where NumPy/MuJoCo structures become JAX arrays (as in MJX's ``io.py``).

The MJCF is built so that MJX needs no LAPACK call and no constraint rows (see README, "What the
simulator relies on"): ``jacobian="sparse"``, contacts and constraints disabled. Each joint's
``range`` holds its mechanical stops, [u_min - m, u_max + m] with m = ``Morphology.stop_margin``,
but no constraint row enforces them (``limited="false"``): the wingbeat generator never asks for an
angle outside [u_min, u_max] and the PD loop keeps the joints inside the stops (measured in flight:
``flight.joint_limit_report``, tests/test_flight.py).

``Physics(contact=True)`` (opt-in, for landing) turns contact and constraints on, adds explicit
contact pairs of the ground (and a perch bar) with ``CONTACT_GEOMS`` and the CG solver's
iterations (``contact_fields``); without it the MJCF is the flying model's, byte for byte.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import string
from importlib import resources

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_bird.physics import pytree
from mjx_bird.physics.constants import (
    JOINT_NAMES,
    NJOINT,
    ROOT_JOINT,
    SITE_NAMES,
    SURFACES,
    TRUNK_BODY,
    WING_JOINTS,
    WING_LINKS,
)
from mjx_bird.physics.morphology import Morphology, seagull_vehicle


#: The aerodynamic models ``Physics.aero`` may name.
AERO_MODELS = ("paper", "unsteady")


@dataclasses.dataclass(frozen=True)
class Physics:
    """Environment and integration settings (SI)."""

    flap_frequency_hz: float = 1.5  # paper Sec. 2.1: flown at 1.5 flaps/s
    steps_per_degree: int = 1  # physics steps per degree of wingbeat angle
    air_density: float = 1.225  # kg/m^3, ISA sea level
    gravity: float = 9.81  # m/s^2
    wind: tuple[float, float, float] = (0.0, 0.0, 0.0)  # air velocity in the world frame, m/s
    # Divergence thresholds: any |qvel| above this (m/s or rad/s) is treated as a blown-up state.
    qvel_limit: float = 500.0
    # Rigid-body dynamics: "tree" (mjx_bird.physics.dynamics: MuJoCo's algorithms with dense tree
    # matrices, fast when batched) or "mjx" (MJX's own fwd_position/fwd_velocity/euler). Same
    # physics (tests/test_dynamics.py); "mjx" is the reference.
    dynamics: str = "tree"
    # Solve of (M + h D) qacc = qfrc in the "tree" dynamics: "arrow" (``dynamics.solve_arrow``,
    # the block solve for a free root with serial chains; MJX's sparse LDL where M has another
    # structure) or "ldl" (MJX's sparse LDL always). Same accelerations; "arrow" is faster.
    solve: str = "arrow"
    # Contact (off by default: the flying model has no constraint rows). On, the ground plane and
    # the perch (if any) touch the trunk, head and tail geoms only, through MuJoCo's soft
    # contact; the wings never collide (``contact.wing_clearance`` measures them from geometry).
    # The step then runs MJX's own pipeline (collision, make_constraint, CG solve), so contact
    # needs ``dynamics="mjx"``: the "tree" dynamics has no constraint rows.
    contact: bool = False
    # Perch bar (with ``contact``): a capsule along the world y axis, (x, y, z, radius,
    # half_length) in m; None: the ground alone.
    perch: tuple[float, float, float, float, float] | None = None
    # CG iterations of the contact solve (MJX's solver, no LAPACK call; tolerance 1e-5, the
    # float32 floor) and of its line search.
    contact_iterations: int = 6
    contact_ls_iterations: int = 6
    # Aerodynamic model (``AERO_MODELS``): "paper", the paper's quasi-steady flat plates, Eqs.
    # (6)-(12) (``aero.paper``); "unsteady", finite-span strips with circulation lag, added mass,
    # dynamic stall and parasite drag (``aero.unsteady``, ``aero.vehicle``).
    aero: str = "paper"

    @property
    def timestep(self) -> float:
        """One degree of wingbeat is a whole number of physics steps: dt = 1 / (360 f n)."""
        return 1.0 / (360.0 * self.flap_frequency_hz * self.steps_per_degree)

    def validate(self) -> None:
        if not 0.05 <= self.flap_frequency_hz <= 20.0:
            raise ValueError(
                f"flap_frequency_hz must be in [0.05, 20] Hz, got {self.flap_frequency_hz}"
            )
        if (
            int(self.steps_per_degree) != self.steps_per_degree
            or not 1 <= self.steps_per_degree <= 64
        ):
            raise ValueError(
                f"steps_per_degree must be an integer in [1, 64], got {self.steps_per_degree}"
            )
        if self.dynamics not in ("tree", "mjx"):
            raise ValueError(f"dynamics must be 'tree' or 'mjx', got {self.dynamics!r}")
        if self.solve not in ("arrow", "ldl"):
            raise ValueError(f"solve must be 'arrow' or 'ldl', got {self.solve!r}")
        if self.perch is not None:
            if not self.contact:
                raise ValueError("a perch needs contact=True")
            if len(self.perch) != 5 or not all(math.isfinite(float(v)) for v in self.perch):
                raise ValueError(
                    f"perch must be 5 finite numbers (x, y, z, radius, half_length) m, "
                    f"got {self.perch}"
                )
            if not (0.005 <= self.perch[3] <= 1.0 and 0.01 <= self.perch[4] <= 50.0):
                raise ValueError(
                    f"perch radius must be in [0.005, 1] m and half_length in [0.01, 50] m, "
                    f"got {self.perch[3]}, {self.perch[4]}"
                )
        for name in ("contact_iterations", "contact_ls_iterations"):
            v = getattr(self, name)
            if int(v) != v or not 1 <= v <= 100:
                raise ValueError(f"{name} must be an integer in [1, 100], got {v}")
        if self.contact and self.dynamics != "mjx":
            raise ValueError(
                "contact needs dynamics='mjx' (MJX's collision and constraint solve; the 'tree' "
                "dynamics has no constraint rows)"
            )
        if self.aero not in AERO_MODELS:
            raise ValueError(f"aero must be one of {', '.join(AERO_MODELS)}, got {self.aero!r}")
        if not self.air_density >= 0:
            raise ValueError(f"air_density must be >= 0 kg/m^3, got {self.air_density}")


def _fmt(v) -> str:
    return " ".join(f"{float(x):.6g}" for x in np.atleast_1d(v))


def _mirror_axis(axis, side: str):
    # Reflection y -> -y maps a hinge axis (ax, ay, az) to (-ax, ay, -az) with the same angle.
    ax, ay, az = axis
    return (ax, ay, az) if side == "r" else (-ax, ay, -az)


# Hinge axes of the right wing's joints in their body frames (see morphology conventions).
_RIGHT_AXES = {
    "arm_dihedral": (-1.0, 0.0, 0.0),  # -y (span) rotated toward +z: wing up
    "arm_sweep": (0.0, 0.0, 1.0),  # -y toward +x: tip forward
    "arm_twist": (0.0, 1.0, 0.0),  # +x toward -z: leading edge down (pronation)
    "elbow_bend": (0.0, 0.0, -1.0),  # fold backward
    "forearm_twist": (0.0, 1.0, 0.0),
    "wrist_bend": (0.0, 0.0, -1.0),
}
# The joint at the root of each wing link (the shoulder carries three).
_LINK_JOINTS = {
    "upper_arm": ("arm_dihedral", "arm_sweep", "arm_twist"),
    "forearm": ("elbow_bend",),
    "forearm_twist": ("forearm_twist",),
    "hand": ("wrist_bend",),
}


def _plate_inertia(m: float, length_x: float, width_y: float):
    ixx, iyy, it = m * width_y**2 / 12.0, m * length_x**2 / 12.0, m * 1e-4 / 12.0
    return (ixx + it, iyy + it, ixx + iyy)


def _joint_xml(morph: Morphology, name: str, axis, pos=(0.0, 0.0, 0.0)) -> str:
    """A hinge of Table 2: ``range`` holds the mechanical stops, no constraint row enforces them."""
    k = JOINT_NAMES.index(name)
    lo, hi = morph.joint_limits[k]
    lo, hi = lo - morph.stop_margin, hi + morph.stop_margin  # mechanical stops
    return (
        f'<joint name="{name}" type="hinge" pos="{_fmt(pos)}" axis="{_fmt(axis)}" '
        f'limited="false" range="{lo:.6g} {hi:.6g}" armature="{morph.armature[k]:.6g}" '
        f'damping="{morph.damping[k]:.6g}"/>'
    )


def _wing_link_xml(morph: Morphology, side: str, k: int, link: str) -> str:
    """The opening tag and contents of wing link ``k``: joints, inertia, bone, feathers, site."""
    sgn = -1.0 if side == "r" else 1.0
    L, c, m = morph.seg_length[k], morph.seg_chord[k], morph.seg_mass[k]
    joints = "".join(
        _joint_xml(morph, f"{side}_{j}", _mirror_axis(_RIGHT_AXES[j], side))
        for j in _LINK_JOINTS[link]
    )
    # Thin-plate inertia about the segment's own centre; mass centre slightly behind the
    # bone (the quarter-chord line at x = 0), feathers are lighter than bone.
    # (a 1 cm plate thickness keeps the triangle inequality strict after rounding)
    ixx, iyy, it = m * L * L / 12.0, m * c * c / 12.0, m * 1e-4 / 12.0
    inertial = (
        f'<inertial pos="{_fmt((-0.1 * c, sgn * L / 2, 0.0))}" mass="{m:.6g}" '
        f'diaginertia="{_fmt((ixx + it, iyy + it, ixx + iyy))}"/>'
    )
    bone_r = 0.012 if k < 2 else 0.008
    bone = (
        f'<geom type="capsule" fromto="0 0 0 0 {sgn * L:.6g} 0" size="{bone_r}" '
        f'material="bone" mass="0"/>'
    )
    # Feather planform: leading edge c/4 ahead of the bone, trailing edge 3c/4 behind.
    # Two 2 mm layers, grey mantle on top and white underneath, as a gull's wing; the hand
    # keeps its box on the inner 55 % and ends in a black semi-elliptic tip (thinner than
    # the box so only its outer half shows) with a white "mirror" spot.
    xf = -0.25 * c
    ext = 0.55 * L if link == "hand" else L
    feather = "".join(
        f'<geom type="box" pos="{_fmt((xf, sgn * ext / 2, z))}" '
        f'size="{_fmt((c / 2, ext / 2, 0.002))}" material="{mat}" mass="0"/>'
        for z, mat in ((0.002, "mantle"), (-0.002, "feather"))
    )
    if link == "hand":
        feather += (
            f'<geom type="ellipsoid" pos="{_fmt((xf, sgn * 0.55 * L, 0.0))}" '
            f'size="{_fmt((c / 2, 0.45 * L, 0.0035))}" material="primaries" mass="0"/>'
            f'<geom type="ellipsoid" pos="{_fmt((xf - 0.05 * c, sgn * 0.86 * L, 0.0))}" '
            f'size="{_fmt((0.1 * c, 0.06 * L, 0.0037))}" material="feather" mass="0"/>'
        )
    # Aerodynamic site: centre on the quarter-chord line at mid-segment (force point),
    # z axis = dorsal normal, planform 4 sx sy = c L.
    site = (
        f'<site name="aero_{side}_{link}" type="box" group="4" '
        f'pos="{_fmt((0.0, sgn * L / 2, 0.0))}" size="{_fmt((c / 2, L / 2, 0.002))}" '
        f'rgba="1 0.3 0.3 0.4"/>'
    )
    return f"{joints}{inertial}{bone}{feather}{site}"


def _wing_xml(morph: Morphology, side: str) -> str:
    """The serial chain of one wing's four links, each body nested in the previous one."""
    sgn = -1.0 if side == "r" else 1.0
    inc = morph.wing_incidence
    # Incidence: rotation about +y by -inc (nose-up); the same for both sides under the mirror.
    quat = (math.cos(-inc / 2), 0.0, math.sin(-inc / 2), 0.0)
    open_tags = []
    pos = (0.0, sgn * morph.shoulder_y, morph.shoulder_z)
    for k, link in enumerate(WING_LINKS):
        body_attr = f'name="{side}_{link}" pos="{_fmt(pos)}"'
        if k == 0:
            body_attr += f' quat="{_fmt(quat)}"'
        open_tags.append(f"<body {body_attr}>{_wing_link_xml(morph, side, k, link)}")
        pos = (0.0, sgn * morph.seg_length[k], 0.0)
    return "".join(open_tags) + "</body>" * len(WING_LINKS)


def _tail_xml(morph: Morphology, contact: bool = False) -> str:
    R = morph.tail_length
    xc = morph.tail_centroid_frac * R
    # Tail box: nominal planform at zero spread (the aero uses Eqs. 11-12 instead, see aero.py).
    phi0 = morph.tail_limits[1][1]  # u_bar_14, rad: the fan's opening at q15 = 0
    s0 = R * R * phi0 / 2.0  # sector area pi R^2 phi/(2 pi)
    half_w = s0 / (4.0 * R / 2.0)
    inc_t = morph.tail_incidence
    tail_name = 'name="tail_fan" ' if contact else ""
    tquat = (math.cos(-inc_t / 2), 0.0, math.sin(-inc_t / 2), 0.0)
    return (
        f'<body name="tail" pos="{_fmt((morph.tail_root_x, 0.0, 0.0))}" quat="{_fmt(tquat)}">'
        + _joint_xml(morph, "tail_bend", (0.0, 1.0, 0.0))
        + _joint_xml(morph, "tail_twist", (1.0, 0.0, 0.0))
        # The spread hinge turns the fan about its own centroid and normal, so opening it changes
        # the area (Eqs. 11-12) without swinging the surface sideways.
        + _joint_xml(morph, "tail_spread", (0.0, 0.0, 1.0), pos=(-xc, 0.0, 0.0))
        + f'<inertial pos="{_fmt((-xc, 0, 0))}" mass="{morph.tail_mass:.6g}" '
        f'diaginertia="{_fmt(_plate_inertia(morph.tail_mass, R, 2 * half_w))}"/>'
        + f'<geom {tail_name}type="box" pos="{_fmt((-R / 2, 0, 0))}" size="{_fmt((R / 2, 0.6 * half_w, 0.003))}" material="feather" mass="0"/>'
        + f'<site name="aero_tail" type="box" group="4" pos="{_fmt((-xc, 0, 0))}" '
        f'size="{_fmt((R / 2, half_w, 0.002))}" rgba="1 0.3 0.3 0.4"/>' + "</body>"
    )


def _trunk_xml(morph: Morphology, free: bool, trunk_pitch: float, contact: bool = False) -> str:
    """The trunk (ellipsoid body, head, beak, eyes) carrying both wings and the tail; with
    ``contact`` its body, head and beak geoms are named (``CONTACT_GEOMS``) for the contact pairs."""
    a, b, c = morph.trunk_semi_axes
    mt = morph.trunk_mass
    trunk_inertia = (mt * (b * b + c * c) / 5, mt * (a * a + c * c) / 5, mt * (a * a + b * b) / 5)
    root = f'<freejoint name="{ROOT_JOINT}"/>' if free else ""
    tp = -trunk_pitch / 2
    trunk_quat = "" if free else f'quat="{math.cos(tp):.9g} 0 {math.sin(tp):.9g} 0"'
    eye = (a * 0.95 + 0.41 * b, 0.465 * b, c * 0.6 + 0.225 * b)

    def _name(n):
        return f'name="{n}" ' if contact else ""

    lines = [
        f'<body name="{TRUNK_BODY}" pos="0 0 {morph.perch_height:.6g}" {trunk_quat}>',
        root,
        f'<inertial pos="{morph.trunk_com_x:.6g} 0 0" mass="{mt:.6g}" diaginertia="{_fmt(trunk_inertia)}"/>',
        f'<geom {_name("trunk_body")}type="ellipsoid" size="{_fmt((a, b, c))}" material="body" mass="0"/>',
        f'<geom {_name("trunk_head")}type="sphere" pos="{a * 0.95:.6g} 0 {c * 0.6:.6g}" size="{b * 0.75:.6g}" material="body" mass="0"/>',
        f'<geom {_name("trunk_beak")}type="capsule" fromto="{a * 1.2:.6g} 0 {c * 0.55:.6g} {a * 1.45:.6g} 0 {c * 0.45:.6g}" size="0.012" material="beak" mass="0"/>',
        f'<geom type="sphere" pos="{eye[0]:.6g} {eye[1]:.6g} {eye[2]:.6g}" size="{0.12 * b:.6g}" material="eye" mass="0"/>',
        f'<geom type="sphere" pos="{eye[0]:.6g} {-eye[1]:.6g} {eye[2]:.6g}" size="{0.12 * b:.6g}" material="eye" mass="0"/>',
        f'<site name="com_marker" pos="{morph.trunk_com_x:.6g} 0 0" size="0.01" group="5"/>',
        _wing_xml(morph, "r"),
        _wing_xml(morph, "l"),
        _tail_xml(morph, contact),
    ]
    return "\n      ".join(lines) + "\n    </body>"


def _actuators_xml(morph: Morphology) -> str:
    return "".join(
        f'<motor name="{n}" joint="{n}" gear="1" ctrllimited="true" ctrlrange="{-t:.6g} {t:.6g}"/>'
        for n, t in zip(JOINT_NAMES, morph.torque_limit)
    )


#: Geoms that touch the ground and the perch (with ``Physics.contact``): the trunk's body, head
#: and beak and the tail fan. The wings never collide.
CONTACT_GEOMS = ("trunk_body", "trunk_head", "trunk_beak", "tail_fan")
#: The flag element of the flying model: no contact, no constraint rows.
_FLYING_FLAGS = 'contact="disable" constraint="disable" frictionloss="disable" limit="disable"'


def contact_fields(physics: Physics) -> dict:
    """Template fields of the contact: the solver options, the perch geom and the explicit
    contact pairs (ground and perch against ``CONTACT_GEOMS``); empty without contact, so the
    flying model's MJCF is unchanged."""
    if not physics.contact:
        return {
            "iterations": "1",
            "ls_iterations": "",
            "flags": _FLYING_FLAGS,
            "perch": "",
            "contact": "",
        }
    perch, against = "", ["ground"]
    if physics.perch is not None:
        x, y, z, r, half = physics.perch
        perch = (
            f'\n    <geom name="perch" type="capsule" fromto="{_fmt((x, y - half, z))} '
            f'{_fmt((x, y + half, z))}" size="{r:.6g}" rgba="0.45 0.3 0.2 1" group="0"/>'
        )
        against.append("perch")
    pairs = "".join(f'<pair geom1="{w}" geom2="{g}"/>' for w in against for g in CONTACT_GEOMS)
    return {
        "iterations": str(physics.contact_iterations),
        "ls_iterations": f' ls_iterations="{physics.contact_ls_iterations}"',
        "flags": 'frictionloss="disable" limit="disable"',
        "perch": perch,
        "contact": f"\n  <contact>{pairs}</contact>",
    }


@functools.lru_cache(maxsize=1)
def _template() -> string.Template:
    """``data/vehicle.xml``: compiler, physics options, defaults, visual settings, assets, the
    world; ``$name``, ``$timestep``, ``$gravity_z``, ``$tail_phi``, ``$trunk``, ``$actuators``
    are filled in by ``build_mjcf``."""
    return string.Template(resources.files("mjx_bird").joinpath("data/vehicle.xml").read_text())


def build_mjcf(
    morph: Morphology | None = None,
    physics: Physics | None = None,
    free: bool = True,
    trunk_pitch: float = 0.0,
) -> str:
    """Return the MJCF (XML string) of the vehicle: the package's template (``data/vehicle.xml``)
    with the kinematic tree emitted from the morphology.

    ``free=False`` welds the trunk to the world at pitch ``trunk_pitch`` (rad, nose-up): a wind
    tunnel for trim analysis.
    """
    morph = morph or seagull_vehicle()
    physics = physics or Physics()
    morph.validate()
    physics.validate()
    return _template().substitute(
        **contact_fields(physics),
        name=morph.name,
        timestep=f"{physics.timestep:.9g}",
        gravity_z=f"{-physics.gravity:.6g}",
        tail_phi=f"{morph.tail_phi_gain:.6g} {morph.tail_limits[1][1]:.9g}",
        trunk=_trunk_xml(morph, free, trunk_pitch, physics.contact),
        actuators=_actuators_xml(morph),
    )


@pytree.dataclass
class BirdModel:
    """Everything the JAX functions need: the MJX model plus per-joint and per-site constants.

    Array fields are pytree leaves (so gains or areas can be differentiated); index tuples and
    configs are static.
    """

    mx: mjx.Model
    kp: jax.Array  # (15,) N m/rad, Eq. (26)
    kd: jax.Array  # (15,) N m s/rad, Eq. (26)
    torque_limit: jax.Array  # (15,) N m
    q_min: jax.Array  # (15,) rad, u_min of Table 2
    q_max: jax.Array  # (15,) rad, u_max
    site_area: jax.Array  # (9,) m^2, 4 sx sy of each aero site
    qpos_adr: tuple[int, ...] = pytree.field(pytree_node=False)
    dof_adr: tuple[int, ...] = pytree.field(pytree_node=False)
    site_id: tuple[int, ...] = pytree.field(pytree_node=False)
    site_body: tuple[int, ...] = pytree.field(pytree_node=False)
    trunk_id: int = pytree.field(pytree_node=False)
    nbody: int = pytree.field(pytree_node=False)
    morph: Morphology = pytree.field(pytree_node=False)
    physics: Physics = pytree.field(pytree_node=False)
    xml: str = pytree.field(pytree_node=False)

    @property
    def dt(self) -> float:
        return self.physics.timestep


@dataclasses.dataclass(frozen=True)
class Compiled:
    """The C MuJoCo model and its JAX counterpart, built once."""

    mj: mujoco.MjModel
    bird: BirdModel


def compile_mj(morph: Morphology | None = None, physics: Physics | None = None, **kw):
    xml = build_mjcf(morph, physics, **kw)
    return mujoco.MjModel.from_xml_string(xml), xml


def servo_gains(mj: mujoco.MjModel, morph: Morphology) -> tuple[np.ndarray, np.ndarray]:
    """PD gains of Eq. (26) from the joint-space inertia diagonal at the reference pose.

    kp_i = M_ii w^2, kd_i = 2 zeta w M_ii with w = 2 pi f_servo: each joint, loaded by the links
    it carries (and its armature), behaves as a second-order servo of bandwidth f_servo.
    """
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    M = np.zeros((mj.nv, mj.nv))
    mujoco.mj_fullM(mj, d, M)
    dof = [mj.jnt_dofadr[mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in JOINT_NAMES]
    mii = np.diag(M)[dof]
    w = 2 * math.pi * morph.servo_frequency_hz
    return mii * w * w, 2 * morph.servo_damping_ratio * w * mii


def build(morph: Morphology | None = None, physics: Physics | None = None, **kw) -> Compiled:
    """Build the vehicle: MJCF -> MjModel -> BirdModel (MJX). ``kw`` go to ``build_mjcf``."""
    morph = morph or seagull_vehicle()
    physics = physics or Physics()
    mj, xml = compile_mj(morph, physics, **kw)  # build_mjcf validates morph and physics
    if physics.dynamics == "tree":
        from mjx_bird.physics import dynamics

        dynamics.check_model(mj)

    def jid(n):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, n)

    def sid(n):
        return mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, n)

    site_id = tuple(sid(n) for n in SITE_NAMES)
    if min(site_id) < 0:
        raise RuntimeError("model lacks an aero_<surface> site")
    area = np.array([4 * mj.site_size[i, 0] * mj.site_size[i, 1] for i in site_id])
    kp, kd = servo_gains(mj, morph)
    lims = np.array(morph.joint_limits)
    bird = BirdModel(
        # on this process's first device (MJX's default is process 0's in a multi-process job)
        mx=mjx.put_model(mj, impl="jax", device=jax.local_devices()[0]),
        kp=jnp.asarray(kp, jnp.float32),
        kd=jnp.asarray(kd, jnp.float32),
        torque_limit=jnp.asarray(morph.torque_limit, jnp.float32),
        q_min=jnp.asarray(lims[:, 0], jnp.float32),
        q_max=jnp.asarray(lims[:, 1], jnp.float32),
        site_area=jnp.asarray(area, jnp.float32),
        qpos_adr=tuple(int(mj.jnt_qposadr[jid(n)]) for n in JOINT_NAMES),
        dof_adr=tuple(int(mj.jnt_dofadr[jid(n)]) for n in JOINT_NAMES),
        site_id=site_id,
        site_body=tuple(int(mj.site_bodyid[i]) for i in site_id),
        trunk_id=mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, TRUNK_BODY),
        nbody=mj.nbody,
        morph=morph,
        physics=physics,
        xml=xml,
    )
    return Compiled(mj=mj, bird=bird)


# ----------------------------------------------------------------------------------------------
# Geometry from the compiled model: Pennycuick's Eq. (1)
# ----------------------------------------------------------------------------------------------


def wing_geometry(mj: mujoco.MjModel) -> dict:
    """Span, wing area and mass measured on the compiled model at the reference pose.

    span: tip-to-tip extent (y) of the 8 wing aero-site boxes; area: sum of their planforms
    4 sx sy; mass: sum of body masses.
    """
    d = mujoco.MjData(mj)
    mujoco.mj_forward(mj, d)
    ys, area = [], 0.0
    for s in SURFACES[:-1]:
        i = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, f"aero_{s}")
        sx, sy = mj.site_size[i, :2]
        area += 4 * sx * sy
        R = d.site_xmat[i].reshape(3, 3)
        for cx in (-sx, sx):
            for cy in (-sy, sy):
                ys.append((d.site_xpos[i] + R @ np.array([cx, cy, 0.0]))[1])
    mass = float(np.sum(mj.body_mass))
    span = float(max(ys) - min(ys))
    return {"mass_kg": mass, "span_m": span, "wing_area_m2": float(area)}


def pennycuick_frequency(mass: float, span: float, area: float, rho=1.225, g=9.81) -> float:
    """Eq. (1): f = 1.08 (1/b) (m/rho)^(1/3) (g^2/S)^(1/4), Hz."""
    return 1.08 / span * (mass / rho) ** (1.0 / 3.0) * (g * g / area) ** 0.25


#: The slowest wingbeat allowed, as a fraction of Pennycuick's Eq. (1) frequency f_P: the
#: default vehicle holds altitude 60 s at 1.2 Hz = 0.71 f_P and hits the ground at 1.0 Hz =
#: 0.59 f_P (8.75 s) and 0.85 Hz (7.79 s), docs/results/envelope/README.md.
FREQUENCY_LOW = 0.7
#: Servo periods per wingbeat at the fastest wingbeat allowed: f <= f_servo / 4.
SERVO_PERIODS = 4.0


def frequency_range(
    mj: mujoco.MjModel, morph: Morphology, rho=1.225, g=9.81
) -> tuple[float, float]:
    """The wingbeat frequencies (Hz) the vehicle may be commanded: [0.7 f_P, f_servo / 4].

    f_P is Eq. (1) on the compiled model: the paper takes it as the most a bird flaps, and it
    scales the lower end with the vehicle's size (mass, span, area), where the fraction 0.7 is
    measured (``FREQUENCY_LOW``): slower, the largest Delta no longer makes up the power a slower
    stroke loses. The upper end is the servo's: each joint's PD loop of Eq. (26), with its rate
    feed-forward, leaves a tracking error |e / q_d| = r^2 / sqrt((1 - r^2)^2 + (2 zeta r)^2) at
    r = f / f_servo, 6 % of the stroke at r = 1/4 (zeta = 0.7) and 14 % at r = 3/8, and the
    inertial torques grow as f^2.
    """
    geo = wing_geometry(mj)
    f_p = pennycuick_frequency(geo["mass_kg"], geo["span_m"], geo["wing_area_m2"], rho, g)
    return FREQUENCY_LOW * f_p, morph.servo_frequency_hz / SERVO_PERIODS


def describe(compiled: Compiled) -> dict:
    """Mass, span, area, aspect ratio, wing loading, Eq. (1) frequency and the 15 joints."""
    mj, bird = compiled.mj, compiled.bird
    geo = wing_geometry(mj)
    ph = bird.physics
    f = pennycuick_frequency(
        geo["mass_kg"], geo["span_m"], geo["wing_area_m2"], ph.air_density, ph.gravity
    )
    f_range = frequency_range(mj, bird.morph, ph.air_density, ph.gravity)
    joints = []
    for i, n in enumerate(JOINT_NAMES):
        joints.append(
            {
                "number": i + 1,
                "name": n,
                "u_min_deg": math.degrees(float(bird.q_min[i])),
                "u_max_deg": math.degrees(float(bird.q_max[i])),
                "kp_Nm_per_rad": float(bird.kp[i]),
                "kd_Nms_per_rad": float(bird.kd[i]),
                "torque_limit_Nm": float(bird.torque_limit[i]),
            }
        )
    return {
        **geo,
        "aspect_ratio": geo["span_m"] ** 2 / geo["wing_area_m2"],
        "wing_loading_N_per_m2": geo["mass_kg"] * ph.gravity / geo["wing_area_m2"],
        "pennycuick_frequency_hz": f,
        "flap_frequency_hz": ph.flap_frequency_hz,
        "frequency_range_hz": list(f_range),
        "timestep_s": ph.timestep,
        "steps_per_degree": ph.steps_per_degree,
        "nq": mj.nq,
        "nv": mj.nv,
        "nu": mj.nu,
        "joints": joints,
        "wing_joint_order": list(WING_JOINTS),
        "njoint": NJOINT,
    }
