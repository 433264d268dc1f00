"""Climb and descent: the steepest sustained climb and the shallowest sustained glide, one
vmapped population of free flights under an altitude-ramp reference (``mjx_bird.studies.climb``).

python experiments/climb.py --out docs/results/envelope

Climbing members: speed references 5, 5.5 and 6 m/s with the floor of Delta at 0.05 (the
envelope's level speeds 6.9-7.7 m/s), each at climb rates 0-1 m/s from t = 15 s with the climb's
feed-forward, and 0.5 and 1 m/s at 5 m/s without it; gliding members: Delta held at 0 (no
flapping), speed held by the pitch at 7-12 m/s.
"""

import argparse
import dataclasses

from mjx_bird.physics import model
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.studies import climb

if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/envelope")
    p.add_argument("--seconds", type=float, default=climb.ClimbConfig.seconds)
    a = p.parse_args()
    cfg = climb.ClimbConfig(seconds=a.seconds)
    c = model.build(dataclasses.replace(seagull_vehicle(), perch_height=cfg.perch_height))
    s = climb.run(c, cfg, a.out)
    print({k: v for k, v in s.items() if k not in ("rows", "config")})
