"""Simulation state, step and rollout: aero -> xfrc_applied -> MuJoCo rigid-body dynamics.

MuJoCo's rigid-body dynamics stand in for the paper's Eqs. (13)-(24). The only external forces are
gravity and the aerodynamics of ``aero.py``; the PD torques of ``control.py`` are internal (joint
actuators). Nothing here writes qpos/qvel except MuJoCo's integrator.

``step`` is MuJoCo's ``forward`` + ``euler`` split open (``Physics.dynamics``: the dense-tree
implementation of ``dynamics.py``, default, or MJX's own functions) so that the aerodynamics are
computed from the kinematics of the state the step starts from, exactly as C MuJoCo would see them with
``xfrc_applied`` set before ``mj_step`` (tests/test_replay.py replays records in C MuJoCo).

Pure functions; the caller jits and vmaps.
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_bird.physics import dynamics, pytree
from mjx_bird.physics.aero.paper import aero
from mjx_bird.physics.control import pd_torque
from mjx_bird.physics.failures import (  # noqa: F401  (read as ``sim.*``)
    CRASHES,
    FAIL_GROUND,
    FAIL_NAN,
    FAIL_QVEL,
    FAIL_REASON,
    OK,
    SimulationCrashed,
    SimulationDiverged,
    SimulationInterrupted,
    check,
    check_flight,
)
from mjx_bird.runtime import interrupts, timeline
from mjx_bird.runtime.executables import cached_jit, compiled, identity


@pytree.dataclass
class State:
    """Vehicle state: MJX data, wingbeat angle Theta (rad), the divergence flag and the wingbeat
    frequency.

    Theta advances by 2 pi f h per physics step of h = ``bird.dt`` (s), f = ``freq`` (Hz); a
    commanded frequency waits in ``freq_cmd`` (Hz) and becomes f at the next wingbeat boundary
    (the step where Theta wraps through 0). Both start at ``Physics.flap_frequency_hz``, which also
    sets h; None (a state built by hand) flies at that frequency.
    """

    data: mjx.Data
    theta: jax.Array  # wingbeat angle, rad, in [0, 2 pi)
    fail: jax.Array  # int32, first failure code (0 = fine)
    fail_time: jax.Array  # s, time of the first failure (nan if none)
    freq: jax.Array | None = None  # Hz, wingbeat frequency of the current wingbeat
    freq_cmd: jax.Array | None = None  # Hz, frequency of the next wingbeat
    # The unsteady aerodynamic model's state (``aero.unsteady.StripState``; None with "paper")
    aero: object | None = None

    @property
    def time(self):
        return self.data.time


def init(
    bird,
    qpos=None,
    qvel=None,
    theta: float = 0.0,
    time: float = 0.0,
    frequency=None,
    aero_state=None,
) -> State:
    """State at rest at the model's reference pose (the perch), or at the given qpos/qvel,
    wingbeat angle theta (rad), time (s) and wingbeat frequency (Hz; default
    ``Physics.flap_frequency_hz``). With the unsteady aerodynamic model, ``aero_state`` is its
    state (an ``aero.unsteady.StripState``, or its ``aero.vehicle.pack``ed array as a record
    holds it); default: the fully developed flow about the start state (``vehicle.initial_state``:
    at rest, no circulation).

    Raises ValueError for a qpos/qvel of the wrong shape or any non-finite input: a rollout from
    such a state would only report a NaN one step later.
    """
    # This process's first device: MJX's default, jax.devices()[0], is process 0's device in a
    # multi-process job (the same device in a single process).
    d = mjx.make_data(bird.mx, impl="jax", device=jax.local_devices()[0])
    for name, value, like in (("qpos", qpos, d.qpos), ("qvel", qvel, d.qvel)):
        if value is not None:
            _check_input(name, value, like.shape)
    _check_input("theta", theta, ())
    _check_input("time", time, ())
    f0 = bird.physics.flap_frequency_hz
    _check_input("frequency", f0 if frequency is None else frequency, ())
    # Inputs are placed like make_data's own arrays, so a jitted rollout sees one signature.
    if qpos is not None:
        d = d.replace(qpos=jax.device_put(jnp.asarray(qpos, d.qpos.dtype), d.qpos.sharding))
    if qvel is not None:
        d = d.replace(qvel=jax.device_put(jnp.asarray(qvel, d.qvel.dtype), d.qvel.sharding))
    if time:
        d = d.replace(time=jax.device_put(jnp.asarray(time, d.time.dtype), d.time.sharding))
    state = State(
        data=d,
        theta=jnp.asarray(theta, d.time.dtype),
        fail=jnp.asarray(OK, jnp.int32),
        fail_time=jnp.asarray(jnp.nan, d.time.dtype),
        freq=jnp.asarray(f0 if frequency is None else frequency, d.time.dtype),
        freq_cmd=jnp.asarray(f0 if frequency is None else frequency, d.time.dtype),
    )
    if bird.physics.aero == "unsteady":
        from mjx_bird.physics.aero import vehicle

        if aero_state is None:
            aero_state = vehicle.initial_state(bird, kinematics(bird, d))
        elif not hasattr(aero_state, "wagner"):
            aero_state = vehicle.unpack(aero_state)
        state = state.replace(aero=jax.tree.map(lambda x: jnp.asarray(x, d.time.dtype), aero_state))
    return state


def kinematics(bird, d):
    """``d`` after the position and velocity stages (what the aerodynamics read)."""
    if bird.physics.dynamics == "tree":
        return dynamics.velocity(bird.mx, dynamics.position(bird.mx, d))
    return mjx.fwd_velocity(bird.mx, mjx.fwd_position(bird.mx, d))


def _check_input(name: str, value, shape: tuple) -> None:
    if isinstance(value, jax.core.Tracer):
        return  # traced inside a caller's jit or vmap: its shape is checked by tracing
    a = np.asarray(value)
    if a.shape != tuple(shape):
        raise ValueError(f"sim.init: {name} must have shape {tuple(shape)}, got {a.shape}")
    if not np.issubdtype(a.dtype, np.number) or not np.all(np.isfinite(a)):
        raise ValueError(f"sim.init: {name} must be finite numbers")


def mass_centre(bird, d) -> jax.Array:
    """Mass centre of the whole vehicle (m), valid after fwd_position of this state."""
    return d.subtree_com[bird.trunk_id]


def mass_centre_of(bird, d) -> jax.Array:
    """Mass centre (m) of the state's qpos, computing the kinematics it needs."""
    if bird.physics.dynamics == "tree":
        d = dynamics.com_pos(bird.mx, dynamics.kinematics(bird.mx, d))
    else:
        d = mjx.com_pos(bird.mx, mjx.kinematics(bird.mx, d))
    return d.subtree_com[bird.trunk_id]


def _dynamics(bird, d, ctrl, aero_on: bool, air=None, aero_state=None):
    m = bird.mx
    tree = bird.physics.dynamics == "tree"
    d = d.replace(ctrl=ctrl)
    d = dynamics.position(m, d) if tree else mjx.fwd_position(m, d)
    d = dynamics.velocity(m, d) if tree else mjx.fwd_velocity(m, d)
    extra = {}
    if aero_on and bird.physics.aero == "unsteady":
        from mjx_bird.physics.aero import vehicle

        a, extra["aero_state"] = vehicle.aero(bird, d, aero_state, air=air)
        xfrc = a["xfrc"]
        if air is not None:
            extra["air_velocity"] = a["air_velocity"]
    elif aero_on:
        a = aero(bird, d) if air is None else aero(bird, d, air=air)
        xfrc = a["xfrc"]
        if air is not None:
            extra["air_velocity"] = a["air_velocity"]
    else:
        xfrc = jnp.zeros_like(d.xfrc_applied)
    d = d.replace(xfrc_applied=xfrc)
    d = mjx.fwd_actuation(m, d)
    com = mass_centre(bird, d)
    if tree:
        return dynamics.euler(m, d, bird.physics.solve), xfrc, com, extra
    d = mjx.fwd_acceleration(m, d)
    if d._impl.efc_J.size == 0:
        # No constraint rows (the flying model): qacc is the unconstrained acceleration.
        d = d.replace(qacc=d.qacc_smooth)
    else:
        # Contact (Physics.contact): fwd_position found the contacts and made their rows;
        # MJX's CG solve gives qacc and the contact forces (efc_force).
        d = mjx.solve(m, d)
    d = mjx.euler(m, d)
    return d, xfrc, com, extra


def step(
    bird,
    state: State,
    q_d: jax.Array,
    qd_dot: jax.Array,
    aero_on: bool = True,
    air=None,
    freq_cmd=None,
):
    """Advance one physics step under joint targets q_d (rad) and their rates (rad/s), in still
    air or in the ``airfield.Air`` ``air`` (which changes only the aerodynamics' relative air
    velocity). ``freq_cmd`` (Hz, None: keep the pending one) is the wingbeat frequency wanted
    from the next wingbeat boundary on (``wingbeat_advance``).

    Returns (new_state, info) with info = {ctrl (15,), xfrc (nbody, 6), com (3,)}: the torque and
    wrench applied during the step and the mass centre of the state the step started from; with
    ``air``, also ``air_velocity`` (9, 3) m/s, the wind at each surface centre; with
    ``Physics.contact``, also ``contact_force`` (N) and ``contact_dist`` (m) of the state the step
    started from (``contact.step_contact``).
    """
    d0 = state.data
    ctrl = pd_torque(bird, d0.qpos, d0.qvel, q_d, qd_dot)
    d, xfrc, com, extra = _dynamics(bird, d0, ctrl, aero_on, air, state.aero)
    new_aero = extra.pop("aero_state", state.aero)
    theta, freq, pending = wingbeat_advance(bird, state, freq_cmd)
    code = jnp.where(
        ~(jnp.all(jnp.isfinite(d.qpos)) & jnp.all(jnp.isfinite(d.qvel))),
        FAIL_NAN,
        jnp.where(
            jnp.max(jnp.abs(d.qvel)) > bird.physics.qvel_limit,
            FAIL_QVEL,
            jnp.where(com[2] < 0.0, FAIL_GROUND, OK),
        ),
    ).astype(jnp.int32)
    first = (state.fail == OK) & (code != OK)
    new = State(
        data=d,
        theta=theta,
        fail=jnp.where(state.fail == OK, code, state.fail),
        fail_time=jnp.where(first, d0.time, state.fail_time),
        freq=freq,
        freq_cmd=pending,
        aero=new_aero,
    )
    if bird.physics.contact:
        from mjx_bird.physics.contact import step_contact

        extra.update(step_contact(d))
    return new, {"ctrl": ctrl, "xfrc": xfrc, "com": com, **extra}


def wingbeat_advance(bird, state: State, freq_cmd=None):
    """Theta (rad), f and the pending frequency (Hz) after one step of h = ``bird.dt``.

    Theta' = (Theta + 2 pi f h) mod 2 pi; at f = f0 = ``Physics.flap_frequency_hz`` the
    increment is the constant 2 pi f0 h exactly. The step in which Theta wraps (Theta' < Theta:
    the wingbeat boundary, as the guidance sees it) is flown at the old f; from the next step on
    f = the pending command.
    """
    f0 = bird.physics.flap_frequency_hz
    dtheta0 = 2.0 * math.pi * f0 * bird.dt
    if state.freq is None:
        return jnp.mod(state.theta + dtheta0, 2.0 * jnp.pi), None, None
    # At f = f0 the fixed-frequency expression itself, bit for bit (a ratio f / f0 becomes
    # f x (1 / f0) in XLA, not 1 at f = f0; and a selected increment may round differently).
    theta = jnp.where(
        state.freq == f0,
        jnp.mod(state.theta + dtheta0, 2.0 * jnp.pi),
        jnp.mod(state.theta + (2.0 * math.pi * bird.dt) * state.freq, 2.0 * jnp.pi),
    )
    pending = state.freq_cmd if freq_cmd is None else jnp.asarray(freq_cmd, state.freq.dtype)
    freq = jnp.where(theta < state.theta, pending, state.freq)
    return theta, freq, pending


# A controller maps (bird, state, controller_state) -> ((q_d, qd_dot), controller_state), or to
# ((q_d, qd_dot, freq_cmd), controller_state) to command the wingbeat frequency (Hz) too; one
# with ``senses_air = True`` is also handed the ``airfield.Air`` (its own air-data probe reads it).
Controller = Callable


def rollout(
    bird,
    state: State,
    controller: Controller,
    ctrl_state,
    n_steps: int,
    aero_on: bool = True,
    record: bool = True,
    air=None,
):
    """``lax.scan`` of ``step`` under a controller for n_steps (static, an int >= 1), in the
    ``airfield.Air`` ``air`` (None: still air, today's program).

    Returns (final_state, final_ctrl_state, records). Records (if ``record``) hold, for every step
    k, the state the step started from (time, qpos, qvel, theta, com) and the ctrl and
    xfrc_applied applied during it, plus the joint targets; with ``air``, the ``air_velocity``
    (9, 3) at every surface; with contact, ``contact_force`` and ``contact_dist``; with a
    controller that commands the frequency, ``freq`` (Hz), the wingbeat frequency of the step.
    """

    if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 1:
        raise ValueError(f"rollout: n_steps must be an integer >= 1, got {n_steps!r}")
    n_steps = int(n_steps)

    def body(carry, _):
        s, cs = carry
        if air is not None and getattr(controller, "senses_air", False):
            out, cs = controller(bird, s, cs, air)
        else:
            out, cs = controller(bird, s, cs)
        q_d, qd_dot, *f_cmd = out
        s1, info = step(bird, s, q_d, qd_dot, aero_on, air, *f_cmd)
        rec = None
        if record:
            rec = {
                "time": s.data.time,
                "qpos": s.data.qpos,
                "qvel": s.data.qvel,
                "theta": s.theta,
                "com": info["com"],
                "ctrl": info["ctrl"],
                "xfrc_applied": info["xfrc"],
                "q_d": q_d,
            }
            for k in ("air_velocity", "contact_force", "contact_dist"):
                if k in info:
                    rec[k] = info[k]
            if f_cmd and s.freq is not None:
                rec["freq"] = s.freq
            if s.aero is not None:
                from mjx_bird.physics.aero.vehicle import pack

                rec["aero_state"] = pack(s.aero)
        return (s1, cs), rec

    (state, ctrl_state), recs = jax.lax.scan(body, (state, ctrl_state), None, length=n_steps)
    return state, ctrl_state, recs


def _chunk_fn(bird, controller_key, controller, n_steps):
    def make():
        def run(bird, state, cstate, air=None):
            return rollout(bird, state, controller, cstate, n_steps, air=air)

        return run

    return cached_jit(("sim.chunk", id(bird.mx), bird.physics, controller_key, n_steps), make)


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
    air=None,
):
    """Run ``controller`` for ``seconds`` of simulated time in jitted chunks of ``chunk_seconds``
    (one compile, an optional progress bar on stderr, no giant scan), in still air or in the
    ``airfield.Air`` ``air``; returns (state, cstate, records).

    The chunk's program is cached under the controller's own name (``executables.identity``: a
    frozen controller, such as ``guidance.controller``'s, is named by its settings, and its
    executable may be kept on disk); ``controller_key`` (a hashable value that determines the
    controller) names one that has none, such as a closure, which is otherwise compiled once
    per controller object and process.

    Records are NumPy arrays concatenated over chunks (see ``sim.rollout``). Raises
    ``sim.SimulationCrashed`` (with the records up to the crash) if the vehicle hits the ground,
    ``sim.SimulationDiverged`` naming the time and reason if the state fails otherwise.
    """
    if not (seconds > 0 and math.isfinite(seconds)):
        raise ValueError(f"seconds must be a positive finite number, got {seconds}")
    n_total = int(round(seconds / bird.dt))
    if n_total < 1:
        raise ValueError(f"seconds = {seconds:g} is shorter than one physics step ({bird.dt:g} s)")
    n_chunk = max(1, min(n_total, int(round(chunk_seconds / bird.dt))))

    program = _chunk_programs(bird, controller, controller_key)
    bar = _progress_bar(n_total * bird.dt, desc) if progress else None
    out = []
    done = 0
    try:
        while done < n_total:
            args = (bird, state, cstate) if air is None else (bird, state, cstate, air)
            # The last chunk, if shorter, is a program of its own length: the state returned is
            # the state at the end of the seconds asked for, never steps beyond them.
            take = min(n_chunk, n_total - done)
            fn, name = program(take)
            exe, _ = compiled(fn, {}, *args, name=name)
            timeline.note_once("first step starts")
            new_state, new_cstate, recs = interrupts.wait(exe(*args))
            recs = jax.tree.map(np.asarray, recs)
            # A chunk counts only once it is whole on the host: an interrupt before this line
            # leaves the records and the state of the previous chunk, consistent with each other.
            out.append(dict(recs))
            state, cstate = new_state, new_cstate
            done += take
            if bar is not None:
                bar.set_postfix_str("")
                bar.update(round(take * bird.dt, 3))
            if int(state.fail) != OK:
                break
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        records = concat_records(out) if out else None
        raise SimulationInterrupted(
            f"{desc} interrupted after {done * bird.dt:.2f} of {n_total * bird.dt:.2f} s",
            records,
            state,
            cstate,
        ) from None
    if bar is not None:
        bar.close()
    records = concat_records(out)
    check_flight(state, records, desc)
    return state, cstate, records


def _chunk_programs(bird, controller, controller_key):
    """``program(n)``: (the jitted chunk of ``n`` steps of ``controller``, its name for the disk
    store or None), made once per length."""
    programs = {}
    if controller_key is None:
        controller_key = identity(controller)

    def program(n):
        # A controller named by its key is the same program in every process: its executable
        # may be kept on disk (executables.compiled); an unnamed one is compiled by every process.
        if n not in programs:
            fn = _chunk_fn(bird, controller_key or id(controller), controller, n)
            programs[n] = (
                fn,
                None if controller_key is None else repr(("sim.chunk", controller_key, n)),
            )
        return programs[n]

    return program


def _progress_bar(seconds: float, desc: str):
    """A tqdm bar on stderr over ``seconds`` of simulated time, compiling until the first chunk."""
    from tqdm.auto import tqdm

    bar = tqdm(
        total=round(seconds, 3),
        unit="sim s",
        desc=desc,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
    )
    bar.set_postfix_str("compiling (first chunk, ~10-20 s)")
    return bar


def population_chunks(run_chunk, state, cstate, n_steps: int, chunk_steps: int, keep=None):
    """Advance a population (every leaf of ``state`` and ``cstate`` with a leading member axis)
    ``n_steps`` steps by ``run_chunk(n, state, cstate) -> (state, cstate, records)`` in chunks of
    ``chunk_steps`` (the last, if shorter, a program of its own length: no member flies past
    ``n_steps``), stopping early once every member has failed.

    Returns (records, state, cstate): the records named in ``keep`` (default all) as NumPy
    arrays (member, step, ...) concatenated over the chunks flown."""
    chunk_steps = max(1, min(n_steps, int(chunk_steps)))
    out, done = [], 0
    while done < n_steps:
        take = min(chunk_steps, n_steps - done)
        state, cstate, recs = run_chunk(take, state, cstate)
        out.append({k: np.asarray(v) for k, v in recs.items() if keep is None or k in keep})
        done += take
        if np.all(np.asarray(state.fail) != OK):
            break
    records = {k: np.concatenate([c[k] for c in out], axis=1) for k in out[0]}
    return records, state, cstate


def concat_records(chunks: list[dict]) -> dict:
    return {k: np.concatenate([c[k] for c in chunks]) for k in chunks[0]}
