"""Level-flight envelope: trim, power, cost of transport and Strouhal number against speed, one
vmapped population of free flights, with Pennycuick's power curve beside it.

python experiments/envelope.py --out docs/results/envelope

Two populations: the guidance's speed reference v_ref swept (``envelope_v_ref``), and its pitch
trim theta_trim swept at the default v_ref (``envelope_pitch_trim``).
"""

import argparse
import math

from mjx_bird import envelope, model
from mjx_bird.cosine.guidance import GuidanceGains

V_REFS = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0)  # m/s
PITCH_TRIMS_DEG = (4.0, 2.0, 0.0, -2.0, -5.293, -8.0, -11.0, -14.0)  # -5.293 deg is the default

if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/envelope")
    p.add_argument("--seconds", type=float, default=envelope.EnvelopeConfig.seconds)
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
    ):
        s = envelope.run(c, cfg, a.out, name)
        print(name, {k: v for k, v in s.items() if k != "rows"})
