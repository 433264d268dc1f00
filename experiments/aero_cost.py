"""Cost of the unsteady aerodynamic model beside the paper's: batched env-steps/s of the same
population (cosine generator, 6 +- 1 m/s start) on one core, the two models timed in
repetitions interleaved in one run (this machine's speed drifts), and the ratio per repetition.

    python experiments/aero_cost.py --batch 1000 --steps 200 --reps 5 --out docs/results/aero/cost.json
"""

import argparse
import functools
import json
import os
import statistics
import time

import jax

from mjx_bird.bench.run import interleaved_times, make_population, population_rollout
from mjx_bird.io import runinfo, writers
from mjx_bird.physics import model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--out", default=None, help="write the measurements here (JSON)")
    a = ap.parse_args()
    dev = jax.local_devices()[0]
    runs = {}
    for aero in model.AERO_MODELS:
        bird = model.build(physics=model.Physics(aero=aero)).bird
        states, params = jax.device_put(make_population(bird, a.batch), dev)
        fn = population_rollout(bird, a.steps)
        t0 = time.perf_counter()
        jax.block_until_ready(fn(states, params))
        runs[aero] = {"fn": fn, "args": (states, params), "compile_s": time.perf_counter() - t0}
    times = interleaved_times(
        {k: functools.partial(r["fn"], *r["args"]) for k, r in runs.items()}, a.reps
    )
    ratio = [p / u for p, u in zip(times["paper"], times["unsteady"])]
    res = {
        "batch": a.batch,
        "steps": a.steps,
        "reps": a.reps,
        "device": str(dev),
        "env_steps_per_s": {k: a.batch * a.steps / statistics.median(v) for k, v in times.items()},
        "compile_s": {k: r["compile_s"] for k, r in runs.items()},
        "unsteady_over_paper_rate": {
            "median": statistics.median(ratio),
            "min": min(ratio),
            "max": max(ratio),
        },
        "run": runinfo.describe() if hasattr(runinfo, "describe") else {},
    }
    print(json.dumps(res, indent=1))
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        writers.write_json(a.out, res, indent=1)


if __name__ == "__main__":
    main()
