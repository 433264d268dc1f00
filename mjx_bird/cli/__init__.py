"""``mjx-bird``: the command line. One module per subcommand (``info``, ``fly``, ``track``,
``ga``, ``optimize``, ``render``, ``bench``, ``sweep``, ``land``, ``tunnel``, ``learn``), each
with ``add_arguments(parser)`` and ``run(args) -> int``; ``common`` holds the shared options and
the flag helpers, ``ga_settings`` the ga subcommand's settings (defaults, checks, the search they
make).

Floor 4: imports every floor below and is imported by nothing of the package. Each subcommand
builds a config, runs and writes results; every failure is reported here, as one line and one
exit code from ``EXIT_CODES``.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys

#: name -> one line of help; the module ``mjx_bird.cli.<name>`` implements it.
SUBCOMMANDS = {
    "info": "print the vehicle: mass, span, area, Eq. (1) frequency, the 15 joints",
    "fly": "free flight from rest at the perch (Figs. 12-14, 18a)",
    "track": "fly a 3D way-point path with the cosine generator (Tables 4-6)",
    "ga": "the GA of Algorithm 5.1 against the cosine generator",
    "render": "contact sheet, video and plots of a recorded flight",
    "bench": "benchmarks: C MuJoCo vs batched MJX, GA projection, gradients",
    "optimize": "gradient-based wingbeat optimisation vs GA and CMA-ES",
    "sweep": "a grid or random sample of guidance, gait and path parameters, resumable",
    "land": "approach, flare and touch down on a target on the ground or a perch (contact)",
    "tunnel": "wind tunnel: the trunk held in a stream, the wings moved, the forces measured",
    "learn": "train the evolved guidance (a residual policy on the cascade) with evosax",
}
#: Subcommands that split their work across the processes of a multi-process job
#: (``parallel.initialize_distributed``: only where the environment names one).
DISTRIBUTED = ("sweep",)

#: Exit codes of every subcommand (``exit_code`` maps an exception to its code).
EXIT_CODES = (
    (0, "success"),
    (1, "anything unexpected (a bug: please report it)"),
    (
        2,
        "bad usage or input: a bad value (the line names it and its range), a bad or missing "
        "input file, an `--out` holding a different run",
    ),
    (3, "the simulation diverged (NaN or runaway velocities: `sim.SimulationDiverged`)"),
    (4, "input/output error (`--out` a file or not writable, a full disk, ...)"),
    (
        5,
        "the vehicle crashed (its mass centre went below the ground: `sim.SimulationCrashed`); "
        '`fly` and `track` write the flight up to the crash, `summary.json` `"crashed": true`',
    ),
    (
        130,
        "interrupted (Ctrl-C or SIGTERM; `fly` and `track` save the whole chunks flown as a "
        "partial record)",
    ),
)

EPILOG = "exit codes:\n" + "\n".join(f"  {code:>3}  {what}" for code, what in EXIT_CODES)


def exit_code(e: BaseException) -> int:
    """The exit code of an exception (``EXIT_CODES``)."""
    from mjx_bird.physics.sim import SimulationCrashed, SimulationDiverged

    if isinstance(e, KeyboardInterrupt):
        return 130
    if isinstance(e, SimulationCrashed):
        return 5
    if isinstance(e, SimulationDiverged):
        return 3
    if isinstance(e, (ValueError, FileNotFoundError)):
        return 2
    if isinstance(e, OSError):
        return 4
    return 1


def _module(name: str):
    return importlib.import_module(f"mjx_bird.cli.{name}")


def build_parser(only: str | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand; with ``only`` (a subcommand's name), the other
    subcommands are listed but get no options, so that their modules (and what they import:
    evosax, optax, matplotlib) are not loaded for a run of ``only``."""
    if only not in SUBCOMMANDS:
        only = None
    parser = argparse.ArgumentParser(
        prog="mjx-bird",
        description="15-DOF flexible-wing seagull-like vehicle in MuJoCo MJX (SI units).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--cache-dir",
        metavar="DIR",
        help="folder of the persistent compilation cache (a second run with the same shapes "
        "loads its compiled programs instead of compiling them; default $MJX_BIRD_CACHE, else "
        "~/.cache/mjx_bird/xla)",
    )
    parser.add_argument(
        "--no-cache", action="store_true", help="compile everything anew (no persistent cache)"
    )
    sub = parser.add_subparsers(dest="cmd", required=True)
    for name, helptext in SUBCOMMANDS.items():
        p = sub.add_parser(
            name, help=helptext, epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter
        )
        if only is None or name == only:
            _module(name).add_arguments(p)
    return parser


def report(cmd: str, e: BaseException) -> int:
    """Print ``mjx-bird <cmd>: error: ...`` (one line) and return the exit code of ``e``."""
    code = exit_code(e)
    text = str(e)
    if isinstance(e, OSError) and e.strerror:
        # no raw "[Errno N]": the reason, and the file it is about
        text = e.strerror + (f": {e.filename}" if e.filename else "")
        if isinstance(e.filename, str):
            from mjx_bird.io.runfolder import unstaged

            name, folder = unstaged(e.filename)
            if folder is not None:  # a staged run: its folder is left as it was (close_all)
                text = f"cannot write {name} ({e.strerror}); {folder}/ is left as it was"
    what = " ".join(text.split()) or type(e).__name__
    if code == 130:
        what = " ".join(str(e).split()) or "interrupted"
    elif code == 1:
        what = f"unexpected {type(e).__name__}: {what}"
    print(f"mjx-bird{' ' + cmd if cmd else ''}: error: {what}", file=sys.stderr)
    return code


class _ClosedPipeSafe:
    """A console stream whose reader may go away (``mjx-bird fly | head``): once a write meets
    a broken pipe, the rest of the output is dropped (the file descriptor is pointed at
    /dev/null, so that the interpreter's last flush finds no broken pipe either) and the run
    goes on; its exit code is that of the run."""

    def __init__(self, stream):
        self._stream, self._closed = stream, False

    def _drop(self) -> None:
        self._closed = True
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, self._stream.fileno())
            os.close(devnull)
        except (OSError, ValueError):
            pass

    def write(self, text):
        if not self._closed:
            try:
                return self._stream.write(text)
            except BrokenPipeError:
                self._drop()
        return len(text)

    def flush(self) -> None:
        if not self._closed:
            try:
                self._stream.flush()
            except BrokenPipeError:
                self._drop()

    def __getattr__(self, name):
        return getattr(self._stream, name)


def _guard_console() -> tuple:
    """Wrap the process's own stdout and stderr (not a caller's replacement) in
    ``_ClosedPipeSafe``; returns what to restore."""
    saved = (sys.stdout, sys.stderr)
    if sys.stdout is sys.__stdout__ and sys.stdout is not None:
        sys.stdout = _ClosedPipeSafe(sys.stdout)
    if sys.stderr is sys.__stderr__ and sys.stderr is not None:
        sys.stderr = _ClosedPipeSafe(sys.stderr)
    return saved


def main(argv=None) -> int:
    """Run the command line (``argv``: its words, default ``sys.argv[1:]``); returns the exit
    code. Called as the program itself (``argv`` None), an interrupted run ends with
    ``os._exit``: no interpreter teardown while a compile an interrupt left behind still runs
    (``runtime.interrupts``)."""
    from mjx_bird.runtime import interrupts

    os.environ.setdefault("MUJOCO_GL", "egl")
    handling = interrupts.install()  # SIGINT and SIGTERM: KeyboardInterrupt once, then held
    interrupts.on_exit(_close_run_folders)
    console = _guard_console()
    cmd = None
    code = 1
    try:
        # Start-up (imports of JAX and MuJoCo, a few seconds) can be interrupted too.
        from mjx_bird.runtime import parallel

        parallel.use_all_cores(quiet=True)  # one CPU device per core, if JAX has not started
        name = _subcommand(argv)
        cmd = name if name in SUBCOMMANDS else None
        _check_xla_flags()
        if name in DISTRIBUTED:
            parallel.initialize_distributed()  # before the parser's imports start JAX
        args = build_parser(only=name).parse_args(argv)
        cmd = args.cmd
        interrupts.set_name(f"mjx-bird {cmd}")
        from mjx_bird.runtime import executables

        cache = None if args.no_cache else (args.cache_dir or executables.default_cache_dir())
        if cache and executables.use_persistent_cache(cache) is None:
            source = "--cache-dir" if args.cache_dir else f"${executables.CACHE_ENV}"
            if not args.cache_dir and executables.CACHE_ENV not in os.environ:
                source = "the default cache folder"
            print(
                f"mjx-bird {cmd}: warning: {source} {cache} cannot hold the compilation cache "
                f"({executables.cache_problem(cache)}); running without it (every program is "
                "compiled anew)",
                file=sys.stderr,
            )
        code = int(_module(args.cmd).run(args) or 0)
        return code
    except SystemExit as e:  # argparse: --help (0) or bad usage (2)
        code = e.code if isinstance(e.code, int) else 2
        raise
    except (Exception, KeyboardInterrupt) as e:
        code = report(cmd or "", e)
        return code
    finally:
        _close_run_folders()
        if handling:
            interrupts.uninstall()
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        sys.stdout, sys.stderr = console
        if argv is None and code == 130:
            os._exit(130)


def _check_xla_flags() -> None:
    """A user's ``XLA_FLAGS`` that XLA refuses: one line naming the flag (and the flags this
    package adds, as its own), exit 2, instead of XLA stopping the process mid-start."""
    import mjx_bird
    from mjx_bird.runtime import parallel

    user = (mjx_bird.USER_XLA_FLAGS or "").strip()
    if not user:
        return
    why = parallel.xla_flags_problem()
    if why is None:
        return
    own = [f for f in os.environ.get("XLA_FLAGS", "").split() if f not in user.split()]
    ours = f" (mjx_bird adds {' '.join(own)} itself)" if own else ""
    raise ValueError(f"XLA refuses the XLA_FLAGS you set, {user!r}: {why}{ours}")


def _close_run_folders() -> None:
    """Release the --out locks of this run and remove the staged files of a run that did not
    finish (its folder stays as it was before)."""
    import sys as _sys

    rf = _sys.modules.get("mjx_bird.io.runfolder")
    if rf is not None:
        rf.close_all()


def _subcommand(argv) -> str | None:
    """The subcommand's name: the first word that is neither an option nor the value of one of
    the top-level options that take a value (``--cache-dir DIR``)."""
    words = list(sys.argv[1:] if argv is None else argv)
    i = 0
    while i < len(words):
        if words[i] == "--cache-dir":
            i += 2
        elif words[i].startswith("-"):
            i += 1
        else:
            return words[i]
    return None
