"""Slow-down: cruise in the continuous gait at the default speed reference, then the reference
ramps down to the vortex-ring gait's and the guidance changes gait; the height lost.

python experiments/slowdown.py --out docs/results/envelope --record runs/slowdown

Writes ``slowdown.json`` (the flight summary with its ``slowdown`` entry) and ``slowdown.md`` to
--out; the flight's record (trajectory.csv, record.npz) goes to --record.
"""

import argparse

from mjx_bird.cli.common import default_of
from mjx_bird.io import writers
from mjx_bird.physics import model
from mjx_bird.runs import flight

if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/envelope")
    p.add_argument("--record", default="runs/slowdown")
    p.add_argument("--cruise", type=float, default=default_of(flight.slowdown, "cruise_s"))
    p.add_argument("--ramp", type=float, default=default_of(flight.slowdown, "ramp_s"))
    p.add_argument("--hold", type=float, default=default_of(flight.slowdown, "hold_s"))
    a = p.parse_args()
    c = model.build()
    _, s = flight.slowdown(c.bird, a.cruise, a.ramp, a.hold, out_dir=a.record, progress=False)
    sd = s["slowdown"]
    writers.write_json(f"{a.out}/slowdown.json", {k: v for k, v in s.items() if k != "versions"})
    writers.write_table(a.out, [{k: round(v, 4) for k, v in sd.items()}], "slowdown")
    print(sd)
