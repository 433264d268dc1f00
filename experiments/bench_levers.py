"""The speed levers, one at a time, on the batched population evaluation (aero on).

python experiments/bench_levers.py --out runs/bench_levers [--batches 100,1000] [--reps 7]

Each configuration is compiled, then timed ``reps`` times interleaved with the others (the
machine's noise hits every configuration alike, and C MuJoCo is timed before each); reports the
median and best env-steps/s and the ratio to the median C MuJoCo rate of the same run. Levers:
MJX's own rigid-body functions vs ``dynamics.py`` ('tree'), the tree path with MJX's sparse LDL
instead of the arrow block solve, and the population on one device vs split across one device
per core.

python experiments/bench_levers.py --fusions --out runs/bench_fusions [--batches 100,1000]

instead times the package's XLA setting (``mjx_bird.XLA_CPU_FLAGS``: YNNPACK library fusions
for dots only) against jaxlib's own choice of fusions, the same rollout compiled both ways in
this one process (the process starts with XLA's defaults, ``MJX_BIRD_XLA_DEFAULTS=1``, and
the package's setting is passed to the compiler per executable), one core and all cores.
"""

import argparse
import os
import statistics
import sys
import time

if "--fusions" in sys.argv[1:]:
    # jaxlib's own fusions for the process; the package's setting is compiled in per executable
    os.environ["MJX_BIRD_XLA_DEFAULTS"] = "1"

from mjx_bird.runtime import parallel  # noqa: E402

parallel.use_all_cores()  # before JAX starts

import jax  # noqa: E402

import mjx_bird  # noqa: E402
from mjx_bird.bench import run as bench  # noqa: E402
from mjx_bird.io import runinfo, writers  # noqa: E402
from mjx_bird.physics import mjcf, model  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="runs/bench_levers")
    ap.add_argument("--batches", default="100,1000")
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--steps", type=int, default=360)
    ap.add_argument(
        "--fusions",
        action="store_true",
        help="the package's XLA fusion setting against jaxlib's own (tree dynamics)",
    )
    a = ap.parse_args(argv)
    batches = [int(b) for b in a.batches.split(",")]
    if a.reps < 1 or a.steps < 1 or min(batches) < 1:
        raise SystemExit("--reps, --steps and --batches must be >= 1")
    c = model.build()
    cb = bench.CBaseline(c.mj, 100000)
    birds = {
        "mjx": model.build(physics=mjcf.Physics(dynamics="mjx")).bird,
        "tree": c.bird,
        "tree_ldl": model.build(physics=mjcf.Physics(solve="ldl")).bird,
    }
    # the package's setting (``mjx_bird.XLA_CPU_FLAGS``, "--name=kind,...") as a per-executable
    # compiler option, where the enum is spelt in full
    dots = {
        name.lstrip("-"): ",".join(f"LIBRARY_FUSION_TYPE_{k.upper()}" for k in kinds.split(","))
        for name, kinds in (flag.split("=") for flag in mjx_bird.XLA_CPU_FLAGS)
    }
    if a.fusions:
        levers = (
            ("XLA's own fusions, 1 core", "tree", False, None),
            ("YNNPACK for dots only, 1 core", "tree", False, dots),
            ("XLA's own fusions, all cores", "tree", True, None),
            ("YNNPACK for dots only, all cores", "tree", True, dots),
        )
    else:
        levers = (
            ("MJX functions, 1 core", "mjx", False, None),
            ("tree, sparse LDL, 1 core", "tree_ldl", False, None),
            ("tree, arrow solve, 1 core", "tree", False, None),
            ("tree, arrow solve, all cores", "tree", True, None),
        )
    configs = {}
    for b in batches:
        for name, bird_key, split, options in levers:
            bird = birds[bird_key]
            states, params = bench.make_population(bird, b)
            inputs = parallel.shard((states, params)) if split else (states, params)
            t0 = time.perf_counter()
            lowered = bench.population_rollout(bird, a.steps).lower(*inputs)
            fn = lowered.compile(options) if options else lowered.compile()
            jax.block_until_ready(fn(*inputs))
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
    name = "fusions.json" if a.fusions else "levers.json"
    writers.write_json(os.path.join(a.out, name), res, default=None)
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
