"""The paper's reference for the GA: a recorded cosine flight (Sec. 5.3.1, "the positions reached
by the robot shown in Fig. 18").

``from_record`` takes a ``record.npz`` of ``mjx-bird fly`` or ``mjx-bird track`` and returns what
the search may see: the vehicle's state at the first degree boundary at or after a start time,
and the mass centre the recorded flight reached after every degree from there. Nothing else of
the record (joint targets, controls, aerodynamic wrenches, guidance) reaches the search.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

from mjx_bird.physics import sim

#: MjModel fields that must agree for a record to be of this vehicle (sizes, inertia, joints,
#: actuators, timestep).
_MODEL_FIELDS = (
    "body_mass",
    "body_inertia",
    "body_pos",
    "jnt_range",
    "dof_damping",
    "actuator_gear",
    "geom_size",
)
_SIZES = ("nq", "nv", "nu", "nbody", "njnt", "ngeom")


@dataclasses.dataclass(frozen=True)
class RecordReference:
    """A recorded flight as the GA's reference.

    start: the recorded state at step ``start_step`` (a degree boundary); desired (m, 3) m: the
    recorded mass centre after each following degree, to the end of the record; times (m,) s:
    the recorded time then; start_step: its index in the record; source: the record's path.
    """

    start: sim.State
    desired: np.ndarray
    times: np.ndarray
    start_step: int
    source: str

    def degrees_available(self) -> int:
        return len(self.desired)


def check_same_model(bird, mj: mujoco.MjModel, source: str) -> None:
    """Raise ValueError if the record's model is not this vehicle (sizes, masses, joint ranges,
    actuators, timestep)."""
    ours = mujoco.MjModel.from_xml_string(bird.xml)
    for name in _SIZES:
        if getattr(mj, name) != getattr(ours, name):
            raise ValueError(
                f"{source} was flown with another model ({name} {getattr(mj, name)}, this "
                f"vehicle has {getattr(ours, name)}); record a flight of this vehicle"
            )
    if not np.isclose(mj.opt.timestep, ours.opt.timestep, rtol=1e-9):
        raise ValueError(
            f"{source} was flown with timestep {mj.opt.timestep:.6g} s, this vehicle uses "
            f"{ours.opt.timestep:.6g} s (another flapping frequency or --steps-per-degree)"
        )
    for name in _MODEL_FIELDS:
        a, b = np.asarray(getattr(mj, name)), np.asarray(getattr(ours, name))
        if a.shape != b.shape or not np.allclose(a, b, rtol=1e-6, atol=1e-9):
            raise ValueError(
                f"{source} was flown with another model ({name} differs); record a flight of "
                "this vehicle"
            )


#: Where a reference may start: any degree boundary, or only where a wingbeat begins.
ALIGNMENTS = ("degree", "wingbeat")


def start_step(times, start_time: float, steps_per_degree: int, dt: float, align: str):
    """(step of a record whose ``times`` (s) a reference starts at, whole degrees after it):
    the first degree boundary, or wingbeat start (``align``), at or after ``start_time``.
    ValueError where ``start_time`` is outside the record."""
    t, spd = np.asarray(times, float), int(steps_per_degree)
    if not (np.isfinite(start_time) and t[0] - 1e-9 <= start_time <= t[-1]):
        raise ValueError(
            f"start time must be within the record, [{t[0]:.4f}, {t[-1]:.4f}] s; got {start_time}"
        )
    # Every flight starts on a degree boundary (Theta = 0 at step 0) with whole steps per degree.
    k = int(np.searchsorted(t, start_time - 0.5 * dt))
    k += (-k) % (spd * (360 if align == "wingbeat" else 1))
    return k, max(0, (len(t) - 1 - k) // spd)


def from_record(
    bird,
    rec: dict,
    mj: mujoco.MjModel,
    start_time: float,
    n_degrees: int,
    source: str = "record",
    align: str = "degree",
) -> RecordReference:
    """The reference that starts at the first degree boundary (``align="wingbeat"``: the first
    wingbeat's start, Theta = 0) at or after ``start_time`` (s).

    ``rec``/``mj``: a loaded record and its model (``record.load_record``). Raises ValueError if
    the record is of another model, was flown on another aerodynamic model (the unsteady one's
    start holds the recorded ``aero_state``) or at another wingbeat frequency (``freq``), if
    ``start_time`` is outside it, or if it ends before ``n_degrees`` degrees after the start.
    """
    if align not in ALIGNMENTS:
        raise ValueError(f"align must be one of {', '.join(ALIGNMENTS)}, got {align!r}")
    check_same_model(bird, mj, source)
    t, spd = np.asarray(rec["time"], float), bird.physics.steps_per_degree
    k, available = start_step(t, start_time, spd, bird.dt, align)
    if available < n_degrees:
        raise ValueError(
            f"{source} ends at t = {t[-1]:.3f} s: {available} degrees ({available / 360:.2f} "
            f"wingbeats) after t = {t[min(k, len(t) - 1)]:.3f} s, fewer than the "
            f"{n_degrees} ({n_degrees / 360:.2f} wingbeats) asked for"
        )
    for name in ("qpos", "qvel", "theta", "com"):
        if name not in rec:
            raise ValueError(f"{source} lacks {name!r}: not a flight record of this project")
    f0 = bird.physics.flap_frequency_hz
    if "freq" in rec and np.any(np.asarray(rec["freq"]) != np.float32(f0)):
        f = np.asarray(rec["freq"])
        raise ValueError(
            f"{source} was flown at wingbeat frequencies {f.min():.3f}-{f.max():.3f} Hz; the GA "
            f"steps whole degrees at the physics' own {f0:g} Hz: give a record flown at it"
        )
    idx = k + spd * np.arange(1, available + 1)
    if not np.all(np.isfinite(rec["com"][k : idx[-1] + 1])):
        raise ValueError(f"{source} holds non-finite positions after t = {t[k]:.3f} s")
    flown = "unsteady" if "aero_state" in rec else "paper"
    if flown != bird.physics.aero:
        raise ValueError(
            f"{source} was flown on the {flown} aerodynamic model, this vehicle flies the "
            f"{bird.physics.aero} one; trace a record on the model that flew it"
        )
    start = sim.init(
        bird,
        qpos=rec["qpos"][k],
        qvel=rec["qvel"][k],
        theta=float(rec["theta"][k]),
        time=t[k],
        aero_state=rec["aero_state"][k] if flown == "unsteady" else None,
    )
    return RecordReference(
        start=start,
        desired=np.asarray(rec["com"][idx], np.float32),
        times=np.asarray(t[idx], np.float32),
        start_step=k,
        source=source,
    )
