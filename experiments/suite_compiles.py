"""Where the test suite's time goes: the XLA compilations its test processes made, summed per
test module and per jitted function, from the log a run writes with
``MJX_BIRD_TEST_COMPILE_LOG=FOLDER`` (tests/conftest.py). Compilations in the command-line and
training subprocesses the tests start are not in it.

    MJX_BIRD_TEST_COMPILE_LOG=/tmp/compiles python -m pytest -q
    python experiments/suite_compiles.py /tmp/compiles --top 20
    python experiments/suite_compiles.py /tmp/compiles --timeline

``--timeline``: each test process's test modules in the order it ran them, with the seconds
from the end of one module's last test to the end of the next one's (from the ``tests-*.jsonl``
files).
"""

import argparse
import collections
import glob
import json
import os


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folder", help="the MJX_BIRD_TEST_COMPILE_LOG folder of a run")
    ap.add_argument("--top", type=int, default=20, help="rows per table")
    ap.add_argument("--over", type=float, default=1.0, help="s: the compilations counted as long")
    ap.add_argument(
        "--timeline", action="store_true", help="the modules each process ran, in order"
    )
    a = ap.parse_args()
    if a.timeline:
        timeline(a.folder)
        return
    rows = []
    for path in sorted(glob.glob(os.path.join(a.folder, "compiles-*.jsonl"))):
        with open(path) as f:
            rows += [json.loads(line) for line in f if line.strip()]
    if not rows:
        raise SystemExit(
            f"{a.folder}: no compiles-*.jsonl files (was MJX_BIRD_TEST_COMPILE_LOG set?)"
        )
    total = sum(r["seconds"] for r in rows)
    long = [r for r in rows if r["seconds"] > a.over]
    print(
        f"{len(rows)} compilations, {total:.0f} s; {len(long)} over {a.over:g} s, "
        f"{sum(r['seconds'] for r in long):.0f} s"
    )
    by_module = collections.Counter()
    for r in rows:
        by_module[r["test"].split("::")[0]] += r["seconds"]
    print("\nseconds  test module")
    for name, s in by_module.most_common(a.top):
        print(f"{s:7.1f}  {name}")
    by_test = collections.defaultdict(list)
    for r in long:
        by_test[(r["test"], r["function"])].append(r["seconds"])
    print(f"\nseconds  count  function  test (compilations over {a.over:g} s)")
    ranked = sorted(by_test.items(), key=lambda kv: -sum(kv[1]))
    for (test, fn), secs in ranked[: a.top]:
        print(f"{sum(secs):7.1f}  {len(secs):5d}  {fn}  {test}")


def timeline(folder: str) -> None:
    for path in sorted(glob.glob(os.path.join(folder, "tests-*.jsonl"))):
        with open(path) as f:
            rows = [json.loads(line) for line in f if line.strip()]
        if not rows:
            continue
        spans, last = [], None  # [module, seconds]
        for r in rows:
            module = r["test"].split("::")[0]
            if not spans or spans[-1][0] != module:
                spans.append([module, 0.0])
            if last is not None:
                spans[-1][1] += r["t"] - last
            last = r["t"]
        total = rows[-1]["t"] - rows[0]["t"]
        print(f"process {rows[0]['worker']}: {len(rows)} tests over {total:.0f} s")
        for module, secs in spans:
            print(f"  {secs:7.1f}  {module}")


if __name__ == "__main__":
    main()
