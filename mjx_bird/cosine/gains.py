"""The guidance law's gains (``GuidanceGains``: SI, every one traced, so they can be
differentiated; what each does is in ``mjx_bird.cosine.guidance``) and their batches for a
population (``batched_gains``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mjx_bird.physics import pytree

DEG = math.pi / 180.0
#: rad: the largest pitch reference the sensed vertical air takes off (``GuidanceGains.k_wz``)
GUST_PITCH_MAX = 0.3


@pytree.dataclass
class GuidanceGains:
    """Gains of the guidance law (SI: rad, m, s). All traced, so they can be differentiated."""

    delta_trim: float = 0.3894  # wingbeat amplitude scale at cruise
    delta_min: float = 0.15
    # The floor of Delta drops by k_dmin per m/s of commanded descent (a descent needs less
    # power), never below delta_min_descent; level and climbing references keep delta_min.
    k_dmin: float = 0.25
    delta_min_descent: float = 0.10
    delta_max: float = 0.8
    delta_step: float = 0.1397  # largest change of Delta from one wingbeat to the next
    k_v: float = 0.1426  # Delta per m/s of speed deficit
    k_z: float = 0.02522  # Delta per m of altitude deficit
    k_vz: float = 0.03769  # Delta per m/s of climb rate
    v_ref: float = 5.915  # m/s, cruise speed
    v_flap: float = 4.194  # m/s: below it the wings glide (take-off dive)
    v_flap_width: float = 2.0  # m/s over which flapping fades in
    theta_trim: float = -0.09238
    theta_dive: float = -0.7161  # pitch held while gliding to flight speed after release
    theta_max: float = 15.0 * DEG
    tau_theta: float = 0.4024  # s, first-order filter on the pitch reference
    k_zt: float = 0.04377  # rad of pitch reference per m of altitude error
    k_vzt: float = 0.07997  # rad of pitch reference per m/s of climb-rate error
    k_zi: float = 0.0  # rad of pitch reference per m s of integrated altitude error
    zi_max: float = 20.0  # m s, clamp of the altitude integral (anti wind-up)
    k_bank: float = 0.0  # pitch reference added per unit of (1/cos(phi) - 1): lift lost in a bank
    k_ff: float = 0.0  # fraction of the path's coordinated-turn bank angle fed forward
    k_tb: float = 2.683  # tail bend per rad of pitch error
    k_q: float = 0.09812  # tail bend per rad/s of pitch rate
    k_sw: float = 0.7461  # sweep offset per rad of pitch error
    k_psi: float = 0.5164  # bank per rad of heading error
    phi_max: float = 25.0 * DEG
    k_phi: float = 0.2013  # differential twist per rad of roll error
    k_p: float = 0.03032  # differential twist per rad/s of roll rate
    k_beta: float = 0.1918  # Delta asymmetry per rad of sideslip (nose left of the velocity +)
    k_yr: float = 0.09885  # Delta asymmetry per rad/s of yaw rate
    # Yaw with the wings (nearly) gliding: 1 lifts both wings' Delta by what the asymmetry takes
    # below 0, so the wing that must flap harder flaps and the other glides; 0 (the default)
    # leaves Delta_r = -Delta_l at a symmetric Delta of 0: both wings flapping in antiphase,
    # no differential thrust, no yaw.
    yaw_one_wing: float = 0.0
    twist_trim: float = 0.005895  # arm twist offset at cruise
    # The arm and forearm twists' stroke per unit of Eqs. (2)-(3)'s (1: the paper's): more
    # feathers the wing against its own flapping (``generator.feathered``). A setting of the
    # program, not traced (the paper's 1 leaves every program as it was): one value per batch.
    twist_gain: float = pytree.field(pytree_node=False, default=1.0)
    k_tt: float = 0.0  # tail twist per unit roll command
    k_r: float = 0.0  # tail twist per rad/s of yaw rate
    spread_trim: float = 0.2698  # tail spread offset: fan 65 deg open (Eq. 12)
    tau_wind: float = 0.5  # s, first-order filter on the sensed air velocity (moving air only)
    # Gain on the extra bank a turn over ground needs in wind (1: the coordinated-turn
    # difference itself; 2 measured best in a 3 m/s crosswind, docs/results/robustness)
    k_wff: float = 2.0
    # Gain on the change of a turn's coordinated bank with the airspeed (0: off): the bank loops
    # were set at v_bank; at an airspeed V the same turn needs atan(V^2 kappa / g) instead of
    # atan(v_bank^2 kappa / g), and k_vff times the difference is fed forward.
    k_vff: float = 0.0
    v_bank: float = 7.85  # m/s: the still-air cruise speed at 1.5 Hz, where the bank loops were set
    # Climb feed-forward (0: none): the power and the pitch a reference climb rate vz_ref needs
    k_ffz: float = 0.0  # Delta per m/s of vz_ref
    k_ffg: float = 0.0  # rad of pitch reference per rad of the flight-path angle atan(vz_ref / V)
    k_vt: float = 0.0  # rad of pitch reference per m/s of speed above v_ref (a glider's speed hold)
    # Speed protection (0: off): the pitch reference goes down by k_vp per m/s of airspeed below
    # v_protect, past the theta_max clip (a tailwind gust or a pull-up that bleeds the speed is
    # met by trading height for it, before the wing stalls)
    k_vp: float = 0.0
    v_protect: float = 8.0  # m/s
    # Updraft (0: off): Delta per m/s of sensed vertical air, taken off the energy demand and,
    # for rising air, off Delta's floor too (rising air lifts the vehicle: the energy its wings
    # would put in is given by the air; to hold its altitude it must sink through the air).
    k_wd: float = 0.0
    # rad of pitch reference per rad of the sensed vertical air's angle atan(w_z / V) (0: off;
    # 1: the wings meet rising air at still air's incidence), at most GUST_PITCH_MAX
    k_wz: float = 0.0
    # Wingbeat frequency law (``frequency_command``), off at k_f = 0: f then stays the state's.
    k_f: float = 0.0  # Hz per wingbeat per unit of Delta demand beyond [delta_min, delta_max]
    f_min: float = 1.184  # Hz: model.frequency_range of the default vehicle, [0.7 f_P,
    f_max: float = 2.0  # Hz   f_servo / 4]
    f_step: float = 0.1  # Hz, largest change of f from one wingbeat to the next


def traced_fields(cls) -> tuple[str, ...]:
    """The fields of ``cls`` that are traced (each member of a batch its own value, differentiable);
    the others (``GuidanceGains.twist_gain``) are settings of the program."""
    return tuple(f.name for f in dataclasses.fields(cls) if f.metadata.get("pytree_node", True))


def batched_gains(cls, rows: list[dict]):
    """``cls`` (``GuidanceGains`` or ``FollowerGains``) with every traced field a (B,) float32
    array, B = len(rows): row b's value where it sets the field, the default otherwise (keys of
    other fields are left to the other class). A static field takes the rows' one value; rows
    that differ in it are refused (ValueError: one program flies one value)."""
    default = cls()
    traced = traced_fields(cls)
    out = {}
    for f in dataclasses.fields(cls):
        vals = [r.get(f.name, getattr(default, f.name)) for r in rows]
        if f.name in traced:
            out[f.name] = np.asarray(vals, np.float32)
        elif len({float(v) for v in vals}) > 1:
            raise ValueError(
                f"{f.name} must be the same for every member of a batch, got {sorted(set(vals))}"
            )
        else:
            out[f.name] = float(vals[0]) if vals else getattr(default, f.name)
    return cls(**out)
