"""Output folders of runs: checked before a run starts, written file by file, with a manifest.

A run folder holds the files of one run of one command (``fly``, ``track``, ``render``, ...). Its
manifest (``summary.json``, or ``render.json`` for renders) names the command and lists exactly
the files the run wrote. ``RunFolder``:

- refuses, before anything is simulated, an ``--out`` that is a file, is not writable, or holds
  the files of a different run (another command, or files of no run) unless ``overwrite``;
- with ``overwrite``, removes only the files a run wrote there (its manifest, or the known output
  names of the command that wrote it), never anything else;
- when the run finishes, writes the manifest last and removes the files of the previous run in
  that folder that this run did not write again, so stale files are never merged in.

Every file is written atomically by ``writers``; a run killed half-way leaves its temporary files
(``.<name>.*.tmp*``), never half a result file, and the previous manifest still names the previous
run's complete files.

- **Lock**: a folder is held by one run at a time (``FolderLock``: ``.mjx-bird.lock``, an
  ``flock`` held for the run's duration, holding the holder's pid). A second run into it is
  refused (``FolderLocked``, exit 2, naming the pid); a lock left by a process that died is
  taken over (the kernel drops an ``flock`` with its process).
- **Staging** (``STAGED``: the commands whose outputs are one set: fly, track, land, render): the
  files are written into a hidden staging folder inside ``--out`` and moved into place by
  ``finish`` only, the manifest last; a run that fails leaves the folder as it was before
  (``abort`` removes the staging folder). The previous run's files (or, with ``overwrite``, the
  other run's) are removed at ``finish`` too, never before.
- **Whose files**: only a manifest of this project (its ``command`` one of ``KNOWN_OUTPUTS``)
  names files that may be removed, and of those only the command's known outputs; files of no
  mjx-bird run are never removed nor replaced, ``--overwrite`` or not; ``inputs``
  (the files a run reads, e.g. a render's record) are never removed: a folder whose removal
  would take one is refused.
"""

from __future__ import annotations

import atexit
import contextlib
import errno
import os
import shutil
import tempfile

from mjx_bird.io import readers, writers

#: The files a run of each command may write into its folder (read through
#: ``known_outputs``).
KNOWN_OUTPUTS = {
    "ga": (
        "settings.json",
        "checkpoint.npz",
        "per_degree.csv",
        "trajectory.csv",
        "trajectory.png",
        "summary.json",
        "record.npz",
        "model.xml",
    ),
    "fly": ("trajectory.csv", "record.npz", "model.xml", "summary.json"),
    "track": (
        "path.csv",
        "path_points.csv",
        "path_3d.png",
        "trajectory.csv",
        "record.npz",
        "model.xml",
        "summary.json",
    ),
    "render": (
        "time_series.png",
        "joints_wingbeat.png",
        "aero_per_surface.png",
        "coefficients.png",
        "path_3d.png",
        "ga_fitness.png",
        "contact_sheet.png",
        "flight.mp4",
        "flight.gif",
        "render.json",
    ),
    "optimize": (
        "summary.json",
        "comparison.csv",
        "comparison.md",
        "traces.csv",
        "trajectories.csv",
        "error_vs_evaluations.png",
        "memory.csv",
        "memory.md",
        "tuning_path.csv",
        "tracking_before_after.csv",
        "tracking_before_after.md",
    ),
    "sweep": ("sweep.json", "results.csv", "results.json", "summary.json"),
    "land": ("trajectory.csv", "record.npz", "model.xml", "summary.json"),
    "tunnel": ("forces.csv", "summary.json"),
    "learn": (
        "learn.json",
        "checkpoint.npz",
        "curve.csv",
        "curve.png",
        "policy.npz",
        "policy.json",
        "summary.json",
    ),
}
#: A sweep's ``sweep.json`` (a training's ``learn.json``) lists the files it plans from its
#: start: the manifest of a run that has not finished (``summary.json`` replaces it as the
#: manifest once it has).
MANIFESTS = ("summary.json", "render.json", "sweep.json", "learn.json")
#: A folder a run may hold beside its files: renders of a flight go to ``<flight>/render``.
SUBFOLDERS = ("render",)


#: Commands whose files are staged and moved into place at ``finish`` (the others, ``sweep``
#: and ``optimize``, keep files live: a sweep resumes from its chunk files, optimize lists what
#: it wrote so far).
STAGED = ("fly", "track", "land", "render", "slowdown")
#: The lock file of a run folder (hidden: never listed as a file of a run).
LOCK_NAME = ".mjx-bird.lock"
#: Prefix of the staging folder inside a run folder.
STAGING_PREFIX = ".mjx-bird-staging."


def unstaged(path: str) -> tuple[str, str | None]:
    """(the name ``path``, a file in a run's staging folder, has in its run folder, that
    folder); (``path``, None) for a file in no staging folder."""
    parts = os.fspath(path).split(os.sep)
    for i, part in enumerate(parts):
        if part.startswith(STAGING_PREFIX):
            return os.sep.join(parts[:i] + parts[i + 1 :]), os.sep.join(parts[:i]) or "."
    return os.fspath(path), None


class OutputError(OSError):
    """``--out`` cannot hold a run (a file, a loop of symbolic links, not writable): an
    input/output error (exit code 4), never a missing input (a FileNotFoundError is exit 2)."""


def check_output_folder(out: str) -> None:
    """Make ``out`` (a folder, created if missing) and check it is writable; ``OutputError``
    (one line) otherwise."""
    if not out:
        raise ValueError("--out must name a folder, got ''")
    if os.path.lexists(out):
        try:
            st = os.stat(out)
        except OSError as e:
            if e.errno == errno.ELOOP:
                why = "a loop of symbolic links"
            elif e.errno == errno.ENOENT:
                why = f"a symbolic link to {os.readlink(out)!r}, which does not exist"
            else:
                why = e.strerror or str(e)
            raise OutputError(e.errno, f"--out {out}: {why}") from None
        import stat as _stat

        if not _stat.S_ISDIR(st.st_mode):
            raise OutputError(errno.ENOTDIR, f"--out {out} exists and is not a folder")
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        why = "a loop of symbolic links" if e.errno == errno.ELOOP else e.strerror or str(e)
        raise OutputError(e.errno, f"--out {out}: cannot make the folder ({why})") from None
    try:
        fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test.", suffix=".tmp")
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputError(e.errno, f"--out {out} is not writable ({e.strerror})") from None


class FolderInUse(ValueError):
    """``--out`` holds a different run: reported as bad usage (exit code 2)."""


class FolderLocked(FolderInUse):
    """``--out`` is being written by another run now (exit code 2)."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError, OSError):
        return False
    return True


class FolderLock:
    """An exclusive lock on a folder for one run: ``.mjx-bird.lock`` holding the holder's pid,
    ``flock``-ed while held (where the file system has no ``flock``, the pid alone: a lock whose
    pid is not a live process is stale and taken over)."""

    def __init__(self, folder: str):
        self.folder = folder
        self.path = os.path.join(folder, LOCK_NAME)
        self.fd = None

    def acquire(self) -> "FolderLock":
        import fcntl

        for _ in range(20):
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                try:
                    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except OSError as e:
                    if e.errno not in (errno.EAGAIN, errno.EACCES, errno.EWOULDBLOCK):
                        raise  # no flock here: fall back to the pid below
                    raise FolderLocked(self._refusal(fd)) from None
                # the file may have been removed (released) and made anew between open and flock
                try:
                    same = os.path.samestat(os.fstat(fd), os.stat(self.path))
                except FileNotFoundError:
                    same = False
                if not same:
                    os.close(fd)
                    continue
                os.ftruncate(fd, 0)
                os.write(fd, f"{os.getpid()}\n".encode())
                self.fd = fd
                _HELD.append(self)
                return self
            except BaseException:
                if self.fd is None:
                    os.close(fd)
                raise
        raise FolderLocked(
            f"--out {self.folder} is in use by another run (its lock keeps changing)"
        )

    def _refusal(self, fd) -> str:
        try:
            text = os.pread(fd, 64, 0).decode("ascii", "replace").strip()
        except OSError:
            text = ""
        pid = text if text.isdigit() else "unknown"
        return (
            f"--out {self.folder} is in use by another mjx-bird run (pid {pid}); wait for it to "
            "end or choose another folder"
        )

    def release(self) -> None:
        if self.fd is None:
            return
        with contextlib.suppress(OSError):
            os.unlink(self.path)
        with contextlib.suppress(OSError):
            os.close(self.fd)
        self.fd = None
        with contextlib.suppress(ValueError):
            _HELD.remove(self)


#: Locks held and run folders not finished by this process (``close_all`` ends them).
_HELD: list = []
_OPEN: list = []


def close_all() -> None:
    """Abort every run folder of this process that did not finish (its staged files removed,
    the folder as it was) and release every lock: the command line calls it as it exits."""
    for folder in list(_OPEN):
        folder.abort()
    for lock in list(_HELD):
        lock.release()


atexit.register(close_all)


def read_manifest(folder: str) -> tuple[str | None, list[str] | None]:
    """(command, files) of the run in ``folder`` from its manifest; (None, None) without one,
    and files None for a manifest older than the ``files`` list."""
    for name in MANIFESTS:
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            continue
        try:
            m = readers.read_json(path, "manifest", strict=False)  # ours may hold NaN
        except (OSError, ValueError):
            continue
        if not isinstance(m, dict):
            continue
        command = m.get("command")
        if command is None and os.path.exists(os.path.join(folder, "settings.json")):
            command = "ga"
        if not isinstance(command, str) or command not in KNOWN_OUTPUTS:
            # not a manifest of this project: it names no file this project may remove
            return None, None
        files = m.get("files")
        files = (
            [f for f in files if isinstance(f, str) and is_known_output(command, f)]
            if isinstance(files, list)
            else None
        )
        return command, files
    if os.path.exists(os.path.join(folder, "settings.json")) or os.path.exists(
        os.path.join(folder, "checkpoint.npz")
    ):
        return "ga", None
    return None, None


def refuse_replacing_foreign(out: str, command: str, names, also=()) -> None:
    """Refuse (``FolderInUse``) to write into ``out``, a folder of files of no mjx-bird run, a
    file of ``names`` that a ``command`` run would replace (one of its known outputs, or of
    ``also``): ``--overwrite`` replaces only files an mjx-bird run wrote."""
    clash = sorted(n for n in names if is_known_output(command, n) or n in also)
    if clash:
        raise FolderInUse(
            f"--out {out} holds files of no mjx-bird run that this {command} would replace "
            f"({', '.join(clash[:3])}{', ...' if len(clash) > 3 else ''}); --overwrite replaces "
            "only files an mjx-bird run wrote: move them or choose another folder"
        )


def is_known_output(command: str, name: str) -> bool:
    """Whether ``name`` is a file a run of ``command`` may write (a sweep's chunk files too)."""
    import re

    if name in KNOWN_OUTPUTS.get(command, ()):
        return True
    return command == "sweep" and re.fullmatch(r"chunk_\d{5,}\.json", name) is not None


def known_outputs(command: str | None) -> tuple[str, ...]:
    """The files a run of ``command`` may write (none for an unknown command)."""
    return KNOWN_OUTPUTS.get(command or "", ())


def _safe_name(name: str) -> bool:
    return bool(name) and os.path.basename(name) == name and name not in (".", "..")


class RunFolder:
    """The output folder of one run of ``command``; checked (and created, and locked) on
    construction.

    Raises ``FolderInUse`` (a ValueError) for a folder of a different run without ``overwrite``
    or one whose removal would take one of ``inputs``, ``FolderLocked`` (a FolderInUse) for a
    folder another run is writing now, ``OutputError`` (an OSError, exit code 4)
    for a file or an unwritable folder. ``staged`` (default: ``command`` in ``STAGED``): files
    are written to ``dir``, a staging folder, and moved into ``path`` by ``finish``.
    """

    def __init__(
        self,
        path: str,
        command: str,
        overwrite: bool = False,
        manifest="summary.json",
        inputs=(),
        staged: bool | None = None,
    ):
        self.path = os.fspath(path)
        if not self.path:
            raise ValueError("--out must name a folder, got ''")
        self.command = command
        self.manifest = manifest
        self.written: list[str] = []
        self.previous: list[str] = []
        self.remove: list[str] = []  # the other run's files, removed at finish (--overwrite)
        self.inputs = [os.path.realpath(os.fspath(i)) for i in inputs]
        self.lock = None
        self.staged = command in STAGED if staged is None else bool(staged)
        self.dir = self.path
        self.finished = False
        self._check(overwrite)
        if self.staged:
            self.dir = tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=self.path)
        _OPEN.append(self)

    # -- before the run ---------------------------------------------------------------------------

    def _check(self, overwrite: bool) -> None:
        out = self.path
        check_output_folder(out)
        self.lock = FolderLock(out).acquire()
        # a staging folder here now is a killed run's (this run holds the lock): never moved in
        for name in os.listdir(out):
            if name.startswith(STAGING_PREFIX):
                shutil.rmtree(os.path.join(out, name), ignore_errors=True)
        try:
            self._check_contents(overwrite)
        except BaseException:
            self.lock.release()
            raise

    def _is_input(self, name: str) -> bool:
        return os.path.realpath(os.path.join(self.path, name)) in self.inputs

    def _check_contents(self, overwrite: bool) -> None:
        out = self.path
        command, files = read_manifest(out)
        entries = [e for e in os.listdir(out) if not e.startswith(".")]
        known = known_outputs(command)
        theirs = files if files is not None else [e for e in entries if e in known]
        theirs = [f for f in theirs if _safe_name(f)]
        if command == self.command:
            self.previous = [f for f in theirs if not self._is_input(f)]
            return
        others = [e for e in entries if e not in SUBFOLDERS]
        if not others:
            return
        what = f"a {command} run" if command else "files of no mjx-bird run"
        if not overwrite:
            raise FolderInUse(
                f"--out {out} holds {what} ({', '.join(sorted(others)[:3])}"
                f"{', ...' if len(others) > 3 else ''}); choose another folder or pass --overwrite"
            )
        if command is None:
            # Unknown files are the user's: kept, written beside, never replaced.
            refuse_replacing_foreign(out, self.command, others, (self.manifest,))
            return
        read = [f for f in theirs if self._is_input(f)]
        if read:
            raise FolderInUse(
                f"--out {out} holds the {command} run this {self.command} reads ({', '.join(read)}); "
                "--overwrite would remove it: choose another folder"
            )
        self.remove = list(theirs)

    # -- during the run ---------------------------------------------------------------------------

    def file(self, name: str) -> str:
        """The path to write output ``name`` to (in the staging folder of a staged run),
        recorded in the manifest."""
        if name not in self.written:
            self.written.append(name)
        return os.path.join(self.dir, name)

    # -- after the run ----------------------------------------------------------------------------

    def finish(self, manifest: dict) -> str:
        """Move the staged files into place, write the manifest (``manifest`` + command + files)
        last, then remove the previous run's files that this run did not write again (and, with
        ``overwrite``, the other run's). Returns the manifest's path."""
        self.file(self.manifest)
        manifest = {"command": self.command, **manifest, "files": sorted(self.written)}
        if self.staged:
            writers.write_json(os.path.join(self.dir, self.manifest), manifest)
            missing = [n for n in self.written if not os.path.exists(os.path.join(self.dir, n))]
            if missing:
                raise RuntimeError(f"{self.command}: listed but never written: {missing}")
            # the manifest last: until it moves, the previous manifest names the previous files
            for name in sorted(self.written, key=lambda n: n == self.manifest):
                os.replace(os.path.join(self.dir, name), os.path.join(self.path, name))
            path = os.path.join(self.path, self.manifest)
        else:
            path = writers.write_json(os.path.join(self.path, self.manifest), manifest)
        for name in self.previous + self.remove:
            if name not in self.written and not self._is_input(name):
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    os.unlink(os.path.join(self.path, name))
        if (self.previous or self.remove) and self.command != "render":
            for sub in SUBFOLDERS:  # a render of the previous run's record is stale too
                _remove_run(os.path.join(self.path, sub), "render")
        self.previous = [n for n in self.written]
        self.remove = []
        if self.staged:
            self._close()
        return path

    def abort(self) -> None:
        """End a run that failed: its staged files removed (the folder as it was before), the
        lock released. Does nothing to a finished run but release its lock."""
        self._close()

    def _close(self) -> None:
        if self.staged and self.dir != self.path:
            shutil.rmtree(self.dir, ignore_errors=True)
            self.dir = self.path
        self.finished = True
        if self.lock is not None:
            self.lock.release()
        with contextlib.suppress(ValueError):
            _OPEN.remove(self)


def _remove_run(folder: str, command: str) -> None:
    """Remove the files of a ``command`` run in ``folder`` (and the folder, once empty)."""
    if not os.path.isdir(folder):
        return
    found, files = read_manifest(folder)
    if found != command:
        return
    for name in files if files is not None else known_outputs(command):
        if _safe_name(name):
            with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                os.unlink(os.path.join(folder, name))
    with contextlib.suppress(OSError):
        os.rmdir(folder)
