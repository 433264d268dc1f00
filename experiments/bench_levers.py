"""The speed levers, one at a time, on the batched population evaluation (aero on).

python experiments/bench_levers.py --out runs/bench_levers [--batches 100,1000] [--reps 7]

Each configuration is compiled, then timed ``reps`` times interleaved with the others (the
machine's noise hits every configuration alike, and C MuJoCo is timed before each); reports the
median and best env-steps/s and the ratio to the median C MuJoCo rate of the same run. Levers:
MJX's own rigid-body functions vs ``dynamics.py`` ('tree'), the tree path with MJX's sparse LDL
instead of the arrow block solve, and the population on one device vs split across one device
per core.
"""

import argparse
import os
import statistics
import sys
import time

from mjx_bird import parallel

parallel.use_all_cores()  # before JAX starts

import jax  # noqa: E402

from mjx_bird import bench, model, runinfo, writers  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/bench_levers")
    ap.add_argument("--batches", default="100,1000")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=360)
    a = ap.parse_args(argv)
    batches = [int(b) for b in a.batches.split(",")]
    if a.reps < 1 or a.steps < 1 or min(batches) < 1:
        raise SystemExit("--reps, --steps and --batches must be >= 1")
    c = model.build()
    cb = bench.CBaseline(c.mj, 100000)
    birds = {
        "mjx": model.build(physics=model.Physics(dynamics="mjx")).bird,
        "tree": c.bird,
        "tree_ldl": model.build(physics=model.Physics(solve="ldl")).bird,
    }
    configs = {}
    for b in batches:
        for name, bird_key, split in (
            ("MJX functions, 1 core", "mjx", False),
            ("tree, sparse LDL, 1 core", "tree_ldl", False),
            ("tree, arrow solve, 1 core", "tree", False),
            ("tree, arrow solve, all cores", "tree", True),
        ):
            bird = birds[bird_key]
            states, params = bench.make_population(bird, b)
            inputs = parallel.shard((states, params)) if split else (states, params)
            fn = bench.population_rollout(bird, a.steps)
            t0 = time.perf_counter()
            jax.block_until_ready(fn(*inputs))  # traced and compiled
            configs[(b, name)] = {
                "fn": fn,
                "inputs": inputs,
                "compile_s": time.perf_counter() - t0,
                "times": [],
            }
            print(
                f"compiled batch {b}: {name} ({configs[(b, name)]['compile_s']:.1f} s)",
                file=sys.stderr,
            )
    for _ in range(a.reps):
        for cfg in configs.values():
            cb.rep()  # C MuJoCo interleaved with every configuration
            t0 = time.perf_counter()
            jax.block_until_ready(cfg["fn"](*cfg["inputs"]))
            cfg["times"].append(time.perf_counter() - t0)
    c_rate = cb.steps_per_s()
    rows = []
    for (b, name), cfg in configs.items():
        med, best = (b * a.steps / f(cfg["times"]) for f in (statistics.median, min))
        rows.append(
            {
                "batch": b,
                "config": name,
                "median_env_steps_per_s": med,
                "best_env_steps_per_s": best,
                "ratio_to_c_median": med / c_rate,
                "compile_s": cfg["compile_s"],
            }
        )
    os.makedirs(a.out, exist_ok=True)
    res = {
        "c_mujoco_steps_per_s": c_rate,
        "reps": a.reps,
        "steps": a.steps,
        "devices": parallel.n_devices(),
        "rows": rows,
        "machine": runinfo.machine(),
    }
    writers.write_json(os.path.join(a.out, "levers.json"), res, default=None)
    print(f"C MuJoCo mj_step, one core: {c_rate:,.0f} steps/s")
    print(
        f"{'batch':>5}  {'configuration':32s} {'median':>9} {'best':>9} {'x C':>5} {'compile':>8}"
    )
    for r in rows:
        print(
            f"{r['batch']:>5}  {r['config']:32s} {r['median_env_steps_per_s']:9,.0f} "
            f"{r['best_env_steps_per_s']:9,.0f} {r['ratio_to_c_median']:5.2f} "
            f"{r['compile_s']:7.1f}s"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
