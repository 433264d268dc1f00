"""The command line: every subcommand has --help, bad input fails with one clear line."""

import dataclasses
import json
import os

import pytest

from mjx_bird import cli

SUBCOMMANDS = ("info", "fly", "track", "ga", "render", "bench", "optimize", "sweep", "learn")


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
        (["fly", "--frequency", "3"], "--frequency must be in [1.18, 2.00] Hz"),
        (["fly", "--gait", "hover"], "invalid choice"),
        (["fly", "--speed", "-2"], "--speed must be"),
        (["fly", "--gait", "vortex_ring", "--eq5", "printed"], "--eq5 range only"),
        (["info", "--morphology", "pigeon"], "invalid choice"),
        (["track", "--path", "no_such_path"], "no_such_path"),
        (["track", "--path", "combined", "--rough-air", "sometimes"], "invalid choice"),
        (
            ["track", "--path", "combined", "--rough-air", "on", "--morphology", "herring_gull"],
            "--rough-air on: herring_gull has no rough-air setting",
        ),
        (["track", "--path", "combined", "--horizon", "3"], "--horizon: only with --guidance"),
        (
            ["track", "--path", "combined", "--guidance", "predictive", "--horizon", "7"],
            "--horizon must be in (0, 6]",
        ),
        (["track", "--path", "combined", "--horizon", "2.5"], "--horizon must be an integer"),
        (
            ["track", "--path", "combined", "--horizon", "3", "--generations", "4"],
            "--horizon and --generations: only with --guidance",
        ),
        (
            ["track", "--path", "combined", "--guidance", "predictive", "--generations", "0"],
            "--generations must be in (0, 16]",
        ),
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
    assert s["files"] == sorted(os.listdir(out))
    # the same command again into the same folder is fine; a different one is refused
    assert cli.main(["fly", "--seconds", "2", "--out", out, "--quiet"]) == 0
    assert cli.main(["track", "--path", "straight_climb", "--out", out, "--quiet"]) == 2


@pytest.mark.parametrize(
    "error, code",
    [
        (ValueError("bad"), 2),
        (FileNotFoundError("no such record"), 2),
        (PermissionError("read-only folder"), 4),
        (KeyboardInterrupt(), 130),
        (RuntimeError("boom"), 1),
    ],
)
def test_every_failure_is_one_line_and_one_exit_code(error, code, monkeypatch, capsys):
    from mjx_bird.cli import info

    def fail(args):
        raise error

    monkeypatch.setattr(info, "run", fail)
    assert cli.main(["info"]) == code
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("mjx-bird info: error: ")


def test_a_diverged_simulation_exits_3(monkeypatch, capsys):
    from mjx_bird.cli import fly
    from mjx_bird.physics import sim

    def fail(args):
        raise sim.SimulationDiverged("t = 1.0 s: |qvel| > 500")

    monkeypatch.setattr(fly, "run", fail)
    assert cli.main(["fly"]) == 3
    assert capsys.readouterr().err.startswith("mjx-bird fly: error: t = 1.0 s")


def test_help_documents_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        cli.main(["fly", "--help"])
    out = capsys.readouterr().out
    for code, what in cli.EXIT_CODES:
        assert f"{code:>3}  {what}" in out


def test_optimize_flags_take_their_defaults_from_the_configs():
    from mjx_bird.grad.baselines import CMAConfig
    from mjx_bird.grad.guidance_tuning import TuneConfig
    from mjx_bird.grad.loss import Problem
    from mjx_bird.grad.optimize import OptimizeConfig

    args = cli.build_parser().parse_args(["optimize"])
    opt, problem, cma, tune = OptimizeConfig(), Problem(), CMAConfig(), TuneConfig()
    assert (args.steps, args.optimizer, args.lr, args.clip_norm, args.remat) == (
        opt.steps,
        opt.optimizer,
        opt.learning_rate,
        opt.clip_norm,
        opt.remat,
    )
    assert (args.segment_degrees, args.init_std, args.seed) == (
        opt.segment_degrees,
        opt.init_std,
        opt.seed,
    )
    assert (args.wingbeats, args.start_speed, args.delta) == (
        problem.wingbeats,
        problem.start_speed,
        problem.delta,
    )
    assert (args.cma_population, args.cma_generations) == (cma.population_size, cma.generations)
    assert (args.tune_steps, args.tune_seconds, args.tune_lr) == (
        tune.steps,
        tune.seconds,
        tune.learning_rate,
    )
    assert tuple(args.tune_gains.split(",")) == tune.gains
    # --checkpoint is the other spelling of --remat
    assert cli.build_parser().parse_args(["optimize", "--checkpoint", "none"]).remat == "none"


def test_readme_documents_the_exit_codes():
    text = open(os.path.join(os.path.dirname(__file__), "..", "README.md")).read()
    for code, what in cli.EXIT_CODES:
        assert f"| {code} | {what} |" in text


def test_info_says_which_presets_fly(capsys):
    from mjx_bird.presets import FLIGHT

    assert cli.main(["info", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert {k: v["flies"] for k, v in d["presets"].items()} == {
        k: v.flies for k, v in FLIGHT.items()
    }
    assert d["presets"]["herring_gull"]["flies"] is True


def test_info_of_a_preset_gives_its_own_flapping_frequency(capsys):
    assert cli.main(["info", "--morphology", "herring_gull", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["flap_frequency_hz"] == d["presets"]["herring_gull"]["flap_frequency_hz"] == 3.33
    assert 3.1 <= d["pennycuick_frequency_hz"] <= 3.5
    # --frequency commands the wingbeat; the physics step stays the preset's (1 / (360 x 3.33) s)
    assert cli.main(["info", "--morphology", "herring_gull", "--frequency", "3", "--json"]) == 0
    d2 = json.loads(capsys.readouterr().out)
    assert d2["wingbeat_frequency_hz"] == 3.0 and d2["flap_frequency_hz"] == 3.33
    assert d2["timestep_s"] == d["timestep_s"] == pytest.approx(1.0 / (360 * 3.33))
    # [0.7 f_P, f_servo / 4]: f_P of Eq. (1) on the compiled model, the preset's 14 Hz servo
    lo, hi = d2["frequency_range_hz"]
    assert lo == pytest.approx(0.7 * d2["pennycuick_frequency_hz"]) and hi == 14.0 / 4


def test_the_persistent_compilation_cache_is_filled_once_and_repeats_the_run(tmp_path):
    """The first run writes its compiled programs to --cache-dir; a second run with the same
    shapes loads them (writes nothing new) and flies exactly the same flight."""
    import subprocess
    import sys

    import numpy as np

    cache = tmp_path / "cache"
    env = {**os.environ, "MJX_BIRD_CACHE": "off"}  # the flag alone turns it on

    def fly(out):
        argv = [sys.executable, "-m", "mjx_bird.cli", "--cache-dir", str(cache), "fly"]
        argv += ["--seconds", "0.2", "--out", str(tmp_path / out), "--quiet"]
        subprocess.run(argv, check=True, env=env, timeout=600, capture_output=True)
        return sorted(os.listdir(cache))

    first = fly("a")
    assert len(first) > 0
    assert fly("b") == first
    a, b = (np.load(tmp_path / o / "record.npz") for o in ("a", "b"))
    assert sorted(a.files) == sorted(b.files)
    for k in a.files:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.fixture
def track_calls(monkeypatch):
    """``tracking.track`` replaced by a stand-in that records its keyword arguments, one dict a
    call, and stops before anything flies (ValueError: the command's exit code 2)."""
    from mjx_bird.runs import tracking

    calls = []

    def fake_track(*args, **kw):
        calls.append(kw)
        raise ValueError("stopped before flying")

    monkeypatch.setattr(tracking, "track", fake_track)
    return calls


@pytest.mark.parametrize(
    "extra, frequency, rough",
    [
        ([], None, False),
        (["--turbulence", "light"], 2.0, True),
        (["--turbulence", "light", "--frequency", "1.8"], 1.8, True),
        (["--turbulence", "light", "--rough-air", "off"], None, False),
        (["--gust", "2,25,5", "--rough-air", "auto"], None, False),
        (["--rough-air", "on"], 2.0, True),
    ],
)
def test_track_flies_the_rough_air_setting_in_turbulence(
    extra, frequency, rough, tmp_path, track_calls
):
    """``mjx-bird track`` hands ``tracking.track`` the preset's rough-air setting
    (``presets.RoughAir``) in turbulence (or when asked), the calm-air one otherwise."""
    from mjx_bird import presets
    from mjx_bird.cosine.guidance import GuidanceGains

    argv = ["track", "--path", "straight_climb", "--out", str(tmp_path / "t"), "--quiet"]
    assert cli.main(argv + extra) == 2
    (seen,) = track_calls
    setting = presets.flight("seagull_vehicle").rough_air
    assert seen["frequency"] == frequency
    calm = presets.flight("seagull_vehicle").gains
    want = (
        presets.changed_fields(setting.gains, calm) if rough else {"k_psi": GuidanceGains().k_psi}
    )
    assert not rough or set(want) == {"theta_trim", "k_psi"}
    for k, v in want.items():
        assert getattr(seen["gains"], k) == pytest.approx(v)
    if rough:
        assert seen["fgains"].lookahead == setting.follower.lookahead == 22.0
    else:
        assert seen["fgains"] is None


def test_track_flies_the_predictive_guidance_at_the_rough_air_setting_in_turbulence(
    tmp_path, track_calls
):
    """In turbulence the predictive guidance flies the rough-air setting too, with its planner's
    fields (``presets.RoughAir.planner``) under any planner flag given; in calm air not."""
    from mjx_bird import presets
    from mjx_bird.cosine import planner

    base = ["track", "--path", "straight_climb", "--guidance", "predictive", "--quiet"]
    runs = (["--turbulence", "light"], ["--turbulence", "light", "--horizon", "2"], [])
    for i, extra in enumerate(runs):
        assert cli.main(base + extra + ["--out", str(tmp_path / f"o{i}")]) == 2
    seen = [(kw["frequency"], kw["planner_config"]) for kw in track_calls]
    setting = presets.flight("seagull_vehicle").rough_air
    rough = setting.planner
    assert rough.v_min != planner.PlannerConfig().v_min
    assert seen[0] == (setting.frequency_hz, rough)
    # a flag given wins over the setting
    assert seen[1] == (setting.frequency_hz, dataclasses.replace(rough, horizon_beats=2))
    assert seen[2] == (None, None)


@pytest.mark.parametrize(
    "extra, guidance",
    [
        (["--turbulence", "light"], "predictive"),
        (["--turbulence", "light", "--eq5", "printed"], "cascade"),  # the planner's Eq. 5 is range
        (["--gust", "2,25,5"], "cascade"),
        ([], "cascade"),
        (["--turbulence", "light", "--guidance", "cascade"], "cascade"),
    ],
)
def test_track_chooses_its_guidance_by_the_air(extra, guidance, tmp_path, track_calls):
    """``--guidance auto`` (the default) flies the predictive guidance in turbulence, where it
    flew every light-turbulence case of the paper's paths, and the cascade elsewhere."""
    argv = ["track", "--path", "straight_climb", "--quiet", "--out", str(tmp_path / "o")]
    assert cli.main(argv + extra) == 2
    assert [kw["guidance"] for kw in track_calls] == [guidance]


def test_track_horizon_reaches_the_planner(tmp_path, track_calls):
    """--horizon N flies the predictive guidance with futures of N wingbeats, --generations G
    with G CMA-ES generations a wingbeat (the planner's other settings its defaults); without
    them the planner's own defaults."""
    from mjx_bird.cosine import planner

    base = ["track", "--path", "straight_climb", "--guidance", "predictive", "--quiet"]
    for extra in (["--horizon", "3"], ["--horizon", "3", "--generations", "4"], []):
        assert cli.main(base + extra + ["--out", str(tmp_path / f"o{len(extra)}")]) == 2
    seen = [(kw["guidance"], kw["planner_config"]) for kw in track_calls]
    assert seen[0] == ("predictive", planner.PlannerConfig(horizon_beats=3))
    assert seen[1] == ("predictive", planner.PlannerConfig(horizon_beats=3, generations=4))
    assert seen[2] == ("predictive", None)


# ----------------------------------------------------------------------------------------------
# --aero on the commands that fly besides fly, track and info: land, ga, optimize, sweep
# ----------------------------------------------------------------------------------------------


class _Stop(ValueError):
    """Raised by a stand-in once it has seen the built model: the command exits 2, unflown."""


def _sweep_spec(tmp_path) -> str:
    p = tmp_path / "spec.json"
    p.write_text(json.dumps({"seconds": 0.05, "parameters": {"k_v": [0.1]}}))
    return str(p)


def _land_stops(monkeypatch, seen):
    from mjx_bird.runs import landing

    def stop(bird, plan, *a, **kw):
        seen.update(bird=bird, plan=plan)
        raise _Stop("stopped before flying")

    monkeypatch.setattr(landing, "fly_landing", stop)
    return ["land", "--target", "300", "0", "0", "--quiet"]


def _ga_stops(monkeypatch, seen):
    from mjx_bird.runs import ga_runs

    def stop(bird, *a, **kw):
        seen.update(bird=bird)
        raise _Stop("stopped before flying")

    monkeypatch.setattr(ga_runs, "cosine_cost", stop)  # after settings.json is written
    return ["ga", "--no-progress"]


def _optimize_stops(monkeypatch, seen):
    from mjx_bird.cli import optimize

    def stop(self):
        seen.update(bird=self.bird)
        self.save()  # summary.json, as after a stage
        raise _Stop("stopped before flying")

    monkeypatch.setattr(optimize._Run, "wingbeat", stop)
    return ["optimize"]


def _sweep_stops(monkeypatch, seen):
    from mjx_bird.studies import sweep

    def stop(bird, *a, **kw):
        seen.update(bird=bird)
        raise _Stop("stopped before flying")

    monkeypatch.setattr(sweep, "run_chunk", stop)  # after sweep.json is written
    return ["sweep", "--quiet"]


def _recorded_aero(cmd, out, seen) -> str:
    """The model the command's record of its run names: land's summary settings (as
    ``landing.land`` writes them), ga's settings.json, optimize's summary.json, sweep's
    manifest sweep.json."""
    if cmd == "land":
        from mjx_bird.runs import landing

        bird = seen["bird"]
        args = (bird, (300.0, 0.0, 0.0), False, 10.0, seen["plan"], None, None, False, True)
        return landing._settings(*args)["aero"]
    name = {"ga": "settings.json", "optimize": "summary.json", "sweep": "sweep.json"}[cmd]
    d = json.loads((out / name).read_text())
    return {"ga": d, "optimize": d.get("settings"), "sweep": d.get("spec")}[cmd]["aero"]


# ga on the unsteady model flies its start (the cosine flight to the start time) before it
# stops: a compile of 30-40 s, left to the full suite.
_AERO_CASES = [
    pytest.param(cmd, aero, marks=pytest.mark.slow)
    if (cmd, aero) == ("ga", "unsteady")
    else (cmd, aero)
    for cmd in ("land", "ga", "optimize", "sweep")
    for aero in (None, "paper", "unsteady")
]


@pytest.mark.parametrize("cmd, aero", _AERO_CASES)
def test_aero_reaches_the_model_each_command_builds_and_its_record(
    cmd, aero, tmp_path, monkeypatch, capsys
):
    """The command's own run builds its model on --aero (default paper) and records it."""
    seen = {}
    argv = globals()[f"_{cmd}_stops"](monkeypatch, seen)
    out = tmp_path / "out"
    argv += ["--out", str(out)] + (["--spec", _sweep_spec(tmp_path)] if cmd == "sweep" else [])
    argv += [] if aero is None else ["--aero", aero]
    assert cli.main(argv) == 2
    assert "stopped before flying" in capsys.readouterr().err
    want = aero or "paper"
    assert seen["bird"].physics.aero == want
    assert _recorded_aero(cmd, out, seen) == want


@pytest.mark.parametrize(
    "argv",
    [
        ["land", "--target", "300", "0", "0"],
        ["ga"],
        ["optimize"],
        ["sweep", "--spec", "spec.json", "--out", "x"],
    ],
)
def test_a_bad_aero_is_argparse_s_one_line_exit_2(argv, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main([*argv, "--aero", "bogus"])
    assert e.value.code == 2
    err = [line for line in capsys.readouterr().err.strip().splitlines() if "error" in line]
    assert len(err) == 1 and "argument --aero: invalid choice: 'bogus'" in err[0], err


def _record(tmp_path, compiled, name, **arrays) -> str:
    from records import fake_record

    return fake_record(tmp_path / name, compiled.mj, compiled.bird.xml, **arrays) + "/record.npz"


def _ga_settings(argv):
    from mjx_bird.cli import ga

    return ga.resolve_settings(cli.build_parser().parse_args(["ga", *argv]))[0]


def test_ga_traces_a_reference_on_the_model_that_flew_it(tmp_path, compiled, capsys):
    """--reference without --aero takes the record's own model (a record of the unsteady model
    holds its aero_state); an --aero naming another is refused in one line naming both."""
    import numpy as np

    unsteady = _record(tmp_path, compiled, "u", aero_state=np.zeros((5, 4, 3)))
    paper = _record(tmp_path, compiled, "p")
    out = ["--out", str(tmp_path / "run")]
    assert _ga_settings(["--reference", unsteady, *out])["aero"] == "unsteady"
    assert _ga_settings(["--reference", unsteady, "--aero", "unsteady", *out])["aero"] == "unsteady"
    assert _ga_settings(["--reference", paper, *out])["aero"] == "paper"
    for rec, given, flown in ((unsteady, "paper", "unsteady"), (paper, "unsteady", "paper")):
        rc = cli.main(["ga", "--no-progress", "--reference", rec, "--aero", given, *out])
        assert rc == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("mjx-bird ga: error: --aero " + given), err
        assert f"was flown on the {flown} model" in err[0]
    (tmp_path / "p" / "summary.json").write_text(json.dumps({"settings": {"aero": "unsteady"}}))
    assert cli.main(["ga", "--no-progress", "--reference", paper, *out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "flown on the unsteady model but holds no aero_state" in err[0]
    assert not (tmp_path / "run").exists()


def test_a_reference_starts_from_its_recorded_unsteady_state(tmp_path, compiled):
    """``ga.reference.from_record``: a record of the unsteady model starts the search from the
    model's recorded state; a record of the other model is refused."""
    import numpy as np

    from mjx_bird.ga import reference
    from mjx_bird.io import record
    from mjx_bird.physics import mjcf, model, sim
    from mjx_bird.physics.aero import vehicle

    ubird = model.build(physics=mjcf.Physics(aero="unsteady")).bird
    packed = np.asarray(vehicle.pack(sim.init(ubird).aero))
    states = packed[None] + 0.01 * np.arange(5.0)[:, None, None]
    rec, mj = record.load_record(_record(tmp_path, compiled, "u", aero_state=states))
    ref = reference.from_record(ubird, rec, mj, 0.02, 1)
    assert ref.start_step == 2
    np.testing.assert_allclose(np.asarray(vehicle.pack(ref.start.aero)), states[2], rtol=1e-6)
    with pytest.raises(ValueError, match="flown on the unsteady aerodynamic model"):
        reference.from_record(compiled.bird, rec, mj, 0.0, 1)
    plain, mj = record.load_record(_record(tmp_path, compiled, "p"))
    with pytest.raises(ValueError, match="flown on the paper aerodynamic model"):
        reference.from_record(ubird, plain, mj, 0.0, 1)


@pytest.mark.parametrize("aero", ["paper", "unsteady"])
def test_ga_flies_the_physics_fly_and_track_fly_on_each_model(aero):
    """The GA's vehicle on each model has the step (the preset's wingbeat frequency on that
    model) that ``fly`` and ``track`` record with, so either's record is traced on its own step
    (on the unsteady model 2 Hz, not the paper's 1.5 Hz)."""
    from mjx_bird import presets
    from mjx_bird.cli import common, ga_settings

    args = cli.build_parser().parse_args(["fly", "--aero", aero])
    flown = common.physics(args)
    traced = ga_settings.physics({"aero": aero})
    assert traced == flown and traced.aero == aero
    assert traced.flap_frequency_hz == presets.flight("seagull_vehicle", aero).flap_frequency_hz
    assert traced.timestep == flown.timestep


def test_ga_resume_keeps_the_run_s_model(tmp_path, capsys):
    """A resumed run keeps its settings' model: another --aero is refused in one line; a run
    whose settings predate the setting resumes on the paper's model."""
    from mjx_bird.io import writers

    run = tmp_path / "run"
    settings = _ga_settings(["--out", str(run), "--aero", "unsteady"])
    run.mkdir()
    writers.write_json(str(run / "settings.json"), settings)
    assert _ga_settings(["--resume", str(run)])["aero"] == "unsteady"
    assert cli.main(["ga", "--no-progress", "--resume", str(run), "--aero", "paper"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--aero paper differs from the resumed run's unsteady" in err[0]
    old = {k: v for k, v in settings.items() if k != "aero"}
    writers.write_json(str(run / "settings.json"), old)
    assert _ga_settings(["--resume", str(run)])["aero"] == "paper"


def test_a_sweep_spec_names_its_model_and_keeps_its_fingerprint(tmp_path, capsys):
    """The spec's "aero" (default paper) or --aero sets the cases' model; the two disagreeing
    are refused; a paper sweep's fingerprint is the one it had before the model was a key."""
    import hashlib

    from mjx_bird import __version__
    from mjx_bird.studies import sweep

    path = _sweep_spec(tmp_path)
    paper, unsteady = sweep.load_spec(path), sweep.load_spec(path, "unsteady")
    assert (paper.aero, unsteady.aero) == ("paper", "unsteady")
    table = sweep.cases(paper)
    assert sweep.fingerprint(paper, table) != sweep.fingerprint(unsteady, table)
    old = {k: v for k, v in paper.as_json().items() if k != "aero"}
    h = hashlib.sha256(json.dumps([old, table, __version__], sort_keys=True).encode())
    h.update(sweep.load_path(paper, "straight_climb")[1].astype("float64").tobytes())
    assert sweep.fingerprint(paper, table) == h.hexdigest()
    named = tmp_path / "named.json"
    named.write_text(json.dumps({**json.loads(open(path).read()), "aero": "unsteady"}))
    assert sweep.load_spec(str(named)).aero == "unsteady"
    argv = ["sweep", "--spec", str(named), "--out", str(tmp_path / "o"), "--aero", "paper"]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "the spec's aero is 'unsteady', --aero paper" in err[0], err
    assert not (tmp_path / "o").exists()
