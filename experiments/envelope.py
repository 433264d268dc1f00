"""Level-flight envelope: trim, power, cost of transport and Strouhal number against speed, one
vmapped population of free flights, with Pennycuick's power curve beside it.

python experiments/envelope.py --out docs/results/envelope

Four populations: the guidance's speed reference v_ref swept (``envelope_v_ref``), its pitch
trim theta_trim swept at the default v_ref (``envelope_pitch_trim``), v_ref swept with the
floor of Delta lowered from 0.15 to 0.05 (``envelope_low_floor``: at the default floor the
energy loop sits on it in cruise and v_ref does not set the speed), and v_ref swept in the
vortex-ring gait (``envelope_vortex_ring``, ``cosine.gaits``: the slow-flight gait, with its own
gains), and, as its control, the continuous gait with the vortex-ring gait's gains
(``envelope_continuous_slow_gains``); and the slowest level flight the batched search of
``experiments/slow_flight.py`` found (the continuous gait, nose-up trim 14.4 deg, floor of Delta
0.03, heading gain 0.103), v_ref swept about it, 90 s flights (``envelope_slowest``).
"""

import argparse
import dataclasses
import math

from mjx_bird import presets
from mjx_bird.cosine import gaits
from mjx_bird.cosine.guidance import GuidanceGains
from mjx_bird.physics import model
from mjx_bird.studies import envelope

V_REFS = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0)  # m/s
LOW_FLOOR_V_REFS = (3.0, 4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0)  # m/s
PITCH_TRIMS_DEG = (4.0, 2.0, 0.0, -2.0, -5.293, -8.0, -11.0, -14.0)  # -5.293 deg is the default
VORTEX_RING_V_REFS = (3.5, 3.75, 4.0, 4.25, 4.5, 4.75, 5.0, 5.25)  # m/s
#: The slowest member of `python experiments/slow_flight.py --family continuous --out
#: runs/slow90/continuous --rounds 6 --members 64 --trim-max 25 --seed 2 --seconds 90 --verify 6`
SLOWEST_GAINS = (("theta_trim", 0.252), ("delta_min", 0.03), ("k_psi", 0.103))
SLOWEST_V_REFS = (3.0, 3.1, 3.2, 3.254, 3.3, 3.4, 3.5, 3.6)  # m/s
#: On the unsteady model (its preset, ``presets.UNSTEADY_FLIGHT``: 2 Hz): its take-off flies at
#: v_ref 6-7 m/s only (from the perch every other member of 4-11 m/s falls in the dive or the
#: climb after it), so every member first flies the preset alike for 40 s (cruising level from
#: about 35 s), then its own v_ref for 40 s, measured after 60 s.
UNSTEADY_V_REFS = (5.0, 5.5, 6.0, 6.5, 7.0, 7.5, 8.0, 9.0)  # m/s
UNSTEADY_SWITCH_S, UNSTEADY_SECONDS, UNSTEADY_SETTLE_S = 40.0, 80.0, 60.0
#: At the preset's floor of Delta (0.25) it cruises at 7.4 m/s for any v_ref below 7 m/s (Delta
#: on the floor); the floor lowered to 0.10 after the switch lets a lower v_ref slow it.
UNSTEADY_LOW_V_REFS = (4.0, 4.5, 5.0, 5.5, 6.0, 6.5, 7.0, 7.5)  # m/s
UNSTEADY_LOW_FLOOR = 0.10
#: Its pitch trim swept from the preset's cruise (the preset's -0.145 rad among them, v_ref 7).
UNSTEADY_PITCH_TRIMS = (-0.02, -0.05, -0.08, -0.11, -0.145, -0.18, -0.21, -0.25)  # rad


def unsteady_populations(seconds: float | None):
    """The populations flown on the unsteady model, from its preset's gains: v_ref swept from
    the preset's own cruise (``envelope_cruise_v_ref``), the same with the floor of Delta
    lowered (``envelope_cruise_low_floor``), the pitch trim swept from the cruise
    (``envelope_cruise_pitch_trim``) and v_ref from the perch (``envelope_v_ref``)."""
    cruise = envelope.EnvelopeConfig(
        speeds=UNSTEADY_V_REFS,
        seconds=seconds or UNSTEADY_SECONDS,
        switch_s=UNSTEADY_SWITCH_S,
        settle_s=UNSTEADY_SETTLE_S,
    )
    low = dataclasses.replace(cruise, speeds=UNSTEADY_LOW_V_REFS, delta_min=UNSTEADY_LOW_FLOOR)
    perch = envelope.EnvelopeConfig(
        speeds=V_REFS, seconds=seconds or envelope.EnvelopeConfig.seconds
    )
    trim = dataclasses.replace(
        cruise,
        speeds=(presets.gains("seagull_vehicle", "unsteady").v_ref,) * len(UNSTEADY_PITCH_TRIMS),
        theta_trims=UNSTEADY_PITCH_TRIMS,
    )
    return (
        ("envelope_cruise_v_ref", cruise),
        ("envelope_cruise_low_floor", low),
        ("envelope_cruise_pitch_trim", trim),
        ("envelope_v_ref", perch),
    )


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default=None, help="default docs/results/envelope[/unsteady]")
    p.add_argument("--aero", choices=list(model.AERO_MODELS), default="paper")
    p.add_argument(
        "--seconds",
        type=float,
        default=None,
        help=f"flight per member, s (default {envelope.EnvelopeConfig.seconds:g}; on the unsteady "
        f"model's cruise start {UNSTEADY_SECONDS:g})",
    )
    p.add_argument("--only", nargs="*", default=None, help="names of the populations to fly")
    a = p.parse_args()
    out = a.out or ("docs/results/envelope" + ("" if a.aero == "paper" else f"/{a.aero}"))
    flight = presets.flight("seagull_vehicle", a.aero)
    c = model.build(physics=presets.physics("seagull_vehicle", a.aero))
    v0 = GuidanceGains().v_ref
    seconds = a.seconds or envelope.EnvelopeConfig.seconds
    paper_populations = (
        ("envelope_v_ref", envelope.EnvelopeConfig(speeds=V_REFS, seconds=seconds)),
        (
            "envelope_pitch_trim",
            envelope.EnvelopeConfig(
                speeds=(v0,) * len(PITCH_TRIMS_DEG),
                theta_trims=tuple(math.radians(t) for t in PITCH_TRIMS_DEG),
                seconds=seconds,
            ),
        ),
        (
            "envelope_low_floor",
            envelope.EnvelopeConfig(speeds=LOW_FLOOR_V_REFS, seconds=seconds, delta_min=0.05),
        ),
        (
            "envelope_vortex_ring",
            envelope.EnvelopeConfig(speeds=VORTEX_RING_V_REFS, seconds=seconds, gait="vortex_ring"),
        ),
        (
            "envelope_continuous_slow_gains",
            envelope.EnvelopeConfig(
                speeds=VORTEX_RING_V_REFS[:6],
                seconds=seconds,
                gains=tuple(gaits.VORTEX_RING_GAINS.items()),
            ),
        ),
        (
            "envelope_slowest",
            envelope.EnvelopeConfig(
                speeds=SLOWEST_V_REFS,
                seconds=max(seconds, 90.0),
                gains=SLOWEST_GAINS,
            ),
        ),
    )
    populations = paper_populations if a.aero == "paper" else unsteady_populations(a.seconds)
    for name, cfg in populations:
        if a.only and name not in a.only:
            continue
        s = envelope.run(c, cfg, out, name, base=flight.gains)
        print(name, {k: v for k, v in s.items() if k != "rows"})
