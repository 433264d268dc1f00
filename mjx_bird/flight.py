"""Flights: release from the perch, fly under the cosine generator and guidance, write results.

``fly`` is the free flight of Figs. 12-14 / 18a: released at rest from the perch, the vehicle dives
to flight speed, then flaps in continuous-vortex gait holding the perch altitude and heading.
"""

from __future__ import annotations

import os
import time

import jax.numpy as jnp
import numpy as np

from mjx_bird import runinfo, sim, writers
from mjx_bird.cosine import guidance as G
from mjx_bird.frames import euler_rpy
from mjx_bird.record import save_record


def trajectory_table(records: dict, dt: float) -> dict:
    """Columns of trajectory.csv: mass centre, attitude (deg) and mass-centre velocity."""
    com = records["com"]
    vel = np.gradient(com, dt, axis=0)
    rpy = np.degrees(np.asarray(euler_rpy(jnp.asarray(records["qpos"][:, 3:7]))))
    return {
        "t_s": records["time"],
        "x_m": com[:, 0],
        "y_m": com[:, 1],
        "z_m": com[:, 2],
        "roll_deg": rpy[:, 0],
        "pitch_deg": rpy[:, 1],
        "yaw_deg": rpy[:, 2],
        "vx_m_s": vel[:, 0],
        "vy_m_s": vel[:, 1],
        "vz_m_s": vel[:, 2],
    }


def joint_limit_report(bird, records) -> dict:
    """How far the joints went outside [u_min, u_max] (rad and deg) over the flight."""
    q = records["qpos"][:, list(bird.qpos_adr)]
    lo, hi = np.asarray(bird.q_min), np.asarray(bird.q_max)
    over = np.maximum(q - hi, 0) + np.maximum(lo - q, 0)
    worst = over.max(0)
    from mjx_bird.constants import JOINT_NAMES

    return {
        "max_violation_deg": float(np.degrees(worst.max())),
        "stop_margin_deg": float(np.degrees(bird.morph.stop_margin)),
        "inside_mechanical_stops": bool(worst.max() < bird.morph.stop_margin),
        "worst_joint": JOINT_NAMES[int(np.argmax(worst))],
        "per_joint_max_violation_deg": {
            n: float(np.degrees(v)) for n, v in zip(JOINT_NAMES, worst)
        },
    }


def flight_summary(bird, records, settle_s: float = 15.0) -> dict:
    """The free-flight figures: altitude, speed and attitude after ``settle_s`` seconds."""
    tab = trajectory_table(records, bird.dt)
    t = tab["t_s"]
    late = t >= settle_s
    if not late.any():
        late = np.ones_like(t, bool)
    speed = np.hypot(tab["vx_m_s"], tab["vy_m_s"])
    z0 = bird.morph.perch_height
    return {
        "duration_s": float(t[-1] + bird.dt),
        "after_s": settle_s,
        "perch_height_m": z0,
        "min_z_after_m": float(tab["z_m"][late].min()),
        "max_z_after_m": float(tab["z_m"][late].max()),
        "min_z_m": float(tab["z_m"].min()),
        "mean_forward_speed_after_m_s": float(speed[late].mean()),
        "max_abs_roll_after_deg": float(np.abs(tab["roll_deg"][late]).max()),
        "max_abs_pitch_after_deg": float(np.abs(tab["pitch_deg"][late]).max()),
        "mean_pitch_after_deg": float(tab["pitch_deg"][late].mean()),
        "distance_m": float(
            np.hypot(tab["x_m"][-1] - tab["x_m"][0], tab["y_m"][-1] - tab["y_m"][0])
        ),
        "joint_limits": joint_limit_report(bird, records),
    }


def write_outputs(out_dir: str, bird, records, summary: dict) -> None:
    """trajectory.csv, record.npz, model.xml and summary.json into out_dir."""
    os.makedirs(out_dir, exist_ok=True)
    writers.write_columns(
        os.path.join(out_dir, "trajectory.csv"), trajectory_table(records, bird.dt)
    )
    save_record(out_dir, records, bird.xml)
    writers.write_json(os.path.join(out_dir, "summary.json"), summary)


def fly(
    bird,
    seconds: float = 60.0,
    gains: G.GuidanceGains | None = None,
    eq5: str = "range",
    out_dir: str | None = None,
    progress: bool = True,
) -> tuple[dict, dict]:
    """Free flight from rest at the perch; returns (records, summary) and writes out_dir."""
    gains = gains or G.GuidanceGains()
    ref = G.hold_reference(bird.morph.perch_height, 0.0)
    ctrl = G.controller(ref, gains, eq5)
    t0 = time.time()
    state = sim.init(bird)
    _, _, records = sim.simulate(
        bird,
        state,
        ctrl,
        (G.init_guidance(), jnp.zeros(())),
        seconds,
        controller_key=("fly", eq5, gains),
        progress=progress,
        desc="fly",
    )
    wall = time.time() - t0
    summary = {
        "command": "fly",
        "settings": {
            "seconds": seconds,
            "eq5": eq5,
            "morphology": bird.morph.name,
            "flap_frequency_hz": bird.physics.flap_frequency_hz,
            "steps_per_degree": bird.physics.steps_per_degree,
        },
        "gains": {k: float(v) for k, v in gains.__dict__.items()},
        "flight": flight_summary(bird, records),
        "wall_time_s": wall,
        "sim_seconds_per_wall_second": seconds / wall,
        "versions": runinfo.versions(),
    }
    if out_dir:
        write_outputs(out_dir, bird, records, summary)
    return records, summary
