"""Per-thunk profile of one batched step of the population evaluation (aero on, one device).

python experiments/profile_step.py [--batch 1000] [--calls 5] [--top 40] [--hlo step_hlo.txt]
                                  [--scan N] [--aero paper|unsteady]

Compiles ``sim.step`` under the cosine generator, vmapped over ``bench.make_population``, calls
it ``calls`` times under ``jax.profiler`` and prints the time of each XLA thunk (fusion, dot,
library call) per env-step, largest first, with the optimized HLO written to ``--hlo`` to look
the names up (``kind: __ynn_fusion``: a YNNPACK library fusion). Absolute times depend on the
machine's load; the shares are what to read.

``--scan N`` profiles ``bench.population_rollout`` over N steps instead (one call after the
compile and a warm-up; times per env-step): the step as the population evaluation runs it,
inside the scan, where a stage compiled alone would spend its time copying ``mjx.Data``.

``--by-line D`` charges each thunk's time to the package's source lines in its stack instead
(the innermost D of them, from the optimised program's stack-frame table), as shares of the
profiled time: where in the code a step's time goes.
"""

import argparse
import collections
import glob
import re
import sys
import tempfile

import jax

from mjx_bird.bench import run as bench
from mjx_bird.cosine.generator import cosine_controller
from mjx_bird.physics import model, sim


def _frame_tables(text: str) -> tuple:
    """The optimised program's FileNames, FileLocations and StackFrames tables, and for each
    instruction its stack frame and result shape."""
    files, locs, frames, inst = {}, {}, {}, {}
    sec = None
    for line in text.splitlines():
        s = line.strip()
        if s in ("FileNames", "FunctionNames", "FileLocations", "StackFrames"):
            sec = s
            continue
        m = re.match(r"^(\d+) (.*)$", s)
        if sec and m:
            i, rest = int(m.group(1)), m.group(2)
            if sec == "FileNames":
                files[i] = rest.strip('"')
            elif sec == "FileLocations":
                locs[i] = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", rest)}
            elif sec == "StackFrames":
                frames[i] = {k: int(v) for k, v in re.findall(r"(\w+)=(\d+)", rest)}
            continue
        sec = None
        m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = (\S+) .*?stack_frame_id=(\d+)", line)
        if m:
            inst.setdefault(m.group(1), (int(m.group(3)), m.group(2)))
    return files, locs, frames, inst


def _source_lines(fid: int, tables: tuple, depth: int) -> str:
    """The innermost ``depth`` package source lines of stack frame ``fid``, innermost first."""
    files, locs, frames, _ = tables
    out, seen = [], set()
    while fid in frames and fid not in seen and len(out) < depth:
        seen.add(fid)
        loc = locs[frames[fid]["file_location_id"]]
        name = files[loc["file_name_id"]]
        if "mjx_bird" in name:
            out.append(f"{name.split('mjx_bird/')[-1]}:{loc['line']}")
        fid = frames[fid]["parent_frame_id"]
    return " < ".join(out) or "(MJX and JAX internals)"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--calls", type=int, default=5)
    ap.add_argument("--top", type=int, default=40)
    ap.add_argument("--hlo", default=None)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="paper")
    ap.add_argument(
        "--scan", type=int, default=0, help="profile a rollout of N steps (0: one step)"
    )
    ap.add_argument("--by-line", type=int, default=0, metavar="D", help="shares by source line")
    a = ap.parse_args(argv)
    if a.scan < 0 or a.batch < 1 or a.calls < 1 or a.by_line < 0:
        raise SystemExit("--scan and --by-line must be >= 0, --batch and --calls >= 1")
    bird = model.build(physics=model.Physics(aero=a.aero)).bird
    states, params = bench.make_population(bird, a.batch)

    def one(state, p):
        (q_d, qd), _ = cosine_controller(bird, state, p)
        s = sim.step(bird, state, q_d, qd)[0]
        return s.data.qpos, s.data.qvel, s.data.time, s.theta

    if a.scan:  # one call of the rollout: N steps
        exe = bench.population_rollout(bird, a.scan).lower(states, params).compile()
        a.calls = 1
    else:
        exe = jax.jit(jax.vmap(one)).lower(states, params).compile()
    if a.hlo:
        with open(a.hlo, "w", encoding="utf-8") as f:
            f.write(exe.as_text())
    jax.block_until_ready(exe(states, params))
    from jax._src.lib import _profile_data

    with tempfile.TemporaryDirectory() as tmp:
        jax.profiler.start_trace(tmp)
        for _ in range(a.calls):
            out = exe(states, params)
        jax.block_until_ready(out)
        jax.profiler.stop_trace()
        path = glob.glob(f"{tmp}/**/*.xplane.pb", recursive=True)[-1]
        prof = _profile_data.ProfileData.from_file(path)
    total, count = collections.Counter(), collections.Counter()
    for plane in prof.planes:
        for line in plane.lines:
            for ev in line.events:
                total[ev.name] += ev.duration_ns
                count[ev.name] += 1
    steps = a.calls * max(a.scan, 1)  # steps profiled, per member
    per = steps * a.batch
    if a.by_line:
        tables = _frame_tables(exe.as_text())
        by_line = collections.Counter()
        for name, ns in total.items():
            if name in tables[3]:
                by_line[_source_lines(tables[3][name][0], tables, a.by_line)] += ns
        whole = sum(by_line.values())
        print(f"{whole / per:.1f} ns per env-step in the program's thunks; shares by source line:")
        for k, ns in by_line.most_common(a.top):
            print(f"{100 * ns / whole:5.1f} %  {k}")
        return 0
    print(f"{'ns/env-step':>12} {'calls':>5}  thunk")
    for name, ns in total.most_common(a.top):
        print(f"{ns / per:12.1f} {count[name] // steps:5d}  {name[:100]}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
