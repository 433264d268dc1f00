"""The vehicle's MJCF, generated from the morphology, and the environment settings it is built with
(``Physics``: wingbeat frequency and steps, air, gravity, dynamics, contact).

The MJCF is built so that MJX needs no LAPACK call and no constraint rows (see README, "What the
simulator relies on"): ``jacobian="sparse"``, contacts and constraints disabled. Each joint's
``range`` holds its mechanical stops, [u_min - m, u_max + m] with m = ``Morphology.stop_margin``,
but no constraint row enforces them (``limited="false"``): the wingbeat generator never asks for an
angle outside [u_min, u_max] and the PD loop keeps the joints inside the stops (measured in flight:
``flight.joint_limit_report``, tests/test_flight.py).

``Physics(contact=True)`` (opt-in, for landing) turns contact and constraints on, adds explicit
contact pairs of the ground (and a perch bar) with ``CONTACT_GEOMS`` and the CG solver's
iterations (``contact_fields``); without it the MJCF is the flying model's, byte for byte.
Compiled by ``mjx_bird.physics.model``.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import string
from importlib import resources

import numpy as np

from mjx_bird.physics.constants import JOINT_NAMES, ROOT_JOINT, TRUNK_BODY, WING_LINKS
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
