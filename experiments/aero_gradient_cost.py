"""Cost of one flight's derivative on the unsteady aerodynamic model: the forward-mode derivative
of the climb rate after ``--steps`` cosine-generator steps with respect to the wingbeat amplitude,
against the flight alone, compiled once each, timed in repetitions interleaved in one run.

    python experiments/aero_gradient_cost.py --steps 200 --reps 5 --out docs/results/aero/gradient_cost.json
"""

import argparse
import functools
import json
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.bench.run import interleaved_times
from mjx_bird.cosine.generator import CosineParams, cosine_controller
from mjx_bird.io import writers
from mjx_bird.physics import model, sim


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="unsteady")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    bird = model.build(physics=model.Physics(aero=a.aero)).bird
    qvel = np.zeros(bird.mx.nv, np.float32)
    qvel[0] = 7.0
    s0 = sim.init(bird, qvel=qvel)

    def vz(delta):
        params = CosineParams.make(delta)

        def ctrl(bird, s, cs):
            out, _ = cosine_controller(bird, s, params)
            return out, cs

        s1, _, _ = sim.rollout(bird, s0, ctrl, jnp.zeros(()), a.steps, record=False)
        return s1.data.qvel[2]

    fns = {
        "flight": jax.jit(vz),
        "derivative": jax.jit(lambda d: jax.jvp(vz, (d,), (jnp.ones(()),))),
    }
    x = jnp.asarray(0.4)
    compile_s = {}
    for k, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(x))
        compile_s[k] = time.perf_counter() - t0
    times = interleaved_times({k: functools.partial(f, x) for k, f in fns.items()}, a.reps)
    ratio = [d / f for d, f in zip(times["derivative"], times["flight"])]
    res = {
        "aero": a.aero,
        "steps": a.steps,
        "reps": a.reps,
        "seconds": {k: statistics.median(v) for k, v in times.items()},
        "first_call_s": compile_s,
        "derivative_over_flight": {
            "median": statistics.median(ratio),
            "min": min(ratio),
            "max": max(ratio),
        },
        "derivative": [float(v) for v in fns["derivative"](x)],
    }
    print(json.dumps(res, indent=1))
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        writers.write_json(a.out, res, indent=1)


if __name__ == "__main__":
    main()
