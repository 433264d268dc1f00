"""The command line: every subcommand has --help, bad input fails with one clear line."""

import json
import os

import pytest

from mjx_bird import cli

SUBCOMMANDS = ("info", "fly", "track", "ga", "render", "bench", "optimize")


@pytest.mark.parametrize("cmd", SUBCOMMANDS)
def test_help_exits_zero(cmd, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([cmd, "--help"])
    assert e.value.code == 0
    assert "usage" in capsys.readouterr().out


def test_every_subcommand_is_registered():
    parser = cli.build_parser()
    names = set(parser._subparsers._group_actions[0].choices)
    assert set(SUBCOMMANDS) <= names


@pytest.mark.parametrize(
    "argv, match",
    [
        (["fly", "--seconds", "-1"], "--seconds must be"),
        (["fly", "--frequency", "nan"], "--frequency must be"),
        (["info", "--morphology", "pigeon"], "invalid choice"),
        (["track", "--path", "no_such_path"], "no_such_path"),
    ],
)
def test_bad_arguments_fail_with_a_message(argv, match, capsys):
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse errors
        rc = e.code
    assert rc != 0
    err = capsys.readouterr().err
    assert match in err
    assert len([line for line in err.strip().splitlines() if "error" in line]) == 1


def test_bad_path_file_names_the_row(tmp_path, capsys):
    f = tmp_path / "bad.csv"
    f.write_text("x,y,z\n0,0,10\n10,0,nan\n")
    assert cli.main(["track", "--path", str(f), "--out", str(tmp_path / "o")]) == 2
    assert "row 2 column z" in capsys.readouterr().err


def test_info_json(capsys):
    assert cli.main(["info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert 1.6 <= d["pennycuick_frequency_hz"] <= 1.8
    assert [j["name"] for j in d["joints"]][:3] == ["r_arm_dihedral", "r_arm_sweep", "r_arm_twist"]


def test_fly_writes_its_outputs(tmp_path):
    out = str(tmp_path / "fly")
    assert cli.main(["fly", "--seconds", "2", "--out", out, "--quiet"]) == 0
    for f in ("trajectory.csv", "summary.json", "model.xml", "record.npz"):
        assert os.path.getsize(os.path.join(out, f)) > 0
    s = json.load(open(os.path.join(out, "summary.json")))
    assert s["settings"]["seconds"] == 2.0 and "versions" in s and "jax" in s["versions"]
