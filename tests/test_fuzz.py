"""Fuzz: 200 seeded random mutations of valid path files and command lines. Each one either
gets past every validation (stopped where the model would be built: nothing is simulated) or
fails with one error line and exit code 2 or 4: never a traceback, never exit code 1, never
more than a few seconds, never a temporary file left in --out."""

from __future__ import annotations

import os
import time

import numpy as np
import pytest
from records import fake_record

from mjx_bird import cli

N_CASES = 200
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
