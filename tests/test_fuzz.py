"""Fuzz: 200 seeded random mutations of valid path files and command lines, then seeded cases
of every input kind (JSON air, sweep specs, landing plans and GA settings, records, command
lines, path files, runs into a folder another run holds; 60 in the suite, more with
``MJX_BIRD_FUZZ_CASES``). Each one either gets past every validation (stopped where the model
would be built: nothing is simulated) or fails with one error line and exit code 2 or 4: never
a traceback, never exit code 1, never more than a few seconds, never a temporary file left in
--out."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
from records import fake_record

from mjx_bird import cli

N_CASES = 200
#: The repository (the holder process imports this tree's package, wherever the test's cwd is).
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SEED = 20240611
CASE_LIMIT_S = 10.0  # a case that takes longer counts as a hang

TOKENS = (
    "-1", "0", "1e-9", "nan", "inf", "-inf", "1e309", "9223372036854775808", "", "abc",
    "3601", "0x10", "1_000", "  7", "\u00e9", "1e9", "-0", "2.5", "64", "65", "20.1",
)  # fmt: skip
CSV_INSERTS = (",", "\n", "-", "e", "9", "nan", "inf", "\x00", "\ufeff", " ", '"', "1e308", ";")


class Built(BaseException):
    """Raised where the model would be built or a render drawn: the input was accepted."""


@pytest.fixture
def accepted(monkeypatch):
    def stop(*args, **kwargs):
        raise Built

    monkeypatch.setattr("mjx_bird.physics.model.build", stop)
    for mod in ("common", "fly", "track", "info"):
        monkeypatch.setattr(f"mjx_bird.cli.{mod}.build_model", stop)
    monkeypatch.setattr("mjx_bird.viz.plots.time_series", stop)


def valid_csv(rng) -> str:
    n = int(rng.integers(2, 12))
    x = 100.0 + 10.0 * np.arange(n)
    return "x,y,z\n" + "".join(f"{v:g},0,{10 + 0.1 * i:g}\n" for i, v in enumerate(x))


def mutate_text(rng, text: str) -> str:
    for _ in range(int(rng.integers(1, 4))):
        op = int(rng.integers(6))
        i = int(rng.integers(len(text) + 1))
        if op == 0 and text:
            text = text[:i] + text[i + 1 :]
        elif op == 1:
            text = text[:i] + str(rng.choice(CSV_INSERTS)) + text[i:]
        elif op == 2:
            lines = text.splitlines(True)
            j = int(rng.integers(len(lines))) if lines else 0
            text = "".join(lines[: j + 1] + lines[j:])
        elif op == 3:
            text = text[:i]
        elif op == 4:
            text = text.replace(str(rng.choice(["100", "10", "0"])), str(rng.choice(TOKENS)), 1)
        else:
            lines = text.splitlines(True)
            rng.shuffle(lines)
            text = "".join(lines)
    return text


def valid_argvs(tmp, rec_dir) -> list[list[str]]:
    out = os.path.join(tmp, "out")
    return [
        ["fly", "--seconds", "2", "--out", out, "--quiet"],
        ["fly", "--frequency", "1.5", "--steps-per-degree", "1", "--eq5", "range", "--out", out],
        ["track", "--path", "straight_climb", "--out", out, "--quiet", "--no-plot"],
        ["track", "--path", os.path.join(tmp, "p.csv"), "--seconds", "5", "--out", out],
        ["render", "--record", rec_dir, "--no-video", "--duration", "0.02", "--out", out],
        ["render", "--record", rec_dir, "--fps", "30", "--speed", "1", "--width", "64",
         "--height", "48", "--out", out],
        ["optimize", "--wingbeats", "1", "--steps", "2", "--seed", "3", "--delta", "0.4",
         "--start-speed", "6", "--out", out],
        ["info", "--frequency", "1.5"],
    ]  # fmt: skip


def mutate_argv(rng, argv: list[str]) -> list[str]:
    argv = list(argv)
    for _ in range(int(rng.integers(1, 3))):
        op = int(rng.integers(4))
        i = int(rng.integers(1, len(argv))) if len(argv) > 1 else 0
        if op == 0 and len(argv) > 1:  # a value (or a flag) replaced
            argv[i] = str(rng.choice(TOKENS))
        elif op == 1 and len(argv) > 1:  # something dropped
            del argv[i]
        elif op == 2:  # a flag repeated with a bad value
            flags = [a for a in argv if a.startswith("--")] or ["--seconds"]
            argv += [str(rng.choice(flags)), str(rng.choice(TOKENS))]
        else:
            argv.insert(i, str(rng.choice(["--no-such-flag", "--seconds", "--out", "-"])))
    return argv


def test_fuzz_cli_and_path_files(tmp_path, accepted, capsys, monkeypatch):
    from mjx_bird.physics import model

    monkeypatch.chdir(tmp_path)
    mj, xml = model.compile_mj()
    rec_dir = fake_record(tmp_path / "rec", mj, xml)
    rng = np.random.default_rng(SEED)
    outcomes = {"accepted": 0, 2: 0, 4: 0}
    slowest = 0.0
    for case in range(N_CASES):
        with open(tmp_path / "p.csv", "w", encoding="utf-8", errors="surrogatepass") as f:
            f.write(mutate_text(rng, valid_csv(rng)))
        if case % 2:
            argv = ["track", "--path", str(tmp_path / "p.csv"), "--out", str(tmp_path / "out")]
        else:
            choices = valid_argvs(str(tmp_path), rec_dir)
            argv = mutate_argv(rng, choices[int(rng.integers(len(choices)))])
        t0 = time.monotonic()
        try:
            rc = cli.main(argv)
        except SystemExit as e:
            rc = e.code
        except Built:
            rc = "accepted"
        slowest = max(slowest, time.monotonic() - t0)
        err = capsys.readouterr().err
        what = f"case {case}: {argv!r}\n{err}"
        assert time.monotonic() - t0 < CASE_LIMIT_S, what
        assert "Traceback" not in err, what
        assert rc in outcomes, what
        if rc != "accepted":
            assert len([x for x in err.splitlines() if "error:" in x]) == 1, what
        outcomes[rc] += 1
        out = tmp_path / "out"
        if out.is_dir():
            assert not [p for p in os.listdir(out) if ".tmp" in p], what
    print(f"fuzz outcomes over {N_CASES} cases: {outcomes}; slowest case {slowest:.2f} s")
    assert outcomes[2] > N_CASES // 4 and outcomes["accepted"] > 0


# ---------------------------------------------------------------------------------------------
# Every input kind: JSON files (air, sweep spec, landing plan, GA settings), records, command
# lines, path files, and runs into a folder another run holds
# ---------------------------------------------------------------------------------------------

#: Cases of ``test_fuzz_every_input_kind`` (the suite's; ``MJX_BIRD_FUZZ_CASES=500`` for more).
N_KINDS_CASES = int(os.environ.get("MJX_BIRD_FUZZ_CASES", "60"))
KINDS = ("air", "spec", "plan", "settings", "record", "argv", "path", "busy")
JSON_INSERTS = (
    "{", "}", "[", "]", '"', ",", ":", "NaN", "Infinity", "-Infinity", "1e400", "true", "null",
    "1e39", "-0", "\\u0000", "\ufeff", " ", "9" * 30, '"a": 1, "a": 2, ',
)  # fmt: skip
JSON_VALUES = (
    None, True, False, 0, -1, 1e308, 1e-320, 3.5, 2**64, "", "abc", "light", [], {}, [1, 2],
    [0.0, 0.0, 0.0], [[1]], {"low": 0, "high": 1}, {"low": 1, "high": 0, "num": 3},
)  # fmt: skip


def valid_json(kind: str, rng) -> dict:
    from mjx_bird.cli.ga import DEFAULTS

    if kind == "air":
        return [
            {"steady": [1.0, 0.0, 0.0]},
            {"gusts": [{"amplitude": 2.0, "gradient_distance": 10.0, "start_time": 1.0}]},
            {"turbulence": {"intensity": "light", "seed": 3}, "onset": 1.0, "ramp": 2.0},
        ][int(rng.integers(3))]
    if kind == "spec":
        return {
            "parameters": {"k_v": [0.1, 0.2], "start_speed": {"low": 5, "high": 7, "num": 2}},
            "seconds": 0.5,
            "chunk_size": 4,
            "seed": 1,
        }
    if kind == "plan":
        return {"approach_distance": 90.0, "v_approach": 6.0, "flare_height": 2.5}
    return dict(DEFAULTS)


def mutate_json(rng, obj, depth: int = 0):
    """A structural mutation of a JSON value: a value replaced, a key dropped or added, a
    nest made deep."""
    if isinstance(obj, dict) and obj and rng.random() < 0.7:
        obj = dict(obj)
        k = list(obj)[int(rng.integers(len(obj)))]
        op = int(rng.integers(4))
        if op == 0:
            del obj[k]
        elif op == 1:
            obj["unknown_" + str(int(rng.integers(9)))] = 1
        else:
            obj[k] = mutate_json(rng, obj[k], depth + 1)
        return obj
    if isinstance(obj, list) and obj and rng.random() < 0.6:
        obj = list(obj)
        i = int(rng.integers(len(obj)))
        obj[i] = mutate_json(rng, obj[i], depth + 1)
        return obj
    if rng.random() < 0.1:
        n = int(rng.integers(50, 200))
        return json.loads("[" * n + "1" + "]" * n)
    return JSON_VALUES[int(rng.integers(len(JSON_VALUES)))]


def json_text(rng, kind: str) -> str:
    obj = valid_json(kind, rng)
    for _ in range(int(rng.integers(0, 3))):
        obj = mutate_json(rng, obj)
    text = json.dumps(obj)
    if rng.random() < 0.5:  # and text-level damage
        for _ in range(int(rng.integers(1, 3))):
            i = int(rng.integers(len(text) + 1))
            op = int(rng.integers(3))
            if op == 0:
                text = text[:i] + str(rng.choice(JSON_INSERTS)) + text[i:]
            elif op == 1:
                text = text[:i] + text[i + 1 :]
            else:
                text = text[:i]
    return text


def mutated_record(rng, folder, mj, xml) -> str:
    """A record of ``fake_record`` damaged one way or two: an array dropped, reshaped, of
    another type, not finite; the npz truncated or not an npz; model.xml damaged."""
    n = int(rng.integers(1, 8))
    rec = {
        "time": np.arange(n) * 0.01,
        "qpos": np.tile(mj.qpos0, (n, 1)),
        "qvel": np.zeros((n, mj.nv)),
        "ctrl": np.zeros((n, mj.nu)),
        "xfrc_applied": np.zeros((n, mj.nbody, 6)),
        "theta": np.zeros(n),
        "com": np.zeros((n, 3)),
    }
    for _ in range(int(rng.integers(1, 3))):
        k = list(rec)[int(rng.integers(len(rec)))]
        op = int(rng.integers(7))
        if op == 0:
            del rec[k]
        elif op == 1:
            rec[k] = rec[k].reshape(-1)
        elif op == 2:
            rec[k] = rec[k][:-1]
        elif op == 3:
            rec[k] = np.full(rec[k].shape, np.nan)
        elif op == 4:
            rec[k] = rec[k].astype(str)
        elif op == 5:
            rec[k] = rec[k][..., None]
        else:
            rec["time"] = rec["time"][::-1].copy()
    fake_record(folder, mj, xml, n=n)
    path = os.path.join(folder, "record.npz")
    np.savez(path, **rec)
    damage = int(rng.integers(6))
    if damage == 0:
        data = open(path, "rb").read()
        open(path, "wb").write(data[: int(rng.integers(len(data)))])
    elif damage == 1:
        np.save(os.path.join(folder, "x.npy"), np.zeros(3))
        os.replace(os.path.join(folder, "x.npy"), path)
    elif damage == 2:
        text = open(os.path.join(folder, "model.xml")).read()
        open(os.path.join(folder, "model.xml"), "w").write(text[: int(rng.integers(len(text)))])
    return path


def _holder(folder: str) -> subprocess.Popen:
    """Another mjx-bird run holding ``folder`` (its lock) until its stdin closes."""
    code = (
        "import sys\n"
        "from mjx_bird.io.runfolder import RunFolder\n"
        f"f = RunFolder({folder!r}, 'fly')\n"
        "print('held', flush=True)\n"
        "sys.stdin.read()\n"
    )
    p = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": ROOT},
    )
    assert p.stdout.readline().strip() == "held"
    return p


def kind_case(kind: str, rng, tmp, case: int, mj, xml, rec_dir, busy) -> list[str]:
    """The command line of one case of ``kind`` (its input files written under ``tmp``)."""
    out = os.path.join(tmp, f"out{case % 3}")
    if kind in ("air", "spec", "plan", "settings"):
        f = os.path.join(tmp, f"{kind}.json")
        with open(f, "w", encoding="utf-8", errors="surrogatepass") as fh:
            fh.write(json_text(rng, kind))
        if kind == "air":
            cmd = ["fly", "--seconds", "1", "--air", f] if case % 2 else ["track", "--path",
                   "straight_climb", "--air", f, "--no-plot"]  # fmt: skip
            return [*cmd, "--out", out]
        if kind == "spec":
            return ["sweep", "--spec", f, "--out", os.path.join(tmp, f"sweep{case}")]
        if kind == "plan":
            return ["land", "--target", "300", "0", "0", "--plan", f, "--out", out]
        d = os.path.join(tmp, f"ga{case}")
        os.makedirs(d)
        os.replace(f, os.path.join(d, "settings.json"))
        return ["ga", "--resume", d, "--no-progress"]
    if kind == "record":
        path = mutated_record(rng, os.path.join(tmp, f"rec{case}"), mj, xml)
        return ["render", "--record", path, "--no-video", "--out", out]
    if kind == "path":
        with open(os.path.join(tmp, "p.csv"), "w", encoding="utf-8", errors="surrogatepass") as f:
            f.write(mutate_text(rng, valid_csv(rng)))
        return ["track", "--path", os.path.join(tmp, "p.csv"), "--out", out]
    if kind == "busy":
        choices = [
            ["fly", "--seconds", "1"],
            ["track", "--path", "straight_climb"],
            ["render", "--record", rec_dir, "--no-video"],
            ["land", "--target", "300", "0", "0"],
        ]
        return [*choices[int(rng.integers(len(choices)))], "--out", busy]
    choices = valid_argvs(tmp, rec_dir)
    return mutate_argv(rng, choices[int(rng.integers(len(choices)))])


def test_fuzz_every_input_kind(tmp_path, accepted, capsys, monkeypatch):
    """Seeded cases of every input kind (``KINDS``, in turn): each is accepted (stopped where the
    model would be built or a render drawn) or one error line with exit code 2 or 4; never a
    traceback, never exit 1, never a hang, never a temporary or staging file left behind. A
    run into a folder another run holds is refused naming its pid."""
    from mjx_bird.io import runfolder
    from mjx_bird.physics import model

    monkeypatch.chdir(tmp_path)
    mj, xml = model.compile_mj()
    rec_dir = fake_record(tmp_path / "rec", mj, xml)
    busy = str(tmp_path / "busy")
    holder = _holder(busy)
    rng = np.random.default_rng(SEED + 1)
    outcomes: dict = {}
    slowest = 0.0
    try:
        for case in range(N_KINDS_CASES):
            kind = KINDS[case % len(KINDS)]
            argv = kind_case(kind, rng, str(tmp_path), case, mj, xml, rec_dir, busy)
            t0 = time.monotonic()
            try:
                rc = cli.main(argv)
            except SystemExit as e:
                rc = e.code
            except Built:
                rc = "accepted"
            took = time.monotonic() - t0
            slowest = max(slowest, took)
            err = capsys.readouterr().err
            what = f"case {case} ({kind}): {argv!r}\n{err}"
            assert took < CASE_LIMIT_S, what
            assert "Traceback" not in err and "unexpected" not in err, what
            assert rc in ("accepted", 2, 4), what
            if rc != "accepted":
                assert len([x for x in err.splitlines() if "error:" in x]) == 1, what
            if kind == "busy":
                assert rc == 2 and f"pid {holder.pid}" in err, what
            outcomes[(kind, rc)] = outcomes.get((kind, rc), 0) + 1
            for d in os.listdir(tmp_path):
                if d.startswith(("out", "sweep")) and os.path.isdir(tmp_path / d):
                    left = [p for p in os.listdir(tmp_path / d) if ".tmp" in p]
                    left += [p for p in os.listdir(tmp_path / d) if p.startswith(".mjx-bird")]
                    assert not left, (what, left)
            assert not runfolder._OPEN and not runfolder._HELD, what  # every lock released
    finally:
        holder.stdin.close()
        holder.wait(30)
    summary = {f"{k}:{rc}": n for (k, rc), n in sorted(outcomes.items(), key=str)}
    print(f"fuzz outcomes over {N_KINDS_CASES} cases: {summary}; slowest case {slowest:.2f} s")
    assert sum(n for (k, rc), n in outcomes.items() if rc == "accepted") > 0
