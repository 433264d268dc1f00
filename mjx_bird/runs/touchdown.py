"""What a landing record says: the touchdown's figures (``landing_metrics``: where and how fast
the first contact came, the attitude then, the peak contact force, whether a wing touched) against
``GOAL`` and ``RESOLVE``, its replay in C MuJoCo (``replay_touchdown``), the trajectory's columns
and the Markdown table of several landings. Reads records; flies nothing (``runs.landing`` does).
"""

from __future__ import annotations

import math
import os

import jax.numpy as jnp
import numpy as np

from mjx_bird.io import writers
from mjx_bird.physics.contact import contact_forces_c, wing_clearance
from mjx_bird.physics.frames import euler_rpy

#: Goal and resolve of a landing (m, m/s, deg).
GOAL = {"error_m": 2.0, "v_horizontal_m_s": 3.0, "v_vertical_m_s": 1.0, "roll_deg": 20.0}
RESOLVE = {"error_m": 5.0, "speed_m_s": 4.5, "roll_deg": 45.0, "pitch_deg": 60.0}
#: s: the window before the first contact whose largest roll and pitch are reported
BEFORE_S = 2.0


def first_contact(records: dict) -> int | None:
    """Index of the first step whose state touches a surface (contact_dist < 0), None if none."""
    hit = np.flatnonzero(np.asarray(records["contact_dist"]) < 0.0)
    return int(hit[0]) if len(hit) else None


def landing_metrics(mj, records: dict, target, dt: float, weight: float) -> dict:
    """The landing figures of a record (SI; angles in degrees).

    At the first contact (the first state with a contact distance < 0): touchdown error (the
    horizontal distance of the mass centre to the target), horizontal and vertical speed of the
    mass centre (central difference of the recorded mass centre), roll and pitch; the largest
    |roll| and |pitch| over the ``BEFORE_S`` seconds up to it (how the vehicle came in: a
    tumble can end in a gentle first contact). Over the rest of
    the record: the peak total normal contact force in body weights (``weight``, N), the smallest
    wing clearance to the ground or perch (``contact.wing_clearance``, < 0: a wing touched), and
    the final speed and attitude. ``goal`` and ``resolve`` compare them with ``GOAL`` and
    ``RESOLVE`` (upright: the roll bound holds at the contact and over the window before it, so
    that a tumble ending in a gentle contact is not a landing; ``resolve`` also at the end).
    """
    com = np.asarray(records["com"], float)
    k0 = first_contact(records)
    if k0 is None:
        return {"touched_down": False}
    vel = np.gradient(com, dt, axis=0)
    rpy = np.degrees(np.asarray(euler_rpy(jnp.asarray(records["qpos"][:, 3:7]))))
    tx, ty = float(target[0]), float(target[1])
    err = math.hypot(com[k0, 0] - tx, com[k0, 1] - ty)
    vh = float(np.hypot(vel[k0, 0], vel[k0, 1]))
    vz = float(vel[k0, 2])
    before = max(0, k0 - int(round(BEFORE_S / dt)))
    # Wing clearance from a little before the first contact to the end (the only part near a
    # surface), every 2nd pose.
    start = max(0, k0 - int(round(1.0 / dt)))
    clear = wing_clearance(mj, records["qpos"][start::2])
    force = np.asarray(records["contact_force"], float)[k0:]
    m = {
        "touched_down": True,
        "touchdown_time_s": float(records["time"][k0]),
        "touchdown_point_m": [float(com[k0, 0]), float(com[k0, 1]), float(com[k0, 2])],
        "touchdown_error_m": float(err),
        "along_track_error_m": float(_along_track(com[k0], target)),
        "v_horizontal_m_s": vh,
        "v_vertical_m_s": vz,
        "speed_m_s": float(math.hypot(vh, vz)),
        "roll_deg": float(rpy[k0, 0]),
        "pitch_deg": float(rpy[k0, 1]),
        "max_roll_before_deg": float(np.abs(rpy[before : k0 + 1, 0]).max()),
        "max_pitch_before_deg": float(np.abs(rpy[before : k0 + 1, 1]).max()),
        "peak_contact_force_body_weights": float(force.max() / weight),
        "min_wing_clearance_m": float(clear.min()),
        "wing_contact": bool(clear.min() < 0.0),
        "final_speed_m_s": float(np.linalg.norm(vel[-1])),
        "final_roll_deg": float(rpy[-1, 0]),
        "final_pitch_deg": float(rpy[-1, 1]),
        "final_point_m": [float(v) for v in com[-1]],
    }
    m.update(_verdicts(m, err, vh, vz))
    return m


def _verdicts(m: dict, err: float, vh: float, vz: float) -> dict:
    """``goal`` and ``resolve`` of ``landing_metrics``' figures ``m`` (err, vh, vz unrounded)."""
    goal = bool(
        err <= GOAL["error_m"]
        and vh <= GOAL["v_horizontal_m_s"]
        and abs(vz) <= GOAL["v_vertical_m_s"]
        and abs(m["roll_deg"]) < GOAL["roll_deg"]
        and m["max_roll_before_deg"] < GOAL["roll_deg"]
        and not m["wing_contact"]
    )
    resolve = bool(
        err <= RESOLVE["error_m"]
        and m["speed_m_s"] <= RESOLVE["speed_m_s"]
        and abs(m["roll_deg"]) < RESOLVE["roll_deg"]
        and m["max_roll_before_deg"] < RESOLVE["roll_deg"]
        and abs(m["final_roll_deg"]) < RESOLVE["roll_deg"]
        and abs(m["final_pitch_deg"]) < RESOLVE["pitch_deg"]
    )
    return {"goal": goal, "resolve": resolve}


def replay_touchdown(mj, records: dict, weight: float, before: int = 20, n: int = 100) -> dict:
    """Replay the touchdown in C MuJoCo: ``n`` steps from ``before`` steps ahead of the first
    contact, from the recorded state with the recorded ctrl and xfrc_applied (``mj_step``).

    Returns the largest distance (m) between the C and the recorded trunk positions and the peak
    total normal contact force in body weights from C's ``mj_contactForce`` beside the record's
    (``contact_force``, MJX's) over the same steps."""
    import mujoco

    k0 = first_contact(records)
    if k0 is None:
        return {}
    start = max(0, k0 - before)
    n = min(n, len(records["time"]) - start - 1)
    d = mujoco.MjData(mj)
    d.qpos[:] = records["qpos"][start]
    d.qvel[:] = records["qvel"][start]
    dev, force = 0.0, 0.0
    for k in range(start, start + n):
        d.ctrl[:] = records["ctrl"][k]
        d.xfrc_applied[:] = records["xfrc_applied"][k]
        mujoco.mj_step(mj, d)
        dev = max(dev, float(np.linalg.norm(d.qpos[:3] - records["qpos"][k + 1, :3])))
        mujoco.mj_forward(mj, d)
        force = max(force, contact_forces_c(mj, d))
    rec_force = float(np.max(records["contact_force"][start + 1 : start + n + 1]))
    return {
        "steps": int(n),
        "max_trunk_deviation_m": dev,
        "peak_contact_force_c_body_weights": force / weight,
        "peak_contact_force_mjx_body_weights": rec_force / weight,
    }


def _along_track(p, target) -> float:
    """Signed distance (m) of point p past the target along the approach course from the origin
    (+: beyond the target)."""
    t = np.asarray(target[:2], float)
    u = t / max(np.linalg.norm(t), 1e-9)
    return float(np.dot(np.asarray(p[:2]) - t, u))


def approach_table(records: dict, dt: float) -> dict:
    """Columns of trajectory.csv: mass centre, attitude, velocity, contact force and distance."""
    from mjx_bird.runs.flight import trajectory_table

    tab = trajectory_table(records, dt)
    tab["contact_force_N"] = np.asarray(records["contact_force"])
    tab["contact_dist_m"] = np.asarray(records["contact_dist"])
    return tab


def results_table(summaries: dict) -> str:
    """A Markdown table of landing summaries (name -> ``land``'s summary)."""
    head = (
        "| case | target (m) | cruise z (m) | touchdown error (m) | v horizontal (m/s) | "
        "v vertical (m/s) | roll / pitch (deg) | largest roll / pitch in the 2 s before (deg) | "
        "peak force (weights) | wing contact (min clearance, m) | final roll / pitch (deg) | "
        "goal | resolve |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    lines = []
    for name, s in summaries.items():
        m, st = s["landing"], s["settings"]
        target = ", ".join(f"{v:g}" for v in st["target_m"]) + (" (perch)" if st["perch"] else "")
        if not m.get("touched_down"):
            what = m.get("failed", "no touchdown")
            lines.append(f"| {name} | {target} | {st['cruise_z_m']:g} | {what} |" + " |" * 9)
            continue
        lines.append(
            f"| {name} | {target} | {st['cruise_z_m']:g} | {m['touchdown_error_m']:.2f} | "
            f"{m['v_horizontal_m_s']:.2f} | {m['v_vertical_m_s']:.2f} | "
            f"{m['roll_deg']:.1f} / {m['pitch_deg']:.1f} | "
            f"{m.get('max_roll_before_deg', float('nan')):.1f} / "
            f"{m.get('max_pitch_before_deg', float('nan')):.1f} | "
            f"{m['peak_contact_force_body_weights']:.1f} | {m['wing_contact']} "
            f"({m['min_wing_clearance_m']:.3f}) | {m['final_roll_deg']:.1f} / "
            f"{m['final_pitch_deg']:.1f} | {m['goal']} | {m['resolve']} |"
        )
    return head + "\n".join(lines) + "\n"


LANDING_COMMAND = "python experiments/landing.py --out docs/results/landing --runs runs/landing"


def write_results_table(
    path: str, summaries: dict, command: str = LANDING_COMMAND, title: str = "Landings"
) -> None:
    """``results_table`` under the heading ``title`` and the ``command`` that wrote it, written
    atomically to ``path``; of a file already there, what follows its first table (the notes
    written about it) is kept."""
    rest = ""
    if os.path.exists(path):
        with open(path) as f:
            lines = f.read().split("\n")
        first = next((i for i, x in enumerate(lines) if x.startswith("|")), None)
        if first is not None:
            end = next((i for i in range(first, len(lines)) if not lines[i].startswith("|")), None)
            rest = "\n".join(lines[end:]) if end is not None else ""
    text = (
        f"# {title}\n\nWritten by `{command}`; each case's run folder holds its record "
        "(replayable in C MuJoCo), "
        "`summaries.json` here every summary. "
        f"Goal: {GOAL}; resolve: {RESOLVE}. Speeds are the mass centre's at the first contact "
        "(vertical: + up).\n\n" + results_table(summaries)
    )
    if rest.strip():
        text += "\n" + rest.lstrip("\n")
    writers.write_text(path, text)
