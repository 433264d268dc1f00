"""The bad cases of ``experiments/cli_robustness.py`` (B1-B9: data lost, a crash, a runaway)
and the checks every case uses (the weak ones: ``cli_robustness_weak``). Each case names its
command (run in the work folder, ``mjx-bird`` on the PATH), the files it is given and how its
outcome is judged."""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import dataclass, field

SAME_LINE = ("Traceback", "unexpected", "Exception ignored")
DEEP = "[" * 100_000 + "]" * 100_000
#: Seconds a run may take to end after the last Ctrl-C.
END_S = 5.0


@dataclass
class Case:
    id: str
    what: str
    cmd: str = ""
    check: object = None
    files: dict = field(default_factory=dict)
    prep: object = None
    signals: tuple = ()  # ((trigger kind, what[, delay s]), (gap s before each SIGINT, ...))
    parallel: tuple = ()
    shown: str = ""
    limit_s: float = 600.0


def error_lines(err: str) -> list[str]:
    return [x for x in err.splitlines() if "error:" in x]


def refused(code: int = 2, *must: str, within_s: float = 60.0):
    """The check of a refusal: exit ``code``, one error line holding every one of ``must``, no
    traceback, no 'unexpected', within ``within_s``."""

    def check(res, work, state):
        lines = error_lines(res.err)
        bad = [s for s in SAME_LINE if s in res.err]
        if res.rc != code:
            return False, f"exit {res.rc}, expected {code}"
        if len(lines) != 1 or bad:
            return False, f"{len(lines)} error lines, {bad or 'no traceback'}"
        missing = [m for m in must if m not in lines[0]]
        if missing:
            return False, f"the line lacks {missing}"
        if res.took_s > within_s:
            return False, f"took {res.took_s:.0f} s"
        return True, f"one line, exit {code}" + (f", names {', '.join(must)}" if must else "")

    return check


def snapshot(folder: str) -> dict:
    return {
        n: open(os.path.join(folder, n), "rb").read()
        for n in sorted(os.listdir(folder))
        if os.path.isfile(os.path.join(folder, n))
    }


def copy_base(name: str):
    def prep(work):
        dst = os.path.join(work, name)
        shutil.rmtree(dst, ignore_errors=True)
        shutil.copytree(os.path.join(work, "base"), dst)
        return snapshot(dst)

    return prep


def also_as_before(name: str, first):
    """``first``'s check, and the folder ``name`` byte for byte as before (its prep's
    snapshot)."""

    def check(res, work, before):
        ok, note = first(res, work, before)
        if snapshot(os.path.join(work, name)) != before:
            return False, f"{note}; {name}/ changed"
        return ok, f"{note}; {name}/ as it was"

    return check


def unchanged(name: str, code: int, *must: str):
    """Refused as ``refused`` says, the folder ``name`` byte for byte as before."""
    return also_as_before(name, refused(code, *must))


def setup(work: str, env: dict) -> None:
    """The flight every record case starts from (it also fills the compilation cache)."""
    import subprocess

    if not os.path.exists(os.path.join(work, "base", "summary.json")):
        subprocess.run(
            ["mjx-bird", "fly", "--seconds", "0.05", "--quiet", "--out", "base"],
            cwd=work, env=env, check=True, capture_output=True,
        )  # fmt: skip


# -- the bad cases ----------------------------------------------------------------------------


def check_lock(res, work, state):
    rcs, errs = res.rc, res.errs
    if sorted(map(str, rcs)) != ["0", "2"]:
        return False, f"exits {rcs}: expected one 0 and one 2"
    winner, loser = (0, 1) if rcs[0] == 0 else (1, 0)
    line = (error_lines(errs[loser]) or [""])[0]
    if "in use by another mjx-bird run (pid " not in line:
        return False, f"the refusal does not name the holder: {line!r}"
    manifest = json.load(open(os.path.join(work, "same", "summary.json")))
    if manifest["command"] != ("fly", "track")[winner]:
        return False, f"same/ holds a {manifest['command']} run"
    listed = sorted(manifest["files"]) == sorted(snapshot(os.path.join(work, "same")))
    return listed, f"{('fly', 'track')[winner]} wrote same/, the other refused naming the pid"


def stale_lock(work):
    import subprocess

    dead = subprocess.Popen(["true"])
    dead.wait()
    os.makedirs(os.path.join(work, "stale"), exist_ok=True)
    open(os.path.join(work, "stale", ".mjx-bird.lock"), "w").write(f"{dead.pid}\n")


def check_stale(res, work, state):
    left = os.path.exists(os.path.join(work, "stale", ".mjx-bird.lock"))
    ok = res.rc == 0 and not left
    return ok, "taken over; released at the end" if ok else f"exit {res.rc}, lock left {left}"


def interrupted(folder: str, keep: tuple, *must: str, partial: bool = False):
    """Exit 130 within END_S of the last Ctrl-C, one line, ``keep`` files in ``folder``."""

    def check(res, work, state):
        ok, note = refused(130, *must, within_s=1e9)(res, work, state)
        if not ok:
            return False, note
        if res.ended_s is None or res.ended_s > END_S:
            return False, f"ended {res.ended_s} s after the signal"
        there = os.listdir(os.path.join(work, folder)) if os.path.isdir(work + "/" + folder) else []
        missing = [k for k in keep if k not in there]
        if missing:
            return False, f"{folder}/ lacks {missing}"
        if partial:
            s = json.load(open(os.path.join(work, folder, "summary.json")))
            if not (s.get("partial") and s.get("simulated_s", 0) > 0):
                return False, "summary.json is not a partial record"
            note = f"partial record of {s['simulated_s']:.1f} s"
        return True, f"{note}; ended {res.ended_s:.1f} s after the last signal; kept {list(keep)}"

    return check


def check_resumed(res, work, state):
    ok = res.rc == 0 and "reused" in res.out and " 0 reused" not in res.out
    return ok, "the rerun reused the finished chunks" if ok else f"not resumed: {res.out[-200:]}"


def crashed(folder: str):
    def check(res, work, state):
        if res.rc != 5:
            return False, f"exit {res.rc}, expected 5 (crashed)"
        line = (error_lines(res.err) or [""])[0]
        if "timestep" in line or "diverged" in line:
            return False, "the line gives the numerical advice"
        s = json.load(open(os.path.join(work, folder, "summary.json")))
        c = s.get("crash") or {}
        have = sorted(os.listdir(os.path.join(work, folder)))
        if not (s.get("crashed") is True and "record.npz" in have and c.get("reason")):
            return False, f"summary crashed={s.get('crashed')}, files {have}"
        return True, (
            f"record and summary written, crashed at t = {c.get('time_s'):.2f} s at "
            f"{c.get('place_m')}: {c.get('reason')}"
        )

    return check


def check_head(res, work, state):
    s = json.load(open(os.path.join(work, "F21", "summary.json")))
    ok = res.rc == 0 and not error_lines(res.err) and len(s["files"]) == 4
    return ok, f"exit {res.rc}, {len(s['files'])} files written, no error line"


def check_cache_file(res, work, state):
    warn = [x for x in res.err.splitlines() if "warning:" in x]
    ok = res.rc == 0 and len(warn) == 1 and "cannot hold the compilation cache" in warn[0]
    return ok, f"exit {res.rc}, {len(warn)} warning line, then the run"


def check_rendered(res, work, state):
    ok = res.rc == 0 and os.path.exists(os.path.join(work, "F9r", "render.json"))
    return ok, "the crashed flight's record renders" if ok else f"exit {res.rc}"


def check_tests(res, work, state):
    ok = res.rc == 0 and "passed" in res.out and "FutureWarning" not in res.out + res.err
    return ok, "passes with FutureWarning an error" if ok else res.out[-200:]


def fifo(work):
    path = os.path.join(work, "fifo")
    if not os.path.exists(path):
        os.mkfifo(path)


def d7(work):
    d = os.path.join(work, "D7")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    open(os.path.join(d, "notes.txt"), "w").write("mine\n")
    open(os.path.join(d, "summary.json"), "w").write('{"command": "build", "files": ["notes.txt"]}')
    return snapshot(d)


SPEC2 = json.dumps({"parameters": {"k_v": [0.1, 0.2]}, "chunk_size": 1})
SPEC2C = json.dumps({"parameters": {"k_v": [0.1, 0.2, 0.3]}, "chunk_size": 1, "seconds": 0.5})
SWEEP_KEEP = ("sweep.json",)
BAD = [
    Case("B1", "two runs into one --out at once", parallel=(
        "mjx-bird fly --seconds 1 --quiet --out same",
        "mjx-bird track --path straight_climb --seconds 0.05 --no-plot --quiet --out same"),
        shown="mjx-bird fly --seconds 1 --quiet --out same & mjx-bird track --path "
        "straight_climb --seconds 0.05 --no-plot --quiet --out same &", check=check_lock),
    Case("B1b", "a lock left by a process that died", "mjx-bird fly --seconds 0.05 --quiet "
         "--out stale", prep=stale_lock, check=check_stale),
    Case("B2", "Ctrl-C while a sweep compiles (12 s after launch)",
         "mjx-bird --no-cache sweep --spec s2.json --out D2", files={"s2.json": SPEC2},
         signals=(("after", 12.0), (0.0,)), check=interrupted("D2", SWEEP_KEEP, "resumes")),
    Case("B2b", "three Ctrl-Cs 0.3 s apart while a sweep compiles",
         "mjx-bird --no-cache sweep --spec s2.json --out D2b", files={"s2.json": SPEC2},
         signals=(("after", 12.0), (0.0, 0.3, 0.3)), check=interrupted("D2b", SWEEP_KEEP)),
    Case("B2c", "Ctrl-C between a sweep's chunks", "mjx-bird sweep --spec s2c.json --out D2c",
         files={"s2c.json": SPEC2C}, signals=(("text", "chunk 1/3"), (0.0,)),
         check=interrupted("D2c", ("sweep.json", "chunk_00000.json"))),
    Case("B2d", "the same sweep again: resumed", "mjx-bird sweep --spec s2c.json --out D2c",
         check=check_resumed),
    Case("B2e", "Ctrl-C while fly compiles (12 s after launch)",
         "mjx-bird --no-cache fly --seconds 4 --quiet --out F2e", prep=copy_base("F2e"),
         signals=(("after", 12.0), (0.0,)), check=also_as_before("F2e", interrupted("F2e", (), "nothing written"))),
    Case("B3", "a sweep past the memory bound",
         "mjx-bird sweep --spec s3.json --out D3",
         files={"s3.json": '{"parameters": {"k_v": [0.1]}, "steps_per_degree": 64, '
                '"seconds": 600}'}, check=refused(2, "--force")),
    Case("B4", "--air /dev/full", "mjx-bird fly --seconds 0.05 --air /dev/full --out D4",
         check=refused(2, "/dev/full", "not a regular file", within_s=30)),
    Case("B4b", "a FIFO as --path", "mjx-bird track --path fifo --seconds 0.05 --out D4",
         prep=fifo, limit_s=120, check=refused(2, "fifo", "not a regular file", within_s=30)),
    Case("B4c", "a FIFO as --record", "mjx-bird render --record fifo --out D4", prep=fifo,
         limit_s=120, check=refused(2, "fifo", "not a regular file", within_s=30)),
    Case("B5", "render into its record's folder with --overwrite",
         "mjx-bird render --record F5/record.npz --out F5 --overwrite --no-video",
         prep=copy_base("F5"), check=unchanged("F5", 2, "record.npz")),
    Case("B6", "a rerun that fails writing (file size limit, as a full disk)",
         "(ulimit -f 12; mjx-bird fly --seconds 0.05 --quiet --out F6)", prep=copy_base("F6"),
         check=unchanged("F6", 4, "cannot write", "left as it was")),
    Case("B7", "fly --overwrite into a folder whose summary.json is not ours",
         "mjx-bird fly --seconds 0.05 --quiet --out D7 --overwrite", prep=d7,
         check=unchanged("D7", 2, "summary.json")),
    Case("B7b", "ga --overwrite into the same folder",
         "mjx-bird ga --wingbeats 1 --no-progress --out D7 --overwrite", prep=d7,
         check=unchanged("D7", 2, "summary.json")),
    Case("B8", "three Ctrl-Cs 0.3 s apart during a flight",
         "MJX_BIRD_TIMELINE=1 mjx-bird fly --seconds 60 --quiet --out F8",
         signals=(("text", "first step starts", 4.0), (0.0, 0.3, 0.3)),
         check=interrupted("F8", ("record.npz", "summary.json"), partial=True)),
    Case("B9", "a tracked flight that crashes (moderate turbulence)",
         "mjx-bird track --path straight_climb --turbulence moderate --wind-seed 777 "
         "--no-plot --quiet --out T9", check=crashed("T9")),
    Case("B9b", "a flight that crashes (a 20 m/s downdraft)",
         "mjx-bird fly --seconds 4 --wind 0,0,-20 --quiet --out F9", check=crashed("F9")),
    Case("B9c", "the crashed flight's record rendered",
         "mjx-bird render --record F9 --no-video --out F9r", check=check_rendered),
]  # fmt: skip
