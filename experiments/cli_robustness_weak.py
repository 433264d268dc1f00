"""The weak cases of ``experiments/cli_robustness.py`` (W1-...): a user's mistake, to be met
by one line naming the file, key or row, exit 2 or the README's code."""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
from cli_robustness_cases import (
    DEEP,
    Case,
    check_cache_file,
    check_head,
    check_tests,
    copy_base,
    interrupted,
    refused,
)


def ga_folder(name: str, text=None, checkpoint=None):
    def prep(work):
        from mjx_bird.cli.ga import DEFAULTS

        d = os.path.join(work, name)
        shutil.rmtree(d, ignore_errors=True)
        os.makedirs(d)
        body = text if text is not None else json.dumps(dict(DEFAULTS))
        open(os.path.join(d, "settings.json"), "w").write(body)
        if checkpoint is not None:
            np.savez(os.path.join(d, "checkpoint.npz"), **checkpoint)

    return prep


def ga_settings(**change) -> str:
    from mjx_bird.cli.ga import DEFAULTS

    return json.dumps({**DEFAULTS, **change})


def broken_record(name: str, how: str):
    def prep(work):
        d = os.path.join(work, name)
        copy_base(name)(work)
        rec = os.path.join(d, "record.npz")
        z = dict(np.load(rec))
        if how == "no_theta":
            z.pop("theta")
        elif how == "xfrc_rank":
            z["xfrc_applied"] = z["xfrc_applied"][:, 0, :]
        if how == "npy":
            np.save(os.path.join(d, "x.npy"), z["qpos"])
            os.replace(os.path.join(d, "x.npy"), rec)
        elif how == "bad_xml":
            open(os.path.join(d, "model.xml"), "w").write("<mujoco><worldbody>\n")
        else:
            np.savez(rec, **z)

    return prep


def start_2d(work):
    z = np.load(os.path.join(work, "base", "record.npz"))
    np.savez(os.path.join(work, "s2d.npz"), qpos=z["qpos"][:2], qvel=z["qvel"][0])


def symlink_loop(work):
    for a, b in (("loop", "loop2"), ("loop2", "loop")):
        if not os.path.lexists(os.path.join(work, a)):
            os.symlink(b, os.path.join(work, a))


def a_file(work):
    open(os.path.join(work, "FILE"), "w").write("x\n")


def a_dir(work):
    os.makedirs(os.path.join(work, "DIR"), exist_ok=True)


CKPT = {"fingerprint": np.asarray("[1, 2]"), "degree": np.asarray(3), "fitness": np.zeros(9)}
K = '{"parameters": {"k_v": [0.1]}, '
GA = "mjx-bird ga --resume {} --no-progress"
R = "mjx-bird render --record {}/record.npz --no-video --out {}r"
WEAK = [
    Case("W1", "GA settings.json a list", GA.format("G1"), prep=ga_folder("G1", "[1, 2]"),
         check=refused(2, "G1/settings.json", "JSON object")),
    Case("W2", "GA settings.json nested 1e5 deep", GA.format("G2"), prep=ga_folder("G2", DEEP),
         check=refused(2, "G2/settings.json", "nested 100000 deep")),
    Case("W3", 'GA settings "population": "four"', GA.format("G3"),
         prep=lambda w: ga_folder("G3", ga_settings(population="four"))(w),
         check=refused(2, "settings.json", "population must be an integer")),
    Case("W4", "a checkpoint fingerprint [1, 2]", GA.format("G4"),
         prep=ga_folder("G4", checkpoint=CKPT), check=refused(2, "checkpoint.npz", "fingerprint")),
    Case("W5", "ga --start with a 2-D qpos",
         "mjx-bird ga --start s2d.npz --wingbeats 1 --no-progress --out G5", prep=start_2d,
         check=refused(2, "--start s2d.npz", "qpos")),
    Case("W6", "1e5-deep JSON to --spec", "mjx-bird sweep --spec deep.json --out D6",
         files={"deep.json": DEEP}, check=refused(2, "deep.json", "nested 100000 deep")),
    Case("W6b", "1e5-deep JSON to --plan",
         "mjx-bird land --target 300 0 0 --plan deep.json --out D6", files={"deep.json": DEEP},
         check=refused(2, "deep.json", "nested 100000 deep")),
    Case("W6c", "1e5-deep JSON to --air", "mjx-bird fly --seconds 0.05 --air deep.json --out D6",
         files={"deep.json": DEEP}, check=refused(2, "deep.json", "nested 100000 deep")),
    Case("W7", 'a sweep\'s "samples": Infinity', "mjx-bird sweep --spec s7.json --out D7s",
         files={"s7.json": K + '"sample": "random", "samples": Infinity}'},
         check=refused(2, "s7.json", "samples", "finite")),
    Case("W8", 'a sweep\'s "chunk_size": 1e400', "mjx-bird sweep --spec s8.json --out D8",
         files={"s8.json": K + '"chunk_size": 1e400}'},
         check=refused(2, "s8.json", "chunk_size", "finite")),
    Case("W9", "a sweep value NaN", "mjx-bird sweep --spec s9.json --out D9",
         files={"s9.json": '{"parameters": {"k_v": [NaN]}}'},
         check=refused(2, "s9.json", "parameters.k_v[0]", "finite")),
    Case("W10", "render: a record missing theta", R.format("R10", "R10"),
         prep=broken_record("R10", "no_theta"), check=refused(2, "R10", "theta")),
    Case("W11", "render: xfrc_applied of the wrong rank", R.format("R11", "R11"),
         prep=broken_record("R11", "xfrc_rank"), check=refused(2, "R11", "xfrc_applied")),
    Case("W12", "render: a .npy named record.npz", R.format("R12", "R12"),
         prep=broken_record("R12", "npy"), check=refused(2, "R12", ".npy")),
    Case("W13", "--out ''", "mjx-bird fly --seconds 0.05 --out ''",
         check=refused(2, "--out must name a folder")),
    Case("W14", "--out a loop of symbolic links", "mjx-bird fly --seconds 0.05 --out loop",
         prep=symlink_loop, check=refused(4, "loop", "a loop of symbolic links")),
    Case("W15", "render: a bad model.xml", R.format("R15", "R15"),
         prep=broken_record("R15", "bad_xml"), check=refused(2, "R15/model.xml")),
    Case("W16", "ga --waypoints with NaN",
         "mjx-bird ga --waypoints wnan.csv --wingbeats 1 --no-progress --out G16",
         files={"wnan.csv": "x,y,z\n100,0,10\nnan,0,10\n"},
         check=refused(2, "wnan.csv", "row 3", within_s=30)),
    Case("W17", "track --path Straight_Climb", "mjx-bird track --path Straight_Climb --out D17",
         check=refused(2, "straight_climb, turn_right")),
    Case("W18", "ga --out FILE", "mjx-bird ga --out FILE --wingbeats 1", prep=a_file,
         check=refused(4, "FILE", "not a folder")),
    Case("W18b", "fly --out FILE (the same code)", "mjx-bird fly --seconds 0.05 --out FILE",
         prep=a_file, check=refused(4, "FILE", "not a folder")),
    Case("W19", "--out /proc/self", "mjx-bird fly --seconds 0.05 --out /proc/self",
         check=refused(4, "/proc/self", "not writable")),
    Case("W20", "land --plan DIR", "mjx-bird land --target 300 0 0 --plan DIR --out D20",
         prep=a_dir, check=refused(2, "DIR", "is a folder")),
    Case("W20b", "sweep --spec DIR (the same code)", "mjx-bird sweep --spec DIR --out D20",
         prep=a_dir, check=refused(2, "DIR", "is a folder")),
    Case("W21", "fly | head -c 10", "mjx-bird fly --seconds 0.05 --out F21 | head -c 10",
         check=check_head),
    Case("W22", "a path CSV naming a column twice", "mjx-bird track --path dup.csv --out D22",
         files={"dup.csv": "x,y,z,z\n100,0,10,1\n110,0,10,1\n"},
         check=refused(2, "dup.csv", "names column 'z' twice")),
    Case("W23", "1_00 in a path CSV", "mjx-bird track --path us.csv --out D23",
         files={"us.csv": "x,y,z\n1_00,0,10\n110,0,10\n"},
         check=refused(2, "us.csv", "row 1 column x = '1_00' is not a number")),
    Case("W24", '"steady": [true, 0, 0] in --air',
         "mjx-bird fly --seconds 0.05 --air t.json --out D24",
         files={"t.json": '{"steady": [true, 0, 0]}'},
         check=refused(2, "t.json", "steady[0] is true, not a number")),
    Case("W25", "a gain of 1e308 in a sweep", "mjx-bird sweep --spec s25.json --out D25",
         files={"s25.json": '{"parameters": {"k_v": [1e308]}}'},
         check=refused(2, "s25.json", "parameters.k_v[0]", "float32")),
    Case("W26", "MJX_BIRD_CACHE a file",
         "MJX_BIRD_CACHE=FILE mjx-bird fly --seconds 0.05 --quiet --out F26", prep=a_file,
         check=check_cache_file),
    Case("W27", "a GA interrupted before its first checkpoint...",
         "mjx-bird ga --wingbeats 1 --population 4 --generations 1 --no-progress --out G27",
         signals=(("file", "G27/settings.json"), (0.0,)), check=interrupted("G27", ())),
    Case("W27b", "... and the same command again: not blocked by its leftover",
         "mjx-bird ga --wingbeats 1 --population 4 --generations 1 --no-progress --out G27",
         signals=(("after", 25.0), (0.0,)), check=interrupted("G27", ("settings.json",))),
    Case("W28", "a 1e6-case x 600 s sweep", "mjx-bird sweep --spec s28.json --out D28",
         files={"s28.json": '{"parameters": {"k_v": {"low": 0.1, "high": 0.2}}, "sample": '
                '"random", "samples": 1000000, "seconds": 600}'},
         check=refused(2, "--force", within_s=30)),
    Case("W29", "bench --cosine-seconds nan", "mjx-bird bench --cosine-seconds nan --out D29",
         check=refused(2, "--cosine-seconds", within_s=30)),
    Case("W30", "a bad XLA_FLAGS", "XLA_FLAGS=--xla_bogus_flag=1 mjx-bird info",
         check=refused(2, "XLA_FLAGS", "--xla_bogus_flag=1", within_s=30)),
    Case("W31", "tests/test_wind.py with FutureWarning an error",
         'cd "$ROOT" && "$PYTHON" -m pytest -q -n 0 -p no:cacheprovider -W error::FutureWarning '
         "tests/test_wind.py", shown="python -m pytest -q -W error::FutureWarning "
         "tests/test_wind.py", check=check_tests),
]  # fmt: skip
