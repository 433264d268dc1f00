"""Flights: release from the perch, fly under the cosine generator and guidance, write results.

``simulate`` runs a controller in jitted chunks (one compile, a progress bar, no giant scan);
``fly`` is the free flight of Figs. 12-14 / 18a: released at rest from the perch, the vehicle dives
to flight speed, then flaps in continuous-vortex gait holding the perch altitude and heading.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird import sim
from mjx_bird.cosine import guidance as G
from mjx_bird.frames import euler_rpy
from mjx_bird.record import save_record

_CHUNKS: dict = {}


def _chunk_fn(bird, controller_key, controller, n_steps):
    key = (id(bird.mx), bird.physics, controller_key, n_steps)
    if key not in _CHUNKS:

        def run(bird, state, cstate):
            return sim.rollout(bird, state, controller, cstate, n_steps)

        _CHUNKS[key] = jax.jit(run)
    return _CHUNKS[key]


def simulate(
    bird,
    state,
    controller,
    cstate,
    seconds: float,
    controller_key=None,
    chunk_seconds: float = 2.0,
    progress: bool = True,
    desc: str = "flight",
):
    """Run ``controller`` for ``seconds`` of simulated time; returns (state, cstate, records).

    Records are NumPy arrays concatenated over chunks (see ``sim.rollout``). Raises
    ``sim.SimulationDiverged`` naming the time and reason if the state fails.
    """
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"seconds must be a positive finite number, got {seconds}")
    n_total = int(round(seconds / bird.dt))
    n_chunk = max(1, min(n_total, int(round(chunk_seconds / bird.dt))))
    fn = _chunk_fn(bird, controller_key or id(controller), controller, n_chunk)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(
            total=round(n_total * bird.dt, 3),
            unit="sim s",
            desc=desc,
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
        )
        bar.set_postfix_str("compiling (first chunk, ~10-20 s)")
    out = []
    done = 0
    while done < n_total:
        state, cstate, recs = fn(bird, state, cstate)
        recs = jax.tree.map(np.asarray, recs)
        take = min(n_chunk, n_total - done)
        out.append({k: v[:take] for k, v in recs.items()})
        done += take
        if bar is not None:
            bar.set_postfix_str("")
            bar.update(round(take * bird.dt, 3))
        if int(state.fail) != sim.OK:
            break
    if bar is not None:
        bar.close()
    records = {k: np.concatenate([o[k] for o in out]) for k in out[0]}
    sim.check(state, desc)
    return state, cstate, records


def hold_reference(z: float, psi: float = 0.0):
    """Reference of the free flight: constant altitude z (m) and heading psi (rad)."""

    def ref_fn(bird, state, rstate):
        ref = G.Reference(
            z=jnp.asarray(z, jnp.float32),
            psi=jnp.asarray(psi, jnp.float32),
            vz=jnp.asarray(0.0, jnp.float32),
        )
        return ref, rstate

    return ref_fn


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


def write_csv(path: str, cols: dict, fmt: str = "%.6g") -> None:
    keys = list(cols)
    data = np.column_stack([np.asarray(cols[k], float) for k in keys])
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys)
        for row in data:
            w.writerow([fmt % v for v in row])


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


def versions() -> dict:
    import mujoco

    out = {
        "python": platform.python_version(),
        "jax": jax.__version__,
        "mujoco": mujoco.__version__,
    }
    for mod in ("evosax", "optax", "numpy"):
        try:
            out[mod] = __import__(mod).__version__
        except Exception:  # pragma: no cover - optional
            pass
    out["machine"] = {"cpus": os.cpu_count(), "platform": platform.platform()}
    return out


def write_outputs(out_dir: str, bird, records, summary: dict) -> None:
    """trajectory.csv, record.npz, model.xml and summary.json into out_dir."""
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, "trajectory.csv"), trajectory_table(records, bird.dt))
    save_record(out_dir, records, bird.xml)
    with open(os.path.join(out_dir, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2, default=float)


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
    ref = hold_reference(bird.morph.perch_height, 0.0)
    ctrl = G.controller(ref, gains, eq5)
    t0 = time.time()
    state = sim.init(bird)
    _, _, records = simulate(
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
        "versions": versions(),
    }
    if out_dir:
        write_outputs(out_dir, bird, records, summary)
    return records, summary
