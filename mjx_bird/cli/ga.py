"""``mjx-bird ga``: the GA of Algorithm 5.1 against the cosine generator (Sec. 5.3).

The desired positions are, in order of preference: ``--reference DIR/record.npz --start-time T``
(a recorded cosine flight of ``mjx-bird fly`` or ``track``, the paper's Fig. 18 reference: the GA
starts from the recorded state at the first degree boundary at or after T, ``--align wingbeat``
at the first wingbeat start, and wants the recorded mass centre after every degree);
``--waypoints FILE`` (one position per degree); otherwise the open-loop cosine generator
(``--delta``) flown from the start state. The search is the receding-horizon GA by default
(``ga.SearchConfig``); ``--literal`` runs Algorithm 5.1 as printed. The files written are listed
in ``mjx_bird.runs.ga_runs``; ``--resume DIR`` continues a killed run and ends as the uninterrupted run
would. A folder holding another GA run is refused unless ``--resume`` or ``--overwrite``.
"""

from __future__ import annotations

import argparse
import errno
import os

from mjx_bird.cli.common import add_options, number, opt
from mjx_bird.cli.ga_settings import (  # noqa: F401  (the settings are read as ``cli.ga.*`` too)
    DEFAULTS,
    LITERAL,
    MAX_WALL_S,
    check_settings,
    check_types,
    estimate,
    param_overrides,
    physics,
    reference_aero,
    search_config,
    whole_wingbeats,
)
from mjx_bird.ga.algorithm import GENE_LAYOUTS, STEP_ADAPTATIONS
from mjx_bird.ga.config import ALIASES, PLANS, SearchConfig
from mjx_bird.ga.evaluate import SCORES
from mjx_bird.ga.polish import POLISH_MODES
from mjx_bird.ga.reference import ALIGNMENTS
from mjx_bird.io import writers
from mjx_bird.physics.mjcf import AERO_MODELS


def _wingbeats(text: str):
    """--wingbeats: an integer, or ``all``."""
    return "all" if text == "all" else number(int, "--wingbeats")(text)


#: The options of ``mjx-bird ga``, in --help order (``common.add_options``); a setting left out is
#: None, so --resume can tell it from one given (``DEFAULTS``: what it then is).
OPTIONS = (
    opt(
        "--wingbeats",
        type=_wingbeats,
        help="wingbeats to search, 360 degrees each, or all: every whole wingbeat of "
        "--reference after --start-time (default 1)",
    ),
    opt(
        "--population",
        type=number(int, "--population"),
        help=f"individuals P per generation, >= 2 (default {DEFAULTS['population']})",
    ),
    opt(
        "--generations",
        type=number(int, "--generations"),
        help=f"generations G per degree, >= 1 (default {DEFAULTS['generations']}; paper 1000)",
    ),
    opt("--seed", type=number(int, "--seed"), help="random seed, in [0, 2**31) (default 0)"),
    opt(
        "--optimizer",
        help=f"paper_ga (default), {', '.join(ALIASES)}, or any evosax algorithm by name "
        "(e.g. CMA_ES, SAMR_GA, xNES; see evosax.algorithms.algorithms)",
    ),
    opt("--out", help="output folder (default runs/ga, or the --resume folder)"),
    opt("--resume", metavar="DIR", help="continue the run whose checkpoint is in DIR"),
    opt("--overwrite", action="store_true", help="replace another GA run's files in --out"),
    opt(
        "--elitism",
        type=number(int, "--elitism"),
        help=f"paper_ga: best individuals kept unchanged (default {DEFAULTS['elitism']}; 0 = paper)",
    ),
    opt(
        "--horizon",
        type=number(int, "--horizon"),
        help=f"degrees each individual is flown and scored over, in [1, 360] "
        f"(default {DEFAULTS['horizon']}; 1 = Algorithm 5.1)",
    ),
    opt(
        "--score",
        choices=SCORES,
        help=f"horizon error summed or at its end (default {DEFAULTS['score']})",
    ),
    opt(
        "--step",
        choices=STEP_ADAPTATIONS,
        help=f"paper_ga mutation step: the paper's fixed one or self-adaptive (default {DEFAULTS['step']})",
    ),
    opt(
        "--genes",
        choices=GENE_LAYOUTS,
        help="mirrored: the paper's 18 genes; asymmetric: 30, each wing its own (turns) "
        f"(default {DEFAULTS['genes']})",
    ),
    opt(
        "--reevaluate",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="re-score the carried population at the start of every degree (default on)",
    ),
    opt(
        "--wingbeat-horizon",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="score the horizon only to the end of the current wingbeat, at least "
        f"{SearchConfig().min_horizon_degrees} degrees (default off)",
    ),
    opt(
        "--plan",
        choices=PLANS,
        help="gene sets per individual: one held over the whole horizon, or two, this "
        "wingbeat's and the next one's, for horizons that cross a wingbeat boundary "
        f"(default {DEFAULTS['plan']}; population-based optimizers)",
    ),
    opt(
        "--terminal",
        type=number(float, "--terminal"),
        help="weight of the velocity the horizon ends with (the last degree's displacement "
        "against the desired one's, times the horizon) in the fitness, in [0, 100] "
        f"(default {DEFAULTS['terminal']}; 0: positions only)",
    ),
    opt(
        "--polish",
        type=number(int, "--polish"),
        help="gradient steps (Adam, through the horizon's rollout) on each degree's best genes "
        "after its generations, in [0, 1000]: a memetic GA; the degree commits the better of "
        f"the polished and unpolished genes (default {DEFAULTS['polish']}: none)",
    ),
    opt(
        "--polish-mode",
        choices=POLISH_MODES,
        help="lamarckian: the polished genes replace the population's worst member; "
        f"baldwinian: they are only scored and committed (default {DEFAULTS['polish_mode']})",
    ),
    opt(
        "--polish-rate",
        type=number(float, "--polish-rate"),
        help=f"rad: the polish's Adam learning rate, in (0, 1] (default {DEFAULTS['polish_rate']})",
    ),
    opt(
        "--wingbeat-generations",
        type=number(int, "--wingbeat-generations"),
        help="generations at the first degree of the run and of every wingbeat, where the "
        f"mutation steps restart (default {DEFAULTS['wingbeat_generations']}; 0: --generations)",
    ),
    opt(
        "--tolerance",
        type=number(float, "--tolerance"),
        help="m: stop a degree's generations once the best RMS error over the horizon is below "
        f"it, in [0, 10) (default {DEFAULTS['tolerance']}; 0: always G)",
    ),
    opt(
        "--min-generations",
        type=number(int, "--min-generations"),
        help="with --tolerance: generations every degree runs before the tolerance may stop it, "
        f"in [0, --generations] (default {DEFAULTS['min_generations']})",
    ),
    opt(
        "--literal",
        action="store_const",
        const=True,
        help="Algorithm 5.1 as printed: --genes mirrored --horizon 1 --score end --step fixed "
        "--no-wingbeat-horizon --wingbeat-generations 0 --tolerance 0 "
        "--elitism 0 --no-reevaluate (its fitness cannot tell genes apart: see the README)",
    ),
    opt(
        "--crossover-rate",
        type=number(float, "--crossover-rate"),
        help="in [0, 1] (paper_ga default 0.8)",
    ),
    opt(
        "--mutation-rate",
        type=number(float, "--mutation-rate"),
        help="paper_ga: per-gene rate in [0, 1] (default 1/18)",
    ),
    opt(
        "--mutation-scale",
        type=number(float, "--mutation-scale"),
        help="paper_ga: (first) step std / gene range, in [0, 1] (default 0.1)",
    ),
    opt(
        "--selection-pressure",
        type=number(float, "--selection-pressure"),
        help="paper_ga: linear ranking s in [1, 2] (default 1.5)",
    ),
    opt(
        "--reference",
        metavar="RECORD",
        help="record.npz of a cosine flight (mjx-bird fly/track): start state and desired positions",
    ),
    opt(
        "--start-time",
        type=number(float, "--start-time"),
        help="s: with --reference, start at the first degree boundary at or after it (default: "
        "the record's start)",
    ),
    opt(
        "--align",
        choices=ALIGNMENTS,
        help="with --reference: start at the first degree boundary (default) or the first "
        "wingbeat start at or after --start-time",
    ),
    opt(
        "--aero",
        choices=AERO_MODELS,
        help="aerodynamic model of every flight of the search: paper (the paper's quasi-steady "
        "flat plates, default) or unsteady (mjx-bird fly --help); with --reference the record's "
        "own model by default, and another is refused (the record is traced on the model that "
        "flew it); --resume keeps the run's",
    ),
    opt(
        "--start-speed",
        type=number(float, "--start-speed"),
        help="start state forward speed, m/s (default 7)",
    ),
    opt("--start", metavar="NPZ", help="start state: npz with qpos, qvel (and theta, rad)"),
    opt(
        "--delta",
        type=number(float, "--delta"),
        help="cosine reference Delta of both wings, in (0, 1] (default 0.3)",
    ),
    opt(
        "--delta-tail",
        type=number(float, "--delta-tail"),
        help="cosine reference Delta of the tail, in [0, 1] (default 0)",
    ),
    opt(
        "--waypoints",
        metavar="FILE",
        help="desired positions (n, 3) m, .csv or .npy, one per degree",
    ),
    opt("--no-progress", action="store_true", help="no progress bar"),
    opt(
        "--force",
        action="store_true",
        help="run a search estimated to take more than a day (MAX_WALL_S)",
    ),
)


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the ``ga`` subcommand's options to ``parser`` (``OPTIONS``; defaults: ``SearchConfig()``)."""
    add_options(parser, OPTIONS)
    return parser


# ---------------------------------------------------------------------------------------------
# Settings
# ---------------------------------------------------------------------------------------------


def _given(args) -> dict:
    return {k: getattr(args, k) for k in DEFAULTS if getattr(args, k, None) is not None}


def _check_out(out: str, overwrite: bool, settings: dict | None = None) -> None:
    """Refuse a folder that holds another GA run (unless ``overwrite``) or that is not a
    folder; ``--resume`` is the way to continue one. A run of the same ``settings`` that failed
    before its first checkpoint (a settings.json alone) is this run's own leftover: not refused."""
    from mjx_bird.io import runfolder
    from mjx_bird.io.runfolder import OutputError
    from mjx_bird.runs.ga_runs import OUTPUTS

    if os.path.lexists(out) and not os.path.isdir(out):
        raise OutputError(errno.ENOTDIR, f"--out {out} exists and is not a folder")
    found = [f for f in OUTPUTS if os.path.exists(os.path.join(out, f))]
    if found and overwrite and runfolder.read_manifest(out)[0] is None:
        runfolder.refuse_replacing_foreign(out, "ga", found)  # not an mjx-bird run's files
    if found == ["settings.json"] and settings is not None and not overwrite:
        from mjx_bird.io import readers

        try:
            same = readers.read_json(os.path.join(out, "settings.json"), "GA settings") == settings
        except (OSError, ValueError):
            same = False
        if same:
            return
    if found and not overwrite:
        command = runfolder.read_manifest(out)[0]
        what = {"ga": "another GA run", None: "files of no mjx-bird run"}.get(
            command, f"a {command} run"
        )
        hint = "continue it with --resume, or " if command == "ga" else ""
        raise ValueError(
            f"--out {out} holds {what} ({', '.join(found[:3])}); {hint}choose another folder "
            "or pass --overwrite to replace it"
        )


def resolve_settings(args) -> tuple[dict, str, str | None]:
    """(settings, out dir, resume dir) from the arguments; with --resume the stored settings,
    which given options must match. ValueError on a bad or conflicting setting."""
    given = _given(args)
    resume = getattr(args, "resume", None)
    if resume and given.get("wingbeats") == "all":
        given.pop("wingbeats")  # the resumed run's own count, resolved when it began
    if resume:
        path = os.path.join(resume, "settings.json")
        if not os.path.exists(path):
            raise ValueError(f"--resume {resume}: no settings.json there (not a ga run folder)")
        from mjx_bird.io import readers

        try:
            settings = readers.read_json(path, "GA settings")
        except OSError as e:
            raise ValueError(
                f"--resume {resume}: settings.json unreadable ({e.strerror})"
            ) from None
        if not isinstance(settings, dict):
            raise ValueError(
                f"{path}: the GA settings must be a JSON object, got {type(settings).__name__}"
            )
        settings.setdefault("aero", "paper")  # a run begun before the setting flew the paper's
        for k in ("plan", "terminal", "polish", "polish_mode", "polish_rate"):
            settings.setdefault(k, DEFAULTS[k])  # one gene set, positions only, no polish
        missing = sorted(set(DEFAULTS) - set(settings))
        if missing:
            raise ValueError(
                f"--resume {resume}: settings.json lacks {', '.join(missing)} (written by "
                "another version of mjx_bird); start the run again in a new folder"
            )
        check_types(settings, path)
        for k, v in given.items():
            if settings.get(k) != v:
                raise ValueError(
                    f"--{k.replace('_', '-')} {v} differs from the resumed run's "
                    f"{settings.get(k)}; leave it out to resume"
                )
        out = getattr(args, "out", None) or resume
        if os.path.abspath(out) != os.path.abspath(resume):
            raise ValueError("--out must be the --resume folder (or left out)")
    else:
        if given.get("literal"):
            clash = sorted(k for k in LITERAL if k in given and given[k] != LITERAL[k])
            if clash:
                raise ValueError(f"--literal sets --{clash[0]} {LITERAL[clash[0]]}; leave it out")
            given = {**LITERAL, **given}
        settings = reference_aero({**DEFAULTS, **given}, given)
        if settings["wingbeats"] == "all":
            settings["wingbeats"] = whole_wingbeats(settings)
        out = getattr(args, "out", None) or os.path.join("runs", "ga")
        _check_out(out, bool(getattr(args, "overwrite", False)), settings)
    check_settings(settings)
    return settings, out, resume


def run(args) -> int:
    """Run the subcommand; bad settings raise ValueError (exit code 2), a diverged search
    ``sim.SimulationDiverged`` (3): ``mjx_bird.cli`` reports them."""
    from mjx_bird.cosine.generator import CosineParams
    from mjx_bird.ga import checkpoint, search
    from mjx_bird.io import runfolder
    from mjx_bird.physics import model
    from mjx_bird.runs import ga_runs

    settings, out, resume = resolve_settings(args)
    if not resume:
        estimate(settings, force=bool(getattr(args, "force", False)))  # before any folder
    runfolder.check_output_folder(out)
    runfolder.FolderLock(out).acquire()  # released as the command ends (runfolder.close_all)
    if not resume:  # checked again now that no other run can write there
        _check_out(out, bool(getattr(args, "overwrite", False)), settings)
    else:
        checkpoint.load_checkpoint(os.path.join(out, "checkpoint.npz"))  # before any compile
    if settings["waypoints"]:
        ga_runs.load_waypoints(settings["waypoints"])  # a bad file fails before the model is built
    bird = model.build(physics=physics(settings)).bird
    config = search_config(settings)
    params = search.optimizer_params(config, bird, **param_overrides(settings))
    problem = ga_runs.build_problem(
        bird,
        settings["wingbeats"],
        reference=settings["reference"],
        start_time=settings["start_time"],
        align=settings["align"],
        waypoints=settings["waypoints"],
        start=settings["start"],
        start_speed=settings["start_speed"],
    )
    if not resume:
        ga_runs.clear_run(out)  # --overwrite: no file of the replaced run stays
        writers.write_json(os.path.join(out, "settings.json"), settings, indent=1)
    cos_params = CosineParams.make(settings["delta"], delta_tail=settings["delta_tail"])
    cosine = ga_runs.cosine_cost(bird, problem, cos_params)
    ckpt = os.path.join(out, "checkpoint.npz")
    done = int(checkpoint.load_checkpoint(ckpt)["degree"]) if resume else 0
    bar, progress = _progress_bar(args, settings, problem, done)
    try:
        res = search.run_search(
            bird,
            problem.start,
            problem.desired,
            config,
            params,
            seed=settings["seed"],
            checkpoint=ckpt,
            resume=bool(resume),
            callback=progress,
            n_degrees=problem.n_degrees,
        )
    finally:
        if bar is not None:
            bar.close()
    title = (
        f"{settings['optimizer']} P={config.population_size} G={config.generations} "
        f"H={config.horizon_degrees} seed={settings['seed']} vs {problem.source}"
    )
    summary = ga_runs.make_summary(settings, config, params, res, cosine, problem, bird)
    ga_runs.write_outputs(out, bird, res, problem, summary, title)
    m = summary["measured"]
    print(
        f"GA {m['ga']['evaluations']:,} evaluations ({m['ga']['simulated_degrees']:,} simulated "
        f"degrees) in {m['ga']['run_s']:.1f} s; cosine {m['cosine']['evaluations']} in "
        f"{m['cosine']['run_s']:.3f} s; ratio {m['ratio']['evaluations']:.3g} (evaluations), "
        f"{m['ratio']['simulated_degrees']:.3g} (degrees), {m['ratio']['wall']:.3g} (wall; paper "
        f"{ga_runs.PAPER_RATIO:.0e}); error to the reference max "
        f"{m['position_error_m']['max']:.3g} m, mean {m['position_error_m']['mean']:.3g} m. "
        f"Wrote {out}/"
    )
    return 0


def _progress_bar(args, settings: dict, problem, done: int):
    """(the tqdm bar over the degrees, or None with --no-progress; the search's callback that
    moves it and shows the rate and the error to the reference)."""
    import numpy as np

    bar = None
    if not args.no_progress:
        from tqdm import tqdm

        bar = tqdm(
            total=problem.n_degrees,
            initial=done,
            unit="deg",
            desc=f"ga {settings['optimizer']}",
            dynamic_ncols=True,
        )

    def progress(d, info):
        if bar is not None:
            bar.update(1)
            err = float(np.linalg.norm(info["result"].com[d] - problem.ref_pos[d]))
            bar.set_postfix_str(
                f"{info['evaluations'] / info['run_s']:,.0f} eval/s, error {err:.3g} m"
            )

    return bar, progress
