"""Where a batched step's time goes, by source line: the population rollout of ``aero_cost.py``
(cosine generator, 6 +- 1 m/s start) run once under the JAX profiler, each executed XLA thunk
(a fusion, a dot, a library kernel) timed and charged to the package's source lines in its
stack (the innermost ``--depth`` of them, from the optimised program's stack-frame table).

    python experiments/step_profile.py --aero unsteady --batch 1000 --steps 20 --top 25

The profiler adds its own overhead to every thunk, so read the shares, not the milliseconds,
and compare two programs by ``aero_cost.py``'s interleaved timings, not by two profiles.
"""

import argparse
import collections
import glob
import gzip
import json
import os
import re
import sys
import tempfile


def _tables(text: str) -> tuple:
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


def _where(fid: int, tables: tuple, depth: int) -> str:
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--aero", default="unsteady")
    ap.add_argument("--batch", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--depth", type=int, default=2, help="package source lines per entry")
    a = ap.parse_args()
    work = tempfile.mkdtemp(prefix="step_profile_")
    os.environ["XLA_FLAGS"] = f"{os.environ.get('XLA_FLAGS', '')} --xla_dump_to={work}/hlo".strip()

    import jax

    from mjx_bird.bench.run import make_population, population_rollout
    from mjx_bird.physics import model

    if a.aero not in model.AERO_MODELS:
        print(
            f"--aero {a.aero}: not a model; one of {', '.join(model.AERO_MODELS)}", file=sys.stderr
        )
        sys.exit(2)
    bird = model.build(physics=model.Physics(aero=a.aero)).bird
    states, params = make_population(bird, a.batch)
    fn = population_rollout(bird, a.steps)
    jax.block_until_ready(fn(states, params))
    jax.profiler.start_trace(f"{work}/trace")
    jax.block_until_ready(fn(states, params))
    jax.profiler.stop_trace()
    hlo = [p for p in glob.glob(f"{work}/hlo/*jit_one*cpu_after_optimizations.txt")]
    tables = _tables(open(max(hlo, key=os.path.getsize)).read())
    trace = max(glob.glob(f"{work}/trace/**/*.trace.json.gz", recursive=True), key=os.path.getmtime)
    events = json.load(gzip.open(trace))["traceEvents"]
    inst = tables[3]
    by_line, by_thunk = collections.Counter(), collections.Counter()
    for e in events:
        name = e.get("name", "")
        if e.get("ph") == "X" and name in inst:
            by_thunk[name] += e["dur"]
            by_line[_where(inst[name][0], tables, a.depth)] += e["dur"]
    total = sum(by_thunk.values())
    per = a.batch * a.steps
    print(f"{a.aero}: {total / per:.2f} us per member-step in {len(by_thunk)} thunks (profiled)")
    print("\nby source line (innermost first):")
    for k, v in by_line.most_common(a.top):
        print(f"  {100 * v / total:5.1f} %  {k}")
    print("\nby thunk:")
    for k, v in by_thunk.most_common(a.top):
        print(
            f"  {100 * v / total:5.1f} %  {k} {inst[k][1]}  {_where(inst[k][0], tables, a.depth)}"
        )


if __name__ == "__main__":
    main()
