"""Morphology of the seagull-like vehicle: dimensions, masses, joint limits, actuation (SI units).

The paper (Sec. 2) gives the structure (9 links, 15 DOF) and the wingbeat frequency (1.7 Hz
natural, 1.5 Hz flown) but not the dimensions. We pick dimensions that reproduce its numbers
through Pennycuick's Eq. (1): the default preset ``seagull_vehicle`` is a large, lightly loaded
vehicle (about 1.0 kg, 2.2 m span, 0.52 m^2, so Eq. (1) gives about 1.7 Hz); ``herring_gull`` is a
real bird (about 1.0 kg, 1.4 m, 0.21 m^2, about 3.3 Hz; Pennycuick 2008, "Modelling the flying
bird", Table of gull measurements).

Conventions (body frame: x forward, y left, z up):
- arm dihedral (joints 1, 7): positive raises the wing; 0 -> -90 deg is the down-stroke,
  0 -> +90 deg the up-stroke (paper, Sec. 2).
- arm sweep (2, 8): positive moves the wing tip forward.
- arm / forearm twist (3, 9 / 5, 11): positive pronates (leading edge down).
- elbow / wrist bend (4, 10 / 6, 12): positive folds the distal segment backward.
- tail bend (13): positive raises the tail's trailing edge; tail twist (14): positive rolls the
  tail right side down; tail spread (15): opening of the fan (Eqs. 11-12).
"""

from __future__ import annotations

import dataclasses
import math

from mjx_bird.physics.constants import JOINT_NAMES, NJOINT

DEG = math.pi / 180.0


def _deg(*values: float) -> tuple[float, ...]:
    return tuple(v * DEG for v in values)


@dataclasses.dataclass(frozen=True)
class Morphology:
    """The vehicle. Every length in m, mass in kg, angle in rad, torque in N m."""

    name: str = "seagull_vehicle"

    # --- trunk (link 0, free-flying) ---
    # Ellipsoid semi-axes: a gull's body is about 0.35 m long and 0.11 m wide
    # (Pennycuick 2008); scaled up slightly for the larger vehicle.
    trunk_semi_axes: tuple[float, float, float] = (0.22, 0.065, 0.06)
    trunk_mass: float = 0.72  # total 1.0 kg less wings (2 x 0.12) and tail (0.04)
    # Trunk centre of mass ahead of the shoulder line: puts the vehicle's mass centre ahead of the
    # wing's aerodynamic centre (quarter chord on the shoulder line), i.e. a positive static margin.
    trunk_com_x: float = 0.035
    # Shoulder joint: half the trunk width out from the centre line, slightly above the centre.
    shoulder_y: float = 0.06
    shoulder_z: float = 0.02
    # Wing root incidence relative to the trunk x axis (nose-up), a few degrees as in gulls.
    wing_incidence: float = 4.0 * DEG

    # --- wings (links 1-4 per side: upper arm, forearm, forearm-twist segment, hand) ---
    # Lengths sum to the semispan 1.04 m so that span = 2 (0.06 + 1.04) = 2.2 m.
    seg_length: tuple[float, float, float, float] = (0.22, 0.24, 0.18, 0.40)
    # Chords: area per wing 0.26 m^2 (0.52 m^2 both wings), tapering to the hand.
    seg_chord: tuple[float, float, float, float] = (0.30, 0.28, 0.26, 0.20)
    # Masses: 0.12 kg per wing (12 % of total mass, gulls 10-15 %), concentrated proximally.
    seg_mass: tuple[float, float, float, float] = (0.045, 0.035, 0.020, 0.020)

    # --- tail (link 9) ---
    # A tail volume S_t l_t / (S c) of ~0.18 (fan 65 deg open) gives a passively stable glide
    # (a damped phugoid from 7 m/s, measured); the first 0.22 m tail (~0.04) did not.
    tail_length: float = 0.30  # fan radius R of Eq. (11), m
    tail_mass: float = 0.04
    tail_root_x: float = -0.22  # tail root behind the shoulder line, m
    tail_incidence: float = 0.0 * DEG
    # Eq. (12) as printed: phi = 1.78 * max(q13, q14) + u_bar_14 (degrees). We read the variable as
    # the spread joint q15 (the paper's Fig. 8c); see aero.tail_area. Fan centroid at 0.62 R.
    tail_phi_gain: float = 1.78
    tail_centroid_frac: float = 0.62

    # --- joint limits of the 15 joints, paper's numbering (Table 2); mirrored for the left wing ---
    # (u_min, u_max) per wing joint: dihedral, sweep, twist, elbow, forearm twist, wrist.
    wing_limits: tuple[tuple[float, float], ...] = (
        # These limits are also the wingbeat's shape: Eqs. (2)-(3) scale them by Delta. Chosen by a
        # wind-tunnel search over the twist, fold and sweep ranges (trunk held at 0 deg pitch in a
        # 6 m/s wind, Delta ~ 0.45): mean lift = weight, thrust ~3 N, pitch moment ~0; see
        # docs/design.md. Most of the twist is supination in the up-stroke, which unloads it.
        _deg(-90.0, 90.0),  # 1 arm dihedral: the paper's +/-90 deg stroke
        _deg(-15.0, 25.0),  # 2 arm sweep: forward in the down-stroke, back in the up-stroke
        _deg(-30.0, 20.0),  # 3 arm twist (pronation +); headroom for roll control
        _deg(0.0, 10.0),  # 4 elbow bend (fold +)
        _deg(-15.0, 15.0),  # 5 forearm twist (pronation +)
        _deg(0.0, 55.0),  # 6 wrist bend (fold +): the hand folds back in the up-stroke
    )
    # Mechanical stops of the MJCF joints lie this far outside [u_min, u_max]: the generator never
    # asks for an angle beyond u_min/u_max, and the PD servo's tracking error under load (measured
    # at most ~2.6 deg, at the wrist, in a 60 s flight) stays inside the stops.
    stop_margin: float = 5.0 * DEG
    tail_limits: tuple[tuple[float, float], ...] = (
        _deg(-30.0, 30.0),  # 13 tail bend
        _deg(-30.0, 30.0),  # 14 tail twist
        _deg(0.0, 40.0),  # 15 tail spread
    )

    # --- actuation, Eq. (25): tau = (I + eta^2 I_m) qdd + (b + eta^2 b_m) qd, eta = 1 ---
    # Motor inertia I_m (armature, kg m^2) and damping b + b_m (N m s/rad), per wing joint.
    wing_armature: tuple[float, ...] = (0.004, 0.004, 0.002, 0.002, 0.001, 0.001)
    tail_armature: tuple[float, ...] = (0.0005, 0.0005, 0.0002)
    wing_damping: tuple[float, ...] = (0.02, 0.02, 0.01, 0.01, 0.005, 0.005)
    tail_damping: tuple[float, ...] = (0.003, 0.003, 0.001)
    # Torque limits: the shoulder carries half the weight at a load factor of 2 at the wing's
    # centre of pressure (~0.45 m) = 4.4 N m, plus the inertial torque of a 45 deg, 1.5 Hz stroke
    # (~2.4 N m): 7 N m, doubled for margin. Distal joints carry smaller moments; the tail a few
    # tenths of a newton at 0.15 m.
    wing_torque_limit: tuple[float, ...] = (15.0, 8.0, 4.0, 6.0, 2.0, 3.0)
    tail_torque_limit: tuple[float, ...] = (1.0, 1.0, 0.5)
    # PD gains Eq. (26) are set from the joint-space inertia M_ii of the compiled model:
    # kp = M_ii w^2, kd = 2 zeta w M_ii, a servo bandwidth of 8 Hz (5x the 1.5 Hz wingbeat).
    servo_frequency_hz: float = 8.0
    servo_damping_ratio: float = 0.7

    # --- release (free flight starts at rest from a perch) ---
    perch_height: float = 10.0

    @property
    def joint_limits(self) -> tuple[tuple[float, float], ...]:
        """(u_min, u_max) of the 15 joints in the paper's numbering, rad."""
        return self.wing_limits + self.wing_limits + self.tail_limits

    @property
    def armature(self) -> tuple[float, ...]:
        return self.wing_armature * 2 + self.tail_armature

    @property
    def damping(self) -> tuple[float, ...]:
        return self.wing_damping * 2 + self.tail_damping

    @property
    def torque_limit(self) -> tuple[float, ...]:
        return self.wing_torque_limit * 2 + self.tail_torque_limit

    @property
    def semispan(self) -> float:
        return self.shoulder_y + sum(self.seg_length)

    @property
    def total_mass(self) -> float:
        return self.trunk_mass + 2 * sum(self.seg_mass) + self.tail_mass

    def validate(self) -> None:
        """Raise ValueError naming the first inconsistent value."""
        for name in ("trunk_mass", "tail_mass", "tail_length", "perch_height"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Morphology.{name} must be > 0, got {getattr(self, name)}")
        for field in ("seg_length", "seg_chord", "seg_mass"):
            vals = getattr(self, field)
            if len(vals) != 4 or any(not v > 0 for v in vals):
                raise ValueError(f"Morphology.{field} must be 4 positive values, got {vals}")
        lims = self.joint_limits
        if len(lims) != NJOINT:
            raise ValueError(f"need {NJOINT} joint limits, got {len(lims)}")
        for name, (lo, hi) in zip(JOINT_NAMES, lims):
            if not lo < hi:
                raise ValueError(f"joint {name}: u_min {lo} must be < u_max {hi}")


def seagull_vehicle() -> Morphology:
    """Default preset: ~1.0 kg, 2.2 m span, 0.52 m^2; Eq. (1) gives ~1.7 Hz."""
    return Morphology()


def herring_gull() -> Morphology:
    """A real herring gull: ~1.0 kg, 1.4 m span, 0.21 m^2; Eq. (1) gives ~3.3 Hz.

    Dimensions from Pennycuick (2008) for Larus argentatus, split over the four segments in the same
    proportions as the default preset. Its wing loading (47 N/m^2, 2.5x the default vehicle's)
    flies at ~9-10 m/s and flaps at its own 3.33 Hz (``presets.FLIGHT``); what differs from the default
    vehicle besides the dimensions was found by a batched search of flights from the perch
    (``presets.FLIGHT``): a stiffer servo, stronger joints, a smaller twist and wrist fold, a higher perch.
    """
    return Morphology(
        name="herring_gull",
        trunk_semi_axes=(0.16, 0.055, 0.05),
        shoulder_y=0.05,
        seg_length=(0.14, 0.15, 0.11, 0.25),
        seg_chord=(0.20, 0.18, 0.16, 0.13),
        tail_length=0.14,
        tail_root_x=-0.16,
        # The wingbeat shape: the default vehicle's, with 0.85x its twist ranges and the hand
        # folding back 45 deg (not 55) in the up-stroke.
        wing_limits=(
            _deg(-90.0, 90.0),  # 1 arm dihedral
            _deg(-15.0, 25.0),  # 2 arm sweep
            _deg(-25.0, 17.0),  # 3 arm twist
            _deg(0.0, 10.0),  # 4 elbow bend
            _deg(-13.0, 13.0),  # 5 forearm twist
            _deg(0.0, 45.0),  # 6 wrist bend
        ),
        # 14 Hz, 4.2x the 3.33 Hz wingbeat (the default vehicle's 8 Hz servo would lag it); the
        # inertial torques of the stroke grow as f^2, so the torque limits are 1.25x those that
        # scale the default vehicle's to the gull's size.
        servo_frequency_hz=14.0,
        wing_torque_limit=(10.0, 5.0, 2.5, 3.75, 1.25, 1.875),
        tail_torque_limit=(1.25, 1.25, 0.625),
        perch_height=16.0,  # a roof or cliff edge: room to dive to its ~9 m/s flight speed
    )


PRESETS = {"seagull_vehicle": seagull_vehicle, "herring_gull": herring_gull}


def preset(name: str) -> Morphology:
    try:
        return PRESETS[name]()
    except KeyError:
        raise ValueError(
            f"unknown morphology preset {name!r}; choose from {sorted(PRESETS)}"
        ) from None
