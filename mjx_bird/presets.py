"""Every tuned setting of the package, typed: what each morphology preset flies with (wingbeat
frequency, guidance gains, the rough-air setting of the guidance, the path follower and the
predictive guidance), when the air of the robustness studies begins, and the landing's start
cases and plan.

Floor 2.5: above the controllers whose settings it holds (``cosine``), below the runs, studies
and command line that fly them. Nothing below it imports it; the physics core's own defaults
(``mjcf.Physics``, ``morphology.Morphology``) stay where they are defined.
"""

from __future__ import annotations

import dataclasses

from mjx_bird.cosine.follower import FollowerGains
from mjx_bird.cosine.guidance import GuidanceGains
from mjx_bird.cosine.planner import PlannerConfig
from mjx_bird.physics.morphology import preset as morphology_preset

#: s after the release: the steady wind and the turbulence of the robustness studies (and of the
#: landing in turbulence) begin after the take-off dive, ramped in over ``AIR_RAMP_S``.
AIR_ONSET_S = 6.0
AIR_RAMP_S = 4.0


@dataclasses.dataclass(frozen=True)
class RoughAir:
    """A preset's setting for turbulent air: a wingbeat frequency (Hz) and the guidance, path
    follower and predictive-guidance settings flown there. Faster wingbeats fly faster, so a
    vertical gust changes the wings' angle of attack less and the hands stay further from the
    lift's saturation."""

    frequency_hz: float
    gains: GuidanceGains
    follower: FollowerGains = FollowerGains()
    planner: PlannerConfig = PlannerConfig()


@dataclasses.dataclass(frozen=True)
class PresetFlight:
    """What a preset flies with unless told otherwise: its wingbeat frequency (Hz, the field of
    ``mjcf.Physics``), its guidance gains, and its rough-air setting (None: as in calm air)."""

    flap_frequency_hz: float = 1.5
    gains: GuidanceGains = GuidanceGains()
    rough_air: RoughAir | None = None
    #: Whether it flies 60 s from the perch with these settings, and how that was measured.
    flies: bool = True
    note: str = ""


_SEAGULL_GAINS = GuidanceGains()

#: The flight settings of each morphology preset (``mjx-bird fly`` and ``track`` use them for the
#: chosen ``--morphology``; ``--frequency`` overrides the frequency).
FLIGHT = {
    # In turbulence: 2 Hz (the top of the allowed range, about 10 m/s instead of 7.85 m/s), the
    # pitch trim that holds the path's altitude at that speed, a firmer heading gain and a
    # look-ahead scaled with the speed (docs/results/robustness: rough air); the predictive
    # guidance looks 3 wingbeats ahead with 4 CMA-ES generations a wingbeat, holds that speed
    # (its futures penalised below 9.5 m/s, not 7) and damps the trunk's rates
    # (docs/results/planner: light turbulence).
    "seagull_vehicle": PresetFlight(
        gains=_SEAGULL_GAINS,
        rough_air=RoughAir(
            frequency_hz=2.0,
            gains=_SEAGULL_GAINS.replace(theta_trim=-0.12, k_psi=0.65),
            follower=FollowerGains(lookahead=22.0),
            planner=PlannerConfig(horizon_beats=3, generations=4, v_min=9.5, w_rates=0.1),
        ),
        note="60 s from the perch at 1.5 Hz (tests/test_flight.py)",
    ),
    # Eq. (1)'s own frequency; gains by a batched search of vmapped flights from the perch
    # (4 significant digits). It cruises near 10 m/s with Delta ~0.6, its tail spread wide open.
    "herring_gull": PresetFlight(
        flap_frequency_hz=3.33,
        gains=GuidanceGains(
            v_ref=7.895,
            v_flap=4.497,
            delta_trim=0.5807,
            delta_max=0.6209,
            delta_min=0.06192,
            delta_step=0.05087,
            k_v=0.214,
            k_z=0.04653,
            k_vz=0.07642,
            theta_trim=-0.1469,
            theta_dive=-0.3764,
            tau_theta=0.4367,
            k_zt=0.06367,
            k_vzt=0.09641,
            k_tb=3.185,
            k_q=0.4266,
            k_sw=0.1471,
            k_phi=0.06076,
            k_p=0.0395,
            k_beta=0.09252,
            k_yr=0.03268,
            twist_trim=-0.07378,
            spread_trim=0.69,
        ),
        note=(
            "60 s from its 16 m perch at 3.33 Hz with its own settings (FLIGHT), 15.81-16.02 m "
            "after 15 s at 9.98 m/s (mjx-bird fly --morphology herring_gull --seconds 60; "
            "tests/test_flight.py); found by a batched search of vmapped flights from the perch"
        ),
    ),
}
#: The presets the command line offers: those that fly.
FLYING_PRESETS = tuple(name for name, f in FLIGHT.items() if f.flies)

#: The flight settings per aerodynamic model (``model.AERO_MODELS``): the paper's model flies
#: ``FLIGHT``; a preset the unsteady model has no entry for flies its paper settings.
UNSTEADY_FLIGHT: dict[str, PresetFlight] = {
    # 2 Hz, a steeper glide from the perch (theta_dive -0.95 rad) with the wings flapping from
    # 6 m/s: on this air the paper's -0.72 rad dive meets the wing at ~20 deg and stalls it,
    # and a stalled wing drives a roll instead of damping it. In cruise the wing flies feathered
    # less than the paper's generator (the twists' stroke 0.75 of Eqs. (2)-(3)'s) and supinated
    # 3.4 deg (twist trim -0.06 rad), which gives it the lift to climb back to the perch; a
    # stiffer speed loop, v_ref 7 m/s, a floor of Delta at 0.25, and twice the paper's roll-rate
    # damping (k_p; with the paper's a spiral divergence takes it down at 82 s), a pitch trim
    # 3 deg further nose down (theta_trim -0.145 rad: with the paper's it cruises 1.2 m above
    # the height it is asked), and a sideslip gain 17 % below the paper's (k_beta 0.16: with
    # the paper's a lateral oscillation grows from about 75 s and takes it down at 128-132 s;
    # 0.12-0.16 fly 180 s and reach every point of the paper's paths, 0.1 misses four in the
    # left turn).
    # Found by batched grids of flights from the perch (docs/results/aero/gain_grids).
    "seagull_vehicle": PresetFlight(
        flap_frequency_hz=2.0,
        gains=_SEAGULL_GAINS.replace(
            theta_dive=-0.95,
            v_flap=6.0,
            k_v=0.3,
            v_ref=7.0,
            delta_min=0.25,
            twist_gain=0.75,
            twist_trim=-0.06,
            k_p=0.06,
            theta_trim=-0.145,
            k_beta=0.16,
        ),
        note=(
            "60 s (and 180 s) from the perch at 2 Hz, in the perch band after the take-off "
            "dive, cruising at 7.4 m/s (docs/results/aero)"
        ),
    ),
}
BY_AERO = {"paper": FLIGHT, "unsteady": UNSTEADY_FLIGHT}


def flight(name: str, aero: str = "paper") -> PresetFlight:
    """The flight settings of morphology preset ``name`` with aerodynamic model ``aero``."""
    morphology_preset(name)  # the same error for an unknown name
    if aero not in BY_AERO:
        raise ValueError(f"aero must be one of {', '.join(BY_AERO)}, got {aero!r}")
    return BY_AERO[aero].get(name, FLIGHT[name])


def physics(name: str, aero: str = "paper", **fields):
    """The ``mjcf.Physics`` preset ``name`` flies on aerodynamic model ``aero``: its wingbeat
    frequency there (which sets the physics step), other ``fields`` as given (nothing compiled).
    ``fly``, ``track``, ``ga`` and the studies on either model build their vehicle from it."""
    from mjx_bird.physics.mjcf import Physics

    return Physics(flap_frequency_hz=flight(name, aero).flap_frequency_hz, aero=aero, **fields)


def gains(name: str, aero: str = "paper") -> GuidanceGains:
    """The guidance gains of morphology preset ``name`` with aerodynamic model ``aero``."""
    return flight(name, aero).gains


def changed_fields(new, base) -> dict:
    """The fields of the dataclass ``new`` whose values differ from ``base``'s (float compare)."""
    out = {}
    for f in dataclasses.fields(new):
        a, b = getattr(new, f.name), getattr(base, f.name)
        if (float(a) != float(b)) if isinstance(a, (int, float)) else (a != b):
            out[f.name] = a
    return out


def gain_fields(name: str, aero: str = "paper") -> dict:
    """The guidance gains of preset ``name`` on model ``aero`` as the fields that differ from
    ``GuidanceGains()`` (a gain variant, or the base under searched gains, of the batched
    studies); {} for the seagull vehicle on the paper's model."""
    return changed_fields(gains(name, aero), GuidanceGains())


def rough_air(
    name: str,
    gains: GuidanceGains | None = None,
    fgains: FollowerGains | None = None,
    aero: str = "paper",
):
    """The rough-air setting of morphology preset ``name`` on aerodynamic model ``aero`` applied
    over ``gains`` (default the preset's) and ``fgains`` (default ``FollowerGains()``): what the
    setting changes from the preset's calm-air gains is changed in them. Returns (frequency Hz,
    GuidanceGains, FollowerGains), or None where the preset has none on that model (the
    unsteady model's presets have none yet: they fly their calm-air settings in rough air)."""
    f = flight(name, aero)
    rough = f.rough_air
    if rough is None:
        return None
    gains = (gains or f.gains).replace(**changed_fields(rough.gains, f.gains))
    fgains = (fgains or FollowerGains()).replace(**changed_fields(rough.follower, FollowerGains()))
    return rough.frequency_hz, gains, fgains


def rough_planner(name: str, aero: str = "paper") -> PlannerConfig:
    """The predictive guidance's settings at the rough-air setting of preset ``name`` on model
    ``aero`` (the planner's defaults where it has none)."""
    rough = flight(name, aero).rough_air
    return rough.planner if rough is not None else PlannerConfig()


def rough_variant(name: str, aero: str = "paper") -> dict:
    """The rough-air setting on model ``aero`` as a gain variant of ``robustness.fly_airs`` (the
    fields that differ from the calm-air gains and the follower's defaults, and ``frequency``);
    {} where none."""
    f = flight(name, aero)
    rough = f.rough_air
    if rough is None:
        return {}
    return {
        "frequency": rough.frequency_hz,
        **changed_fields(rough.gains, f.gains),
        **changed_fields(rough.follower, FollowerGains()),
    }
