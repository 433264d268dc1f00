"""Does an XLA CPU flag make the compilations that dominate the test suite cheaper?

Each setting runs in a fresh process (XLA reads ``XLA_FLAGS`` once, at its backend's start; no
compilation cache): it compiles and runs two programs, 540 steps (one wingbeat at 1.5 Hz) of the
cosine generator from 6 m/s on the paper's model, and that rollout's forward-mode derivative
along the wingbeat amplitude, and prints the seconds to compile, the milliseconds per run
(median of --reps) and a digest of the outputs (the same digest: the same numbers to the bit).
The settings run one after another, --rounds times, interleaved; compare them within one run.

    python experiments/compile_flags.py --rounds 2 -- \
        "" "--xla_llvm_disable_expensive_passes=true" "--xla_backend_optimization_level=1"

(each setting one ``XLA_FLAGS`` string, after ``--``; "" is XLA's defaults).

The package adds its own flags (``mjx_bird.XLA_CPU_FLAGS``) only where ``MJX_BIRD_XLA_YNN_DOT=1``
asks for them, as in any run.
"""

import argparse
import json
import os
import subprocess
import sys

_CHILD = r"""
import hashlib, json, sys, time
import jax, jax.numpy as jnp, numpy as np
from mjx_bird.cosine.generator import CosineParams, cosine_controller
from mjx_bird.physics import model, sim

reps = int(sys.argv[1])
bird = model.build().bird
qvel = np.zeros(bird.mx.nv)
qvel[0] = 6.0
s0 = jax.device_put(sim.init(bird, qvel=qvel), jax.devices()[0])


def run(state0, params):
    s, _, _ = sim.rollout(bird, state0, cosine_controller, params, 540, aero_on=True)
    return s.data.qpos


def derivative(state0, params, dparams):
    return jax.jvp(lambda p: run(state0, p), (params,), (dparams,))


p = CosineParams.make(0.45)
dp = CosineParams(jnp.ones_like(p.delta), jnp.zeros_like(p.offset))  # along Delta
out = {}
for name, fn, args in (("rollout", run, (s0, p)), ("derivative", derivative, (s0, p, dp))):
    t = time.perf_counter()
    exe = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - t
    jax.block_until_ready(exe(*args))
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        r = jax.block_until_ready(exe(*args))
        times.append(time.perf_counter() - t)
    digest = hashlib.sha1(b"".join(np.asarray(x).tobytes() for x in jax.tree.leaves(r)))
    out[name] = {
        "compile_s": round(compile_s, 2),
        "run_ms": round(1e3 * sorted(times)[len(times) // 2], 2),
        "digest": digest.hexdigest()[:12],
    }
print("RESULT " + json.dumps(out))
"""


def measure(flags: str, reps: int) -> dict:
    env = {**os.environ, "XLA_FLAGS": flags, "JAX_PLATFORMS": "cpu"}
    env.pop("MJX_BIRD_CACHE", None)
    p = subprocess.run(
        [sys.executable, "-c", _CHILD, str(reps)], env=env, capture_output=True, text=True
    )
    for line in p.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    tail = (p.stderr.strip().splitlines() or ["no output"])[-1]
    return {"error": tail}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument(
        "flags",
        nargs="*",
        default=["", "--xla_llvm_disable_expensive_passes=true"],
        help="XLA_FLAGS settings, after --",
    )
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds of every setting")
    ap.add_argument("--reps", type=int, default=5, help="timed runs per program")
    ap.add_argument("--out", default=None, help="JSON file of every measurement")
    a = ap.parse_args()
    if a.rounds < 1 or a.reps < 1:
        raise SystemExit("compile_flags: --rounds and --reps must be at least 1")
    rows = []
    for k in range(a.rounds):
        for flags in a.flags:
            r = measure(flags, a.reps)
            rows.append({"round": k, "flags": flags, **r})
            if "error" in r:
                print(f"round {k} {flags or '(none)'}: {r['error']}", flush=True)
                continue
            cells = "  ".join(
                f"{n} compile {v['compile_s']:6.2f} s run {v['run_ms']:7.2f} ms [{v['digest']}]"
                for n, v in r.items()
            )
            print(f"round {k} {flags or '(none)':45s} {cells}", flush=True)
    if a.out:
        tmp = a.out + ".tmp"
        with open(tmp, "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
