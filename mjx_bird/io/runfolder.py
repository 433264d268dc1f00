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
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile

from mjx_bird.io import writers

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
}
#: A sweep's ``sweep.json`` lists the files it plans from its start: the manifest of a sweep
#: that has not finished (``summary.json`` replaces it as the manifest once it has).
MANIFESTS = ("summary.json", "render.json", "sweep.json")
#: A folder a run may hold beside its files: renders of a flight go to ``<flight>/render``.
SUBFOLDERS = ("render",)


class FolderInUse(ValueError):
    """``--out`` holds a different run: reported as bad usage (exit code 2)."""


def read_manifest(folder: str) -> tuple[str | None, list[str] | None]:
    """(command, files) of the run in ``folder`` from its manifest; (None, None) without one,
    and files None for a manifest older than the ``files`` list."""
    for name in MANIFESTS:
        path = os.path.join(folder, name)
        if not os.path.isfile(path):
            continue
        try:
            with open(path) as f:
                m = json.load(f)
        except (OSError, ValueError):
            continue
        if not isinstance(m, dict):
            continue
        command = m.get("command")
        if command is None and os.path.exists(os.path.join(folder, "settings.json")):
            command = "ga"
        files = m.get("files")
        files = [f for f in files if isinstance(f, str)] if isinstance(files, list) else None
        return (command if isinstance(command, str) else None), files
    if os.path.exists(os.path.join(folder, "settings.json")) or os.path.exists(
        os.path.join(folder, "checkpoint.npz")
    ):
        return "ga", None
    return None, None


def known_outputs(command: str | None) -> tuple[str, ...]:
    """The files a run of ``command`` may write (none for an unknown command)."""
    return KNOWN_OUTPUTS.get(command or "", ())


def _safe_name(name: str) -> bool:
    return bool(name) and os.path.basename(name) == name and name not in (".", "..")


class RunFolder:
    """The output folder of one run of ``command``; checked (and created) on construction.

    Raises ``FolderInUse`` (a ValueError) for a folder of a different run without ``overwrite``,
    ``NotADirectoryError`` or ``PermissionError`` (OSError) for a file or an unwritable folder.
    """

    def __init__(self, path: str, command: str, overwrite: bool = False, manifest="summary.json"):
        self.path = os.fspath(path)
        self.command = command
        self.manifest = manifest
        self.written: list[str] = []
        self.previous: list[str] = []
        self._check(overwrite)

    # -- before the run ---------------------------------------------------------------------------

    def _check(self, overwrite: bool) -> None:
        out = self.path
        if os.path.exists(out) and not os.path.isdir(out):
            raise NotADirectoryError(f"--out {out} exists and is not a folder")
        os.makedirs(out, exist_ok=True)
        try:
            fd, probe = tempfile.mkstemp(dir=out, prefix=".write-test.", suffix=".tmp")
            os.close(fd)
            os.unlink(probe)
        except OSError as e:
            raise type(e)(e.errno, f"--out {out} is not writable ({e.strerror})") from None
        command, files = read_manifest(out)
        entries = [e for e in os.listdir(out) if not e.startswith(".")]
        known = known_outputs(command)
        theirs = files if files is not None else [e for e in entries if e in known]
        if command == self.command:
            self.previous = [f for f in theirs if _safe_name(f)]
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
            # Unknown files are the user's: keep them, and write beside them.
            return
        for name in theirs:
            if _safe_name(name):
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    os.unlink(os.path.join(out, name))

    # -- during the run ---------------------------------------------------------------------------

    def file(self, name: str) -> str:
        """The path of output ``name``, recorded in the manifest."""
        if name not in self.written:
            self.written.append(name)
        return os.path.join(self.path, name)

    # -- after the run ----------------------------------------------------------------------------

    def finish(self, manifest: dict) -> str:
        """Write the manifest (``manifest`` + command + files) last, then remove the previous run's
        files that this run did not write again. Returns the manifest's path."""
        self.file(self.manifest)
        manifest = {"command": self.command, **manifest, "files": sorted(self.written)}
        path = writers.write_json(os.path.join(self.path, self.manifest), manifest)
        for name in self.previous:
            if name not in self.written:
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    os.unlink(os.path.join(self.path, name))
        if self.previous and self.command != "render":
            for sub in SUBFOLDERS:  # a render of the previous run's record is stale too
                _remove_run(os.path.join(self.path, sub), "render")
        return path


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
