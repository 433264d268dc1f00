"""How big are the programs the simulator compiles, and where does their size come from?

XLA's compile time grows with a program's size, and compilation is most of the test suite's
time (docs/results/bench: the test suite). This compiles, without any cache, the three ways a
30-degree flight of per-wingbeat genes is differentiated or not (``grad.loss.wingbeat_loss``
on the paper's model from 7 m/s): the loss alone, its forward-mode derivative along one
direction, and its value and gradient by reverse mode (``grad.optimize.loss_and_grad``, as
``mjx-bird optimize`` runs it). For each it prints the seconds to trace and compile, the
optimised program's lines and its most frequent instructions. Then it counts the operations of
one physics step (``sim.step``, StableHLO before optimisation) by the package source line they
were traced from.

    python experiments/program_sizes.py
    python experiments/program_sizes.py --skip-reverse --top 12
"""

import argparse
import collections
import re
import time


def _program_table(bird, state, skip_reverse: bool, top: int) -> None:
    import jax
    import jax.numpy as jnp

    from mjx_bird.cosine.generator import CosineParams
    from mjx_bird.grad.loss import cosine_genes, encode, wingbeat_loss
    from mjx_bird.grad.optimize import loss_and_grad

    z = encode(bird, cosine_genes(bird, CosineParams.make(0.3)))[None]
    desired = jnp.zeros((30, 3))

    def loss(q):
        return wingbeat_loss(q, bird, state, desired)[0]

    programs = {
        "loss": jax.jit(loss),
        "forward-mode derivative": jax.jit(lambda q: jax.jvp(loss, (q,), (q,))),
    }
    if not skip_reverse:
        programs["reverse-mode value and gradient"] = jax.jit(
            lambda q: loss_and_grad(q, bird, state, desired)
        )
    for name, fn in programs.items():
        t0 = time.perf_counter()
        lowered = fn.lower(z)
        t1 = time.perf_counter()
        text = lowered.compile().as_text()
        t2 = time.perf_counter()
        ops = collections.Counter(re.findall(r"= \S+ (\w[\w-]*)\(", text))
        print(
            f"{name}: trace {t1 - t0:.1f} s, compile {t2 - t1:.1f} s, {text.count(chr(10))} lines"
        )
        print("    " + ", ".join(f"{k} {v}" for k, v in ops.most_common(top)), flush=True)


def _step_by_line(bird, state, top: int) -> None:
    import jax
    import jax.numpy as jnp

    from mjx_bird.physics import sim

    def step(s):
        return sim.step(bird, s, jnp.zeros(15), jnp.zeros(15))[0]

    text = jax.jit(step).lower(state).as_text(debug_info=True)
    aliases = dict(re.findall(r"^(#loc\d+) = loc\((.*)\)$", text, re.M))

    def frames(ref, depth=0):
        body = aliases.get(ref, ref)
        found = re.findall(r'"([^"]+\.py)":(\d+)', body)
        if found or depth > 40:
            return found
        return [f for r in re.findall(r"#loc\d+", body) for f in frames(r, depth + 1)]

    by_file, by_line, n = collections.Counter(), collections.Counter(), 0
    for line in text.splitlines():
        m = re.search(r"loc\((#loc\d+)\)\s*$", line)
        if "stablehlo." not in line or m is None:
            continue
        n += 1
        ours = [f for f in frames(m.group(1)) if "/mjx_bird/" in f[0]]
        path, lineno = ours[0] if ours else ("(outside the package)", "")
        path = path[path.rfind("/mjx_bird/") + 1 :] if "/mjx_bird/" in path else path
        by_file[path] += 1
        by_line[f"{path}:{lineno}"] += 1
    print(f"one physics step: {n} StableHLO operations")
    for k, v in by_file.most_common(top):
        print(f"    {v:6d}  {k}")
    print("  by line:")
    for k, v in by_line.most_common(top):
        print(f"    {v:6d}  {k}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--skip-reverse", action="store_true", help="leave out the reverse mode")
    ap.add_argument("--top", type=int, default=10, help="rows per table")
    a = ap.parse_args()
    import jax

    jax.config.update("jax_enable_compilation_cache", False)
    import numpy as np

    from mjx_bird.physics import model, sim

    bird = model.build().bird
    qvel = np.zeros(bird.mx.nv)
    qvel[0] = 7.0
    state = sim.init(bird, qvel=qvel)
    _program_table(bird, state, a.skip_reverse, a.top)
    _step_by_line(bird, state, a.top)


if __name__ == "__main__":
    main()
