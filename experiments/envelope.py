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
import math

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

if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/envelope")
    p.add_argument("--seconds", type=float, default=envelope.EnvelopeConfig.seconds)
    p.add_argument("--only", nargs="*", default=None, help="names of the populations to fly")
    a = p.parse_args()
    c = model.build()
    v0 = GuidanceGains().v_ref
    for name, cfg in (
        ("envelope_v_ref", envelope.EnvelopeConfig(speeds=V_REFS, seconds=a.seconds)),
        (
            "envelope_pitch_trim",
            envelope.EnvelopeConfig(
                speeds=(v0,) * len(PITCH_TRIMS_DEG),
                theta_trims=tuple(math.radians(t) for t in PITCH_TRIMS_DEG),
                seconds=a.seconds,
            ),
        ),
        (
            "envelope_low_floor",
            envelope.EnvelopeConfig(speeds=LOW_FLOOR_V_REFS, seconds=a.seconds, delta_min=0.05),
        ),
        (
            "envelope_vortex_ring",
            envelope.EnvelopeConfig(
                speeds=VORTEX_RING_V_REFS, seconds=a.seconds, gait="vortex_ring"
            ),
        ),
        (
            "envelope_continuous_slow_gains",
            envelope.EnvelopeConfig(
                speeds=VORTEX_RING_V_REFS[:6],
                seconds=a.seconds,
                gains=tuple(gaits.VORTEX_RING_GAINS.items()),
            ),
        ),
        (
            "envelope_slowest",
            envelope.EnvelopeConfig(
                speeds=SLOWEST_V_REFS,
                seconds=max(a.seconds, 90.0),
                gains=SLOWEST_GAINS,
            ),
        ),
    ):
        if a.only and name not in a.only:
            continue
        s = envelope.run(c, cfg, a.out, name)
        print(name, {k: v for k, v in s.items() if k != "rows"})
