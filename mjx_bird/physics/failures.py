"""How a simulation fails and how it says so: the failure codes of ``sim.State.fail``
(``FAIL_REASON``; ``CRASHES`` the outcomes of the flight), the exceptions (``SimulationDiverged``,
``SimulationCrashed``, ``SimulationInterrupted``) and the checks that raise them from a state
(``check``) or a single flight with its records (``check_flight``). All are read as ``sim.*``.
"""

from __future__ import annotations

import math

import numpy as np

# Failure codes of sim.State.fail
OK, FAIL_NAN, FAIL_QVEL, FAIL_GROUND = 0, 1, 2, 3
FAIL_REASON = {
    FAIL_NAN: "a NaN or inf appeared in the state",
    FAIL_QVEL: "|qvel| exceeded Physics.qvel_limit",
    FAIL_GROUND: "the mass centre went below the ground (z < 0)",
}


#: Failures that are outcomes of the flight (the vehicle hit the ground), not numerical faults:
#: ``SimulationCrashed``, whose message gives no numerical advice.
CRASHES = (FAIL_GROUND,)


class SimulationDiverged(RuntimeError):
    """Raised by ``check`` when a rollout diverged (NaN or inf, runaway velocities) or, as
    ``SimulationCrashed``, crashed. From a single flight (``check_flight``), ``records`` hold
    every step up to and including the first one at or after the failure's ``time`` (s),
    ``place`` (x, y, z m) is the mass centre of the last of them and ``reason`` says why; all
    None from a batch."""

    def __init__(self, message: str, records=None, time=None, place=None, reason=None):
        super().__init__(message)
        self.records, self.time, self.place, self.reason = records, time, place, reason


class SimulationCrashed(SimulationDiverged):
    """The vehicle crashed (``CRASHES``: its mass centre went below the ground): an outcome of
    the flight, not a numerical fault. ``time`` (s) and ``place`` (x, y, z m: the mass centre
    at the first step found below the ground) say when and where, ``reason`` why; from a single
    flight (``check_flight``), ``records`` hold every step up to and including that one (None
    from a batch)."""


class SimulationInterrupted(KeyboardInterrupt):
    """Raised by ``simulate`` on Ctrl-C (or a SIGTERM turned into one): carries what was
    simulated before it, whole chunks only, as ``records`` (None if no chunk had finished),
    ``state`` and ``cstate``."""

    def __init__(self, message: str, records=None, state=None, cstate=None):
        super().__init__(message)
        self.records, self.state, self.cstate = records, state, cstate


def check(state, what: str = "simulation") -> None:
    """Raise SimulationDiverged (with time and reason) if the state or any batch member failed,
    or if its qpos/qvel hold a NaN or inf (a state that never stepped has no failure code)."""
    fail = np.asarray(state.fail)
    if np.all(fail == OK):
        finite = (
            np.isfinite(np.asarray(state.data.qpos)).all()
            & np.isfinite(np.asarray(state.data.qvel)).all()
        )
        if not finite:
            raise SimulationDiverged(f"{what}: {FAIL_REASON[FAIL_NAN]} (qpos/qvel not finite)")
        return
    idx = np.argwhere(fail != OK)
    first = tuple(int(i) for i in idx[0]) if fail.ndim else ()
    code = int(fail[first]) if fail.ndim else int(fail)
    t = float(np.asarray(state.fail_time)[first]) if fail.ndim else float(state.fail_time)
    member = f" (batch member {first})" if fail.ndim else ""
    n_failed = f"{int(np.sum(fail != OK))} of {fail.size} runs failed"
    if code in CRASHES:
        raise SimulationCrashed(
            f"{what} crashed at t = {t:.4f} s{member}: {FAIL_REASON[code]}; {n_failed}",
            time=t,
            reason=FAIL_REASON[code],
        )
    raise SimulationDiverged(
        f"{what} diverged at t = {t:.4f} s{member}: {FAIL_REASON.get(code, code)}. "
        "Check the joint gains, the timestep (Physics.steps_per_degree) and the command; "
        f"{n_failed}."
    )


def check_flight(state, records: dict, what: str = "flight") -> None:
    """``check`` of a single flight with its records: a crash raises ``SimulationCrashed``
    carrying the records up to it (every step up to the first one whose state is below the
    ground, that one included), its time, place and reason; a numerical fault
    ``SimulationDiverged``, carrying the records up to it in the same way."""
    code = int(np.asarray(state.fail))
    if code == OK:
        check(state, what)
        return
    t = float(state.fail_time)
    time = np.asarray(records["time"])
    n = max(min(2, len(time)), int(np.searchsorted(time, t, side="right")))
    kept = {k: v[:n] for k, v in records.items()}
    com = kept.get("com")
    place = (math.nan,) * 3 if com is None or not len(com) else tuple(float(x) for x in com[-1])
    if code not in CRASHES:
        try:
            check(state, what)
        except SimulationDiverged as e:
            raise SimulationDiverged(
                str(e), records=kept, time=t, place=place, reason=FAIL_REASON.get(code)
            ) from None
    raise SimulationCrashed(
        f"{what} crashed at t = {t:.2f} s at x = {place[0]:.1f} m, y = {place[1]:.1f} m: "
        f"{FAIL_REASON[code]}",
        records=kept,
        time=t,
        place=place,
        reason=FAIL_REASON[code],
    )
