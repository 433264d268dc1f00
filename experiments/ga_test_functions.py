"""The GA engine alone: ``PaperGA`` with the paper's fixed mutation step and with the
self-adaptive one on 18-D sphere, Rastrigin and Rosenbrock in [-5.12, 5.12] (P = 100, 300
generations, 5 seeds; best fitness, median [min, max]).

    python experiments/ga_test_functions.py --out runs/ga_test_functions
"""

import argparse
import os

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird.ga.algorithm import PaperGA
from mjx_bird.io import writers

D, P, G, SEEDS = 18, 100, 300, 5
LO, HI = -5.12 * jnp.ones(D), 5.12 * jnp.ones(D)
FUNCTIONS = {
    "sphere": lambda x: jnp.sum(x**2),
    "rastrigin": lambda x: 10 * D + jnp.sum(x**2 - 10 * jnp.cos(2 * jnp.pi * x)),
    "rosenbrock": lambda x: jnp.sum(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2),
}
#: name -> (PaperGA step, Params overrides)
VARIANTS = {
    "fixed step (paper)": ("fixed", {}),
    "self-adaptive step": ("self_adaptive", {}),
    "self-adaptive, mutation rate 0.5": ("self_adaptive", {"mutation_rate": 0.5}),
}


def best_after(f, step: str, overrides: dict, seed: int) -> float:
    algo = PaperGA(P, jnp.zeros(D), lower=LO, upper=HI, elitism=1, step=step)
    params = algo.default_params.replace(**overrides)
    fit = jax.vmap(f)
    k0, key = jax.random.split(jax.random.key(seed))
    pop = algo.sample_population(k0, params)
    state = algo.init(key, pop, fit(pop), params)

    def gen(state, k):
        ka, kt = jax.random.split(k)
        x, state = algo.ask(ka, state, params)
        values = fit(x)
        return algo.tell(kt, x, values, state, params)[0], values.min()

    _, best = jax.lax.scan(gen, state, jax.random.split(jax.random.key(seed + 100), G))
    return float(jnp.min(best))


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="runs/ga_test_functions")
    args = p.parse_args()
    rows = []
    for name, f in FUNCTIONS.items():
        for variant, (step, over) in VARIANTS.items():
            r = [best_after(f, step, over, s) for s in range(SEEDS)]
            rows.append(
                {
                    "function": name,
                    "variant": variant,
                    "median": float(np.median(r)),
                    "min": float(min(r)),
                    "max": float(max(r)),
                }
            )
            print(rows[-1], flush=True)
    os.makedirs(args.out, exist_ok=True)
    print("wrote", writers.write_table(args.out, rows, "test_functions"))


if __name__ == "__main__":
    main()
