"""The GA's rate against the physics of the same population, interleaved in one process.

    python experiments/ga_rate.py --population 100 --generations 20 --degrees 4
    python experiments/ga_rate.py --population 32 --generations 5 --degrees 2 --horizon 90
    python experiments/ga_rate.py --population 100 --generations 20 --degrees 4 --shard
    python experiments/ga_rate.py --population 32 --generations 5 --degrees 4 --horizon 180 --polish 2

Per repetition: one batched rollout of the population (360 steps, one device) timed beside a
search of ``--degrees`` degrees (literal with ``--horizon 1``, else the default search with that
horizon and a fixed G); prints env-steps/s, the GA's simulated degrees/s and evaluations/s, and
their ratio. ``mjx-bird bench`` reports the same ratio (``ga_to_population_one_device``).
With ``--polish K`` each repetition also runs the memetic search (K gradient steps a degree,
``SearchConfig.polish``) beside the plain one and prints the cost of one gradient step in the
plain search's evaluations (its extra wall time per step over one evaluation's share).
"""

import argparse
import dataclasses
import time

from mjx_bird.runtime import parallel

parallel.use_all_cores(quiet=True)

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from mjx_bird.bench import run as bench  # noqa: E402
from mjx_bird.cosine.generator import CosineParams  # noqa: E402
from mjx_bird.ga import search  # noqa: E402
from mjx_bird.physics import model, sim  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--population", type=int, default=100)
    p.add_argument("--generations", type=int, default=20)
    p.add_argument("--degrees", type=int, default=4)
    p.add_argument("--horizon", type=int, default=1)
    p.add_argument("--reps", type=int, default=3)
    p.add_argument(
        "--shard", action="store_true", help="split the GA's population across the CPU devices"
    )
    p.add_argument("--polish", type=int, default=0, help="also time K gradient steps a degree")
    a = p.parse_args()
    bird = model.build().bird
    start = sim.init(bird, qvel=jnp.zeros(bird.mx.nv).at[0].set(7.0))
    ref = search.reference(bird, start, CosineParams.make(0.3), n_degrees=a.degrees + a.horizon)
    desired = np.asarray(ref.positions)
    if a.horizon == 1:
        config = search.SearchConfig.literal(a.population, a.generations, elitism=1, shard=a.shard)
    else:
        config = search.SearchConfig(
            a.population, a.generations, horizon_degrees=a.horizon, shard=a.shard
        )
    search.run_search(bird, start, desired, config, seed=0, n_degrees=1)  # compile
    memetic = dataclasses.replace(config, polish=a.polish) if a.polish else None
    if memetic:
        search.run_search(bird, start, desired, memetic, seed=0, n_degrees=1)
    states, params = jax.device_put(bench.make_population(bird, a.population), jax.devices()[0])
    rollout = bench.population_rollout(bird, 360)
    jax.block_until_ready(rollout(states, params))
    for rep in range(a.reps):
        t0 = time.perf_counter()
        jax.block_until_ready(rollout(states, params))
        physics = a.population * 360 / (time.perf_counter() - t0)
        res = search.run_search(bird, start, desired, config, seed=rep, n_degrees=a.degrees)
        degrees = res.simulated_degrees / res.run_s
        print(
            f"physics {physics:,.0f} env-steps/s, GA {degrees:,.0f} simulated degrees/s "
            f"({res.ga_evaluations / res.run_s:,.0f} evaluations/s), ratio {degrees / physics:.3f}",
            flush=True,
        )
        if memetic:
            polished = search.run_search(
                bird, start, desired, memetic, seed=rep, n_degrees=a.degrees
            )
            per_eval = res.run_s / res.ga_evaluations
            step = (polished.run_s - res.run_s) / polished.gradient_steps
            print(
                f"  polish {a.polish}: {polished.run_s / a.degrees:.3f} s a degree against "
                f"{res.run_s / a.degrees:.3f} s; one gradient step costs {step / per_eval:.1f} "
                "evaluations",
                flush=True,
            )


if __name__ == "__main__":
    main()
