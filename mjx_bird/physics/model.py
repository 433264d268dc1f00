"""Compilation of the MJCF (``mjx_bird.physics.mjcf``) and the JAX-side model (``BirdModel``), the
PD gains of Eq. (26), the wing geometry and the Eq. (1) frequency range.

This is the only module where NumPy/MuJoCo structures become JAX arrays (as in MJX's ``io.py``).
``Physics`` (the environment settings) is defined in ``mjx_bird.physics.mjcf``, beside the MJCF
it shapes; ``BirdModel.physics`` holds one.
"""

from __future__ import annotations

import dataclasses
import math

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import mjx

from mjx_bird.physics import pytree
from mjx_bird.physics.constants import (
    JOINT_NAMES,
    NJOINT,
    SITE_NAMES,
    SURFACES,
    TRUNK_BODY,
    WING_JOINTS,
)
from mjx_bird.physics.mjcf import AERO_MODELS, Physics, build_mjcf  # noqa: F401  (model.AERO_MODELS)
from mjx_bird.physics.morphology import Morphology, seagull_vehicle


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


def planform_of(morph: Morphology) -> dict:
    """``wing_geometry``'s span, wing area and mass from the ``Morphology`` alone, without
    compiling the model: the flat wing's tip-to-tip extent 2 (shoulder_y + sum of the segment
    lengths), the segments' planforms 2 sum(length chord), the bodies' masses (trunk, 2 x 4
    segments, tail). Equal to the compiled model's at its reference pose (tests/test_model.py)."""
    span = 2.0 * (morph.shoulder_y + sum(morph.seg_length))
    area = 2.0 * sum(length * chord for length, chord in zip(morph.seg_length, morph.seg_chord))
    mass = morph.trunk_mass + 2.0 * sum(morph.seg_mass) + morph.tail_mass
    return {"mass_kg": float(mass), "span_m": float(span), "wing_area_m2": float(area)}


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
    mj: mujoco.MjModel | None, morph: Morphology, rho=1.225, g=9.81
) -> tuple[float, float]:
    """The wingbeat frequencies (Hz) the vehicle may be commanded: [0.7 f_P, f_servo / 4].

    f_P is Eq. (1) on the compiled model ``mj`` (None: on the ``Morphology``'s own planform,
    ``planform_of``, the same figures with nothing compiled): the paper takes it as the most a bird flaps, and it
    scales the lower end with the vehicle's size (mass, span, area), where the fraction 0.7 is
    measured (``FREQUENCY_LOW``): slower, the largest Delta no longer makes up the power a slower
    stroke loses. The upper end is the servo's: each joint's PD loop of Eq. (26), with its rate
    feed-forward, leaves a tracking error |e / q_d| = r^2 / sqrt((1 - r^2)^2 + (2 zeta r)^2) at
    r = f / f_servo, 6 % of the stroke at r = 1/4 (zeta = 0.7) and 14 % at r = 3/8, and the
    inertial torques grow as f^2.
    """
    geo = planform_of(morph) if mj is None else wing_geometry(mj)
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
