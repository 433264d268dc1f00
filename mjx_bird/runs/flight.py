"""Flights: release from the perch, fly under the cosine generator and guidance, write results.

``fly`` is the free flight of Figs. 12-14 / 18a: released at rest from the perch, the vehicle dives
to flight speed, then flaps in continuous-vortex gait (or the vortex-ring gait of slow flight,
``cosine.gaits``) holding the perch altitude and heading. ``slowdown``: cruise, then slow down
and change gait.
"""

from __future__ import annotations

import time

import jax.numpy as jnp
import numpy as np

from mjx_bird.cosine import gaits
from mjx_bird.cosine import guidance as G
from mjx_bird.io import runinfo, writers
from mjx_bird.io.record import save_record
from mjx_bird.io.runfolder import RunFolder
from mjx_bird.physics import sim
from mjx_bird.physics.constants import NJOINT
from mjx_bird.physics.frames import euler_rpy
from mjx_bird.runtime import interrupts

#: Longest flight the command line runs, s (one hour).
MAX_SECONDS = 3600.0
#: Shortest flight, s: a record needs a few wingbeat degrees to be summarised.
MIN_SECONDS = 0.01
#: float32 values a record holds per physics step: time, qpos (7 + 15), qvel (6 + 15), ctrl (15),
#: xfrc_applied (11 bodies x 6), q_d (15), theta, com (3); record.RECORD_KEYS.
RECORD_FLOATS_PER_STEP = 1 + (7 + NJOINT) + (6 + NJOINT) + NJOINT + 11 * 6 + NJOINT + 1 + 3
#: Host memory a flight may use for its records before it needs ``force``: 4 GiB (the whole
#: record is held in memory, then written; about 2 h of flight at 1.5 Hz, 1 step per degree).
MAX_RECORD_BYTES = 4 * 2**30
#: Rough speed of one flight on one CPU core (steps/s), for the wall-time estimate only: a
#: tracked flight measured ~5,000 steps/s on a busy 2-core machine.
STEPS_PER_WALL_SECOND = 4000.0
#: Memory of one member of a batched population (its MJX state and the step's temporaries), for
#: a sweep's estimate: a sweep chunk of 4,096 members took 116 MiB more than one of 64 (29 KiB a
#: member; the 100,000 members a chunk or a GA population may have take about 3 GiB).
MEMBER_BYTES = 32 * 2**10


def plan(physics, seconds: float, force: bool = False) -> dict:
    """Steps, record memory (bytes) and a rough wall time (s) of a ``seconds`` flight; raises
    ValueError beyond ``MAX_RECORD_BYTES`` unless ``force``."""
    n = int(round(seconds / physics.timestep))
    nbytes = 4 * RECORD_FLOATS_PER_STEP * n
    est = {"steps": n, "record_bytes": nbytes, "wall_s": n / STEPS_PER_WALL_SECOND}
    if nbytes > MAX_RECORD_BYTES and not force:
        raise ValueError(
            f"{seconds:g} s at dt = {physics.timestep * 1e3:.3g} ms is {n:,} steps, whose record "
            f"needs {nbytes / 2**30:.1f} GiB of memory (limit {MAX_RECORD_BYTES / 2**30:.0f} GiB); "
            "shorten --seconds, lower --steps-per-degree, or pass --force"
        )
    return est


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
    from mjx_bird.physics.constants import JOINT_NAMES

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
    """The free-flight figures: altitude, speed and attitude after ``settle_s`` seconds (and the
    wingbeat frequency's range, where the record holds it)."""
    tab = trajectory_table(records, bird.dt)
    t = tab["t_s"]
    late = t >= settle_s
    if not late.any():
        late = np.ones_like(t, bool)
    speed = np.hypot(tab["vx_m_s"], tab["vy_m_s"])
    z0 = bird.morph.perch_height
    out = {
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
    if "freq" in records:  # a commanded wingbeat frequency (Hz)
        f = np.asarray(records["freq"])
        out["wingbeat_frequency_hz"] = {
            "min": float(f.min()),
            "max": float(f.max()),
            "min_after": float(f[late].min()),
            "max_after": float(f[late].max()),
            "mean_after": float(f[late].mean()),
            "changes": int(np.count_nonzero(np.diff(f))),
        }
    return out


def write_outputs(out, bird, records, summary: dict, finish: bool = True) -> RunFolder:
    """trajectory.csv, record.npz, model.xml and (if ``finish``) summary.json, with the list of
    files written, into ``out`` (a folder name or a checked ``RunFolder``)."""
    folder = out if isinstance(out, RunFolder) else RunFolder(out, summary["command"])
    writers.write_columns(folder.file("trajectory.csv"), trajectory_table(records, bird.dt))
    save_record(folder.dir, records, bird.xml)
    folder.file("record.npz")
    folder.file("model.xml")
    if finish:
        folder.finish(summary)
    return folder


def crashed_summary(e: sim.SimulationCrashed, summary: dict) -> dict:
    """``summary`` of a flight that crashed: ``crashed: true``, when, where and why."""
    return {
        **summary,
        "crashed": True,
        "crash": {
            "time_s": e.time,
            "place_m": list(e.place),
            "reason": e.reason,
            "message": str(e),
        },
    }


def interrupted_summary(e: sim.SimulationInterrupted, summary: dict) -> dict:
    """``summary`` marked partial: where the interrupted flight stopped."""
    t = e.records["time"]
    return {**summary, "partial": True, "simulated_s": float(t[-1] - t[0]), "interrupted": str(e)}


def fly(
    bird,
    seconds: float = 60.0,
    gains: G.GuidanceGains | None = None,
    eq5: str = "range",
    out_dir: str | RunFolder | None = None,
    progress: bool = True,
    air=None,
    frequency: float | None = None,
    gait: str = "continuous",
    speed: float | None = None,
) -> tuple[dict, dict]:
    """Free flight from rest at the perch, in still air or in the ``wind.AirSpec`` ``air``, at
    the wingbeat frequency ``frequency`` (Hz; None: ``Physics.flap_frequency_hz``, which sets the
    physics step either way; ``cosine.frequency``); returns (records, summary) and writes out_dir.

    ``gait``: ``continuous`` (the default guidance) or ``vortex_ring`` (the slow-flight gait from
    the release on, with the speed reference ``speed``, default ``gaits.VORTEX_RING_V_REF``,
    through the guidance's gait switch; the range-preserving Eq. 5).

    On Ctrl-C the flight simulated so far is written to out_dir as a partial record (summary
    ``partial: true``) and ``sim.SimulationInterrupted`` is raised again. A crash (the ground)
    writes the flight up to it (summary ``crashed: true``, ``crash``: time, place, reason) and
    raises ``sim.SimulationCrashed`` again.
    """
    gains = gains or G.GuidanceGains()
    if gait not in gaits.GAITS:
        raise ValueError(f"gait must be one of {gaits.GAITS}, got {gait!r}")
    ref = G.hold_reference(bird.morph.perch_height, 0.0)
    switch = None
    if gait == "vortex_ring":
        switch = G.vortex_ring_switch(bird)
        gains = gains.replace(v_ref=gaits.VORTEX_RING_V_REF if speed is None else float(speed))
    elif speed is not None:
        gains = gains.replace(v_ref=float(speed))
    ctrl, frequency = G.frequency_controller(
        bird, G.controller(ref, gains, eq5, switch), gains, frequency
    )
    cstate = G.init_controller(switch, 1.0)
    return _run_flight(
        bird, ctrl, cstate, seconds, "fly", out_dir, progress, air, eq5, gains, gait, frequency
    )


def _run_flight(
    bird,
    ctrl,
    cstate,
    seconds,
    cmd,
    out_dir,
    progress,
    air,
    eq5,
    gains,
    gait,
    frequency=None,
    extra=None,
):
    """Simulate and summarise a flight (``extra(records)``: more summary entries), write it."""
    t0 = time.time()
    state = sim.init(bird, frequency=frequency)
    try:
        _, _, records = sim.simulate(
            bird,
            state,
            ctrl,
            cstate,
            seconds,
            progress=progress,
            desc=cmd,
            air=None if air is None else air.air(),
        )
    except sim.SimulationInterrupted as e:
        if out_dir and e.records is not None:
            with interrupts.saving():  # a second Ctrl-C waits for it (runtime.interrupts)
                summary = _fly_summary(
                    bird, e.records, seconds, eq5, gains, t0, air, gait, cmd, frequency
                )
                summary = interrupted_summary(e, summary)
                write_outputs(out_dir, bird, e.records, summary)
        raise
    except sim.SimulationCrashed as e:
        if out_dir and e.records is not None:
            summary = _fly_summary(
                bird, e.records, seconds, eq5, gains, t0, air, gait, cmd, frequency
            )
            write_outputs(out_dir, bird, e.records, crashed_summary(e, summary))
        raise
    summary = _fly_summary(bird, records, seconds, eq5, gains, t0, air, gait, cmd, frequency)
    if extra is not None:
        summary.update(extra(records))
    if out_dir:
        write_outputs(out_dir, bird, records, summary)
    return records, summary


def slowdown(
    bird,
    cruise_s: float = 30.0,
    ramp_s: float = 10.0,
    hold_s: float = 20.0,
    speed: float | None = None,
    out_dir: str | RunFolder | None = None,
    progress: bool = True,
) -> tuple[dict, dict]:
    """The slow-down: released from the perch, cruise in the continuous gait at the default speed
    reference for ``cruise_s``, then the reference ramps down linearly over ``ramp_s`` to
    ``speed`` (default ``gaits.VORTEX_RING_V_REF``; the guidance changes gait on the way, over
    one wingbeat) and is held for ``hold_s``. The summary's ``slowdown`` holds the height and speed
    at the start of the ramp and at the end, the height lost (start - lowest point after it) and
    when the gait changed."""
    gains = G.GuidanceGains()
    v1 = gaits.VORTEX_RING_V_REF if speed is None else float(speed)
    z0 = bird.morph.perch_height
    ref = G.slowdown_reference(z0, cruise_s, ramp_s, gains.v_ref, v1)
    switch = G.vortex_ring_switch(bird)
    ctrl = G.controller(ref, gains, "range", switch)
    seconds = cruise_s + ramp_s + hold_s

    def extra(records):
        return {"slowdown": slowdown_summary(bird, records, cruise_s, ramp_s, gains.v_ref, v1)}

    return _run_flight(
        bird,
        ctrl,
        G.init_controller(switch),
        seconds,
        "slowdown",
        out_dir,
        progress,
        None,
        "range",
        gains,
        "continuous -> vortex_ring",
        extra=extra,
    )


def slowdown_summary(bird, records, t_start: float, ramp_s: float, v0: float, v1: float) -> dict:
    """Height (m) and speed (m/s, mean over the wingbeat before) at the start of the slow-down and
    at the end of the flight, the lowest point after the start, the height lost, and the time the
    q_d first left the continuous gait (the switch's wingbeat)."""
    tab = trajectory_table(records, bird.dt)
    t, z = tab["t_s"], tab["z_m"]
    speed = np.hypot(tab["vx_m_s"], tab["vy_m_s"])
    beat = 1.0 / bird.physics.flap_frequency_hz
    i0 = int(np.searchsorted(t, t_start))
    after = slice(i0, None)

    def beat_mean(x, i):
        return float(x[max(0, i - int(round(beat / bird.dt))) : i + 1].mean())

    z_start, z_end = beat_mean(z, i0), beat_mean(z, len(t) - 1)
    i_min = i0 + int(np.argmin(z[after]))
    return {
        "start_s": t_start,
        "ramp_s": ramp_s,
        "v_ref_from_m_s": v0,
        "v_ref_to_m_s": v1,
        "z_start_m": z_start,
        "z_end_m": z_end,
        "z_min_after_start_m": float(z[i_min]),
        "t_z_min_s": float(t[i_min]),
        "height_lost_m": z_start - float(z[i_min]),
        "height_change_end_m": z_end - z_start,
        "speed_start_m_s": beat_mean(speed, i0),
        "speed_end_m_s": beat_mean(speed, len(t) - 1),
        "switch_v_ref_m_s": gaits.SWITCH_V_ON,
        # v_ref crosses SWITCH_V_ON here; the blend starts at the next wingbeat boundary
        "v_ref_at_switch_s": t_start + ramp_s * (v0 - gaits.SWITCH_V_ON) / (v0 - v1),
    }


def air_summary(air) -> dict | None:
    """The ``summary.json`` entry of a ``wind.AirSpec`` (None: still air)."""
    return None if air is None else air.to_dict()


def _fly_summary(
    bird, records, seconds, eq5, gains, t0, air=None, gait="continuous", cmd="fly", frequency=None
) -> dict:
    wall = time.time() - t0
    return {
        "command": cmd,
        "settings": {
            "seconds": seconds,
            "eq5": eq5,
            "gait": gait,
            "morphology": bird.morph.name,
            "flap_frequency_hz": bird.physics.flap_frequency_hz,
            "wingbeat_frequency_hz": bird.physics.flap_frequency_hz
            if frequency is None
            else float(frequency),
            "steps_per_degree": bird.physics.steps_per_degree,
            "aero": bird.physics.aero,
            "air": air_summary(air),
        },
        "gains": {k: float(v) for k, v in gains.__dict__.items()},
        **(
            {}
            if gait == "continuous"
            else {
                "vortex_ring_gains": dict(gaits.VORTEX_RING_GAINS),
                "gait_switch_m_s": [gaits.SWITCH_V_ON, gaits.SWITCH_V_OFF],
            }
        ),
        "flight": flight_summary(bird, records),
        "wall_time_s": wall,
        "sim_seconds_per_wall_second": seconds / wall,
        "versions": runinfo.versions(),
    }
