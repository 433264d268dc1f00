"""The command line under a user's mistakes and under stress: every case of the robustness table
run as a user types it, in a shell, each command a process of its own.

python experiments/cli_robustness.py --out docs/results/cli [--only B1,W3] [--work DIR]

The cases (``cli_robustness_cases.py``, ``cli_robustness_weak.py``) are the bad cases (data lost, crash,
runaway: B1-B9) and the weak ones (a user's mistake met by exit 1 or an unclear line: W1-...).
Each runs in a work folder (``--work``, default a fresh temporary one) with ``mjx-bird`` on the
PATH (this tree's package) and a compilation cache of its own; a case whose command needs a
Ctrl-C gets SIGINT sent to its process group, as a terminal sends it. Writes
``robustness.md`` (the table: command, exit code, the last line, whether the case meets what
the command line promises) and ``robustness.json`` to --out; with ``--only``, the cases named
replace their rows there.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@dataclass
class Result:
    """What one case's command did."""

    rc: object  # the exit code ("hang" past the case's limit); a list for parallel runs
    out: str = ""
    err: str = ""
    took_s: float = 0.0
    ended_s: float | None = None  # seconds from the last signal to the exit
    pids: list = field(default_factory=list)
    errs: list = field(default_factory=list)  # per command of a parallel case

    def last_line(self) -> str:
        for text in (self.err, self.out):
            lines = [x.strip() for x in text.splitlines() if x.strip()]
            if lines:
                return lines[-1]
        return ""


def environment(work: str, cache: str) -> dict:
    """The environment of every case: ``mjx-bird`` (this tree's) first on the PATH."""
    bin_dir = os.path.join(work, "bin")
    os.makedirs(bin_dir, exist_ok=True)
    wrapper = os.path.join(bin_dir, "mjx-bird")
    with open(wrapper, "w") as f:
        f.write(f'#!/bin/sh\nexec "{sys.executable}" -m mjx_bird.cli "$@"\n')
    os.chmod(wrapper, 0o755)
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "MJX_BIRD_CACHE")}
    env.update(
        PATH=f"{bin_dir}:{env.get('PATH', '/usr/bin:/bin')}",
        PYTHONPATH=ROOT,
        MUJOCO_GL="egl",
        MJX_BIRD_CACHE=cache,
        PYTHON=sys.executable,
        ROOT=ROOT,
    )
    return env


def _popen(cmd: str, work: str, env: dict) -> subprocess.Popen:
    return subprocess.Popen(
        ["bash", "-c", f"set -o pipefail; {cmd}"],
        cwd=work,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        errors="replace",
        start_new_session=True,  # its own process group: a Ctrl-C reaches all of it
    )


def _collect(p: subprocess.Popen) -> tuple[list, list, threading.Thread]:
    out, err = [], []

    def read(stream, into):
        for line in stream:
            into.append(line)

    threads = [
        threading.Thread(target=read, args=(p.stdout, out), daemon=True),
        threading.Thread(target=read, args=(p.stderr, err), daemon=True),
    ]
    for t in threads:
        t.start()
    return out, err, threads


def _wait(p: subprocess.Popen, limit_s: float):
    try:
        return p.wait(limit_s)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        return "hang"


def _triggered(trigger, t0: float, err: list, work: str) -> bool:
    kind, what = trigger[0], trigger[1]
    if kind == "after":
        return time.monotonic() - t0 >= what
    if kind == "text":
        return any(what in line for line in err)
    return os.path.exists(os.path.join(work, what))  # "file"


def run_case(case, work: str, env: dict) -> Result:
    """Run ``case.cmd`` (``case.parallel``: several at once), sending its signals."""
    t0 = time.monotonic()
    if case.parallel:
        procs = [_popen(c, work, env) for c in case.parallel]
        got = [_collect(p) for p in procs]
        rcs = [_wait(p, case.limit_s) for p in procs]
        for _, _, threads in got:
            for t in threads:
                t.join(5)
        errs = ["".join(e) for _, e, _ in got]
        return Result(rcs, "", "\n".join(errs), time.monotonic() - t0, None,
                      [p.pid for p in procs], errs)  # fmt: skip
    p = _popen(case.cmd, work, env)
    out, err, threads = _collect(p)
    ended = None
    if case.signals:
        trigger, gaps = case.signals
        while p.poll() is None and not _triggered(trigger, t0, err, work):
            if time.monotonic() - t0 > case.limit_s:
                break
            time.sleep(0.05)
        time.sleep(trigger[2] if len(trigger) > 2 else 0.0)
        for gap in gaps:
            time.sleep(gap)
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGINT)
        t_sig = time.monotonic()
    rc = _wait(p, case.limit_s)
    if case.signals:
        ended = time.monotonic() - t_sig
    for t in threads:
        t.join(5)
    return Result(rc, "".join(out), "".join(err), time.monotonic() - t0, ended, [p.pid])


def run_all(cases, work: str, env: dict) -> list[dict]:
    rows = []
    for case in cases:
        for name, text in case.files.items():
            path = os.path.join(work, name)
            os.makedirs(os.path.dirname(path), exist_ok=True)
            with open(path, "w") as f:
                f.write(text)
        state = case.prep(work) if case.prep else None
        res = run_case(case, work, env)
        try:
            ok, note = case.check(res, work, state)
        except Exception as e:  # a check that cannot even look: the case does not meet it
            ok, note = False, f"check failed: {type(e).__name__}: {e}"
        row = {
            "id": case.id,
            "case": case.what,
            "command": case.shown or case.cmd,
            "exit": res.rc,
            "last_line": res.last_line().replace(work + "/", ""),
            "meets": bool(ok),
            "note": note,
            "took_s": round(res.took_s, 1),
            "ended_after_signal_s": None if res.ended_s is None else round(res.ended_s, 2),
        }
        rows.append(row)
        print(f"{case.id}: exit {res.rc} in {res.took_s:.1f} s, meets {ok} {note}", flush=True)
        if not ok:
            print(res.err[-3000:], file=sys.stderr, flush=True)
    return rows


def _cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def write_table(rows: list[dict], out: str, command: str) -> None:
    from mjx_bird.io import writers

    meets = sum(r["meets"] for r in rows)
    head = [
        "# The command line under mistakes and stress",
        "",
        f"Produced by `{command}`: each case run as a user types it (its own process, a shell, "
        "`mjx-bird` this tree's); a Ctrl-C is SIGINT to the process group. *Meets* is whether "
        "it does what the command line promises ([docs/cli.md](../../cli.md), the exit codes "
        "of the [README](../../../README.md#commands)): a refusal is one line naming the file, "
        "key or row and the allowed range, exit 2 (or the table's code), no traceback, no "
        "'unexpected'; the bad cases as each row's note says.",
        "",
        f"**{meets} of {len(rows)} cases meet it.**",
        "",
        "| id | case | command | exit | last line | meets |",
        "|---|---|---|---|---|---|",
    ]
    body = [
        f"| {r['id']} | {_cell(r['case'])} | `{_cell(r['command'])}` | {_cell(r['exit'])} | "
        f"{_cell(r['last_line'][:240])} | {'yes' if r['meets'] else '**no**'}: "
        f"{_cell(r['note'])} |"
        for r in rows
    ]
    os.makedirs(out, exist_ok=True)
    writers.write_text(os.path.join(out, "robustness.md"), "\n".join(head + body) + "\n")
    writers.write_json(os.path.join(out, "robustness.json"), rows)


def merged(rows: list[dict], out: str, order: list[str]) -> list[dict]:
    """``rows`` in place of the rows of the same cases in ``out``'s robustness.json (a rerun
    of some cases: ``--only``), in the order of the cases."""
    path = os.path.join(out, "robustness.json")
    by_id = {}
    if os.path.exists(path):
        by_id = {r["id"]: r for r in json.load(open(path)) if r["id"] in order}
    by_id.update({r["id"]: r for r in rows})
    return sorted(by_id.values(), key=lambda r: order.index(r["id"]))


def main() -> None:
    import cli_robustness_cases as cases_module
    import cli_robustness_weak

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/cli")
    p.add_argument("--only", default="", help="comma-separated case ids (default: all)")
    p.add_argument("--work", default=None, help="work folder (default: a new temporary one)")
    p.add_argument("--cache", default=None, help="compilation cache (default: in --work)")
    p.add_argument("--no-write", action="store_true", help="print only (with --only)")
    a = p.parse_args()
    work = os.path.abspath(a.work or tempfile.mkdtemp(prefix="mjx-bird-cli-"))
    os.makedirs(work, exist_ok=True)
    env = environment(work, os.path.abspath(a.cache or os.path.join(work, "cache")))
    cases = cases_module.BAD + cli_robustness_weak.WEAK
    if a.only:
        want = a.only.split(",")
        cases = [c for c in cases if c.id in want]
    cases_module.setup(work, env)
    rows = run_all(cases, work, env)
    if not a.no_write:
        order = [c.id for c in cases_module.BAD + cli_robustness_weak.WEAK]
        write_table(merged(rows, a.out, order), a.out, "python experiments/cli_robustness.py")
    print(f"{sum(r['meets'] for r in rows)} of {len(rows)} cases meet it; work folder {work}")
    if not a.work:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
