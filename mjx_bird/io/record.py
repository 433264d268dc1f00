"""Flight records: ``record.npz`` + ``model.xml``, replayable in C MuJoCo.

``record.npz`` holds, for every physics step k: ``time[k]`` (s), the state the step started from
``qpos[k]``, ``qvel[k]`` (the state its aerodynamics were computed from), the ``ctrl[k]`` (N m) and
``xfrc_applied[k]`` (nbody x 6, N and N m) applied during it, plus ``q_d[k]`` (rad), ``theta[k]``
(rad) and ``com[k]`` (m, the mass centre of that state); a flight in moving air (``airfield.Air``)
also holds ``air_velocity[k]`` (9 x 3, m/s), the air velocity at each surface centre that step's
aerodynamics met (a record without it was flown in still air); a flight whose wingbeat frequency was
commanded (``cosine.frequency``) holds ``freq[k]`` (Hz), the frequency of step k's wingbeat (a record
without it flapped at ``Physics.flap_frequency_hz``); a flight with contact (``Physics.contact``)
holds ``contact_force[k]`` (N) and ``contact_dist[k]`` (m) of its state; a flight on the unsteady
aerodynamic model holds ``aero_state[k]`` (strips x ``aero.vehicle.STATE_COLUMNS``), the model's
state that step started from (``aero.unsteady_numpy.replay_forces`` recomputes the step's forces
from it). ``model.xml`` is the exact MJCF used.
"""

from __future__ import annotations

import os
import zipfile

import mujoco
import numpy as np

from mjx_bird.io.readers import MAX_RECORD_BYTES, InputError, check_file, read_json
from mjx_bird.io.writers import write_npz, write_text
from mjx_bird.physics.constants import NJOINT, NSURFACE

RECORD_KEYS = (
    "time",
    "qpos",
    "qvel",
    "ctrl",
    "xfrc_applied",
    "q_d",
    "theta",
    "com",
    "air_velocity",
    "freq",
    "contact_force",
    "contact_dist",
    "aero_state",
)


#: The arrays every record holds (the others of ``RECORD_KEYS`` are optional).
REQUIRED_KEYS = ("time", "qpos", "qvel", "ctrl", "xfrc_applied", "theta")


def save_record(out_dir: str, recs: dict, xml: str, extra: dict | None = None) -> str:
    """Write ``out_dir/record.npz`` and ``out_dir/model.xml``; returns the npz path."""
    os.makedirs(out_dir, exist_ok=True)
    arrays = {k: np.asarray(recs[k]) for k in RECORD_KEYS if k in recs}
    if extra:
        arrays.update({k: np.asarray(v) for k, v in extra.items()})
    path = write_npz(os.path.join(out_dir, "record.npz"), arrays)
    write_text(os.path.join(out_dir, "model.xml"), xml)
    return path


def read_record(path: str) -> tuple[dict, str, str]:
    """The arrays of ``record.npz`` (a file or its folder), its path and the path of the
    ``model.xml`` beside it; raises FileNotFoundError naming what is missing."""
    path = os.fspath(path)
    if os.path.isdir(path):
        path = os.path.join(path, "record.npz")
    if not os.path.lexists(path):
        raise FileNotFoundError(f"no flight record at {path!r} (expected record.npz)")
    check_file(path, "record", MAX_RECORD_BYTES)
    xml_path = os.path.join(os.path.dirname(path), "model.xml")
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("a single .npy array, not an .npz archive of arrays")
        with z:
            rec = {k: z[k] for k in z.files}
    except (ValueError, EOFError, OSError, zipfile.BadZipFile, KeyError) as e:
        if isinstance(e, (IsADirectoryError, PermissionError)):
            raise
        what = " ".join(str(e).split()) or type(e).__name__
        raise ValueError(
            f"{path}: not a readable flight record (empty or truncated?): {what}"
        ) from None
    if not os.path.lexists(xml_path):
        raise FileNotFoundError(f"{xml_path} missing: a record needs the model it was flown with")
    check_file(xml_path, "model")
    return rec, path, xml_path


def load_record(path: str) -> tuple[dict, mujoco.MjModel]:
    """Load ``record.npz`` (a file or its folder) and the ``model.xml`` beside it."""
    rec, path, xml_path = read_record(path)
    missing = [k for k in REQUIRED_KEYS if k not in rec]
    if missing:
        raise ValueError(f"{path}: record lacks {missing}")
    try:
        mj = mujoco.MjModel.from_xml_path(xml_path)
    except Exception as e:  # mujoco's ValueError: "XML Error: ..." over several lines
        first = (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise InputError(
            f"{xml_path}: not a MuJoCo model the record can be drawn with ({first})"
        ) from None
    check_record(rec, mj, path)
    return rec, mj


def aero_model(path: str) -> str:
    """The aerodynamic model (``mjcf.AERO_MODELS``) the record at ``path`` (a file or its folder)
    was flown on: "unsteady" where it holds ``aero_state``, else "paper" (read off the archive's
    names; a missing or unreadable record raises ``read_record``'s one-line error). ValueError
    where the run's ``summary.json`` beside it names the unsteady model but the record holds
    no ``aero_state`` (a GA's record: its committed degrees, not the model's state)."""
    p = os.fspath(path)
    p = os.path.join(p, "record.npz") if os.path.isdir(p) else p
    if os.path.isfile(p) and zipfile.is_zipfile(p):
        with zipfile.ZipFile(p) as z:
            names = [os.path.splitext(n)[0] for n in z.namelist()]
    else:
        names = list(read_record(path)[0])
    if "aero_state" in names:
        return "unsteady"
    if _summary_aero(os.path.join(os.path.dirname(p), "summary.json")) == "unsteady":
        raise ValueError(
            f"{path} was flown on the unsteady model but holds no aero_state (the model's "
            "state); give a record of mjx-bird fly or track"
        )
    return "paper"


def _summary_aero(path: str):
    """The ``settings`` ``aero`` of the summary.json at ``path`` (None: none readable)."""
    try:
        d = read_json(path, "summary")
    except (OSError, ValueError):
        return None
    settings = d.get("settings") if isinstance(d, dict) else None
    return settings.get("aero") if isinstance(settings, dict) else None


def check_record(rec: dict, mj: mujoco.MjModel, source: str = "record") -> None:
    """Raise ValueError unless ``rec`` is a flight of model ``mj``: numeric arrays, one row per
    step (at least 2), the model's qpos/qvel sizes, increasing time, finite states."""
    t = rec["time"]
    if t.ndim != 1 or len(t) < 2 or not np.issubdtype(t.dtype, np.number):
        raise ValueError(f"{source}: 'time' must be a numeric 1-D array of >= 2 steps")
    sizes = {"qpos": mj.nq, "qvel": mj.nv, "ctrl": mj.nu}
    for k in ("qpos", "qvel", "ctrl"):
        a = rec[k]
        if not np.issubdtype(a.dtype, np.number) or a.shape != (len(t), sizes[k]):
            raise ValueError(
                f"{source}: {k!r} has shape {a.shape}, expected ({len(t)}, {sizes[k]}) "
                f"for model.xml"
            )
    shapes = {
        "xfrc_applied": (mj.nbody, 6),
        "theta": (),
        "com": (3,),
        "q_d": (NJOINT,),
        "freq": (),
        "air_velocity": (NSURFACE, 3),
    }
    for k, tail in shapes.items():
        if k not in rec:
            continue
        a = rec[k]
        if not np.issubdtype(a.dtype, np.number) or a.shape != (len(t), *tail):
            raise ValueError(f"{source}: {k!r} has shape {a.shape}, expected {(len(t), *tail)}")
    for k in ("contact_force", "contact_dist"):
        if k in rec:
            a = rec[k]
            if not np.issubdtype(a.dtype, np.number) or a.ndim < 1 or len(a) != len(t):
                raise ValueError(f"{source}: {k!r} has shape {a.shape}, expected {len(t)} rows")
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"{source}: 'time' is not finite and increasing")
    for k in ("qpos", "qvel"):
        bad = np.argwhere(~np.isfinite(rec[k]).all(axis=1))
        if len(bad):
            k0 = int(bad[0][0])
            raise ValueError(
                f"{source}: {k} is not finite from step {k0} (t = {t[k0]:.3f} s): the flight "
                "diverged there; nothing to draw after it"
            )


def replay_c(mj: mujoco.MjModel, rec: dict, start: int = 0, n: int = 100) -> dict:
    """Replay steps [start, start + n) in C MuJoCo from the recorded state at ``start``.

    Sets ctrl and xfrc_applied as recorded and calls ``mj_step``; returns the C trajectory
    (qpos, qvel after each step) beside the recorded states it should match.
    """
    d = mujoco.MjData(mj)
    d.qpos[:] = rec["qpos"][start]
    d.qvel[:] = rec["qvel"][start]
    d.time = float(rec["time"][start])
    qpos, qvel = [], []
    for k in range(start, start + n):
        d.ctrl[:] = rec["ctrl"][k]
        d.xfrc_applied[:] = rec["xfrc_applied"][k]
        mujoco.mj_step(mj, d)
        qpos.append(d.qpos.copy())
        qvel.append(d.qvel.copy())
    return {
        "qpos": np.array(qpos),
        "qvel": np.array(qvel),
        "qpos_rec": rec["qpos"][start + 1 : start + n + 1],
        "qvel_rec": rec["qvel"][start + 1 : start + n + 1],
    }
