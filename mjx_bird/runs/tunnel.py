"""A wind tunnel: the trunk held at a fixed attitude in a uniform stream, the wings moved
kinematically, the aerodynamic forces measured step by step.

This is the one place where the motion is prescribed: no dynamics are integrated, nothing here is
a flight, and no flight record is written. By default both shoulders' dihedral flaps
a(t) = A sin(2 pi f t) (wings up for a > 0), every other joint at 0; or any joint-angle history
(``kinematics``: a table of time and joint angles, e.g. taken from a recorded flight), its rates
by central differences. The trunk's nose is up by ``alpha`` against a stream of ``speed`` along
the world's -x; lift is the force along +z (normal to the stream, up), thrust along +x (against
the stream), side along +y. The aerodynamic model is the bird's (``Physics.aero``); with the
unsteady model its state starts from the developed flow about the first instant and is carried
through the steps, so the first cycle holds the start-up and the summary is taken over the last.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_bird.physics.constants import JOINT_NAMES, SURFACES

#: The parts a tunnel run reports: the 9 surfaces, and with the unsteady model the trunk's
#: carry-through strip and its parasite drag.
WING_SURFACES = tuple(s for s in SURFACES if s != "tail")


def flap_kinematics(
    amplitude_deg: float, frequency_hz: float, times
) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles (T, 15) rad and rates (T, 15) rad/s: both arm dihedrals A sin(2 pi f t)."""
    t = np.asarray(times, float)
    a = math.radians(amplitude_deg)
    w = 2 * math.pi * frequency_hz
    q = np.zeros((len(t), len(JOINT_NAMES)))
    qd = np.zeros_like(q)
    for side in ("r", "l"):
        j = JOINT_NAMES.index(f"{side}_arm_dihedral")
        q[:, j] = a * np.sin(w * t)
        qd[:, j] = a * w * np.cos(w * t)
    return q, qd


def table_kinematics(table: dict, times) -> tuple[np.ndarray, np.ndarray]:
    """Joint angles and rates at ``times`` from a table: ``time_s`` (increasing) and any of the
    joint names (rad; a joint not named stays at 0), linearly interpolated, held past its ends;
    rates by central differences of the interpolant."""
    t_tab = np.asarray(table["time_s"], float)
    t = np.asarray(times, float)
    h = 1e-4
    q = np.zeros((len(t), len(JOINT_NAMES)))
    qd = np.zeros_like(q)
    for j, name in enumerate(JOINT_NAMES):
        if name in table:
            v = np.asarray(table[name], float)
            q[:, j] = np.interp(t, t_tab, v)
            qd[:, j] = (np.interp(t + h, t_tab, v) - np.interp(t - h, t_tab, v)) / (2 * h)
    return q, qd


def _pose(bird, alpha_deg: float, q, qd):
    """qpos, qvel (T, nq / nv): the trunk at the origin, nose up by alpha, joints q / qd."""
    T = q.shape[0]
    qpos = np.tile(np.asarray(bird.mx.qpos0, float), (T, 1))
    qvel = np.zeros((T, bird.mx.nv))
    half = -0.5 * math.radians(alpha_deg)  # a turn about +y by -alpha lifts the nose
    qpos[:, :7] = [0.0, 0.0, 0.0, math.cos(half), 0.0, math.sin(half), 0.0]
    qpos[:, list(bird.qpos_adr)] = q
    qvel[:, list(bird.dof_adr)] = qd
    return qpos.astype(np.float32), qvel.astype(np.float32)


def _forces_fn(bird, inviscid: bool, n: int):
    """jit: (qpos, qvel) per step, wind (3,) -> per part forces (n, P, 3) N."""
    from mjx_bird.runtime.executables import cached_jit

    def make():
        unsteady = bird.physics.aero == "unsteady"
        if unsteady:
            from mjx_bird.physics.aero import vehicle

            config = vehicle.config_of(bird, inviscid)
            site = np.asarray(vehicle.layout(bird).site)
            n_part = len(SURFACES) + 1  # the 9 surfaces and the carry-through strip
            part = jnp.asarray(np.where(site < 0, len(SURFACES), site))
        else:
            from mjx_bird.physics.aero import paper

        def kin(qpos, qvel):
            d = mjx.make_data(bird.mx).replace(qpos=qpos, qvel=qvel)
            return mjx.fwd_velocity(bird.mx, mjx.fwd_position(bird.mx, d))

        def run(qpos, qvel, wind):
            if not unsteady:

                def one(x):
                    a = paper.aero(bird, kin(*x), wind=wind)
                    return a["lift"] + a["drag"]

                return jax.lax.map(one, (qpos, qvel))
            state0 = vehicle.initial_state(bird, kin(qpos[0], qvel[0]), wind=wind, config=config)

            def body(state, x):
                out, new = vehicle.aero(bird, kin(*x), state, wind=wind, config=config)
                per = jax.ops.segment_sum(out["force"], part, num_segments=n_part)
                return new, jnp.concatenate([per, out["trunk_drag"][None]])

            _, forces = jax.lax.scan(body, state0, (qpos, qvel))
            return forces

        return run

    return cached_jit(("tunnel", id(bird.mx), bird.physics, inviscid, n), make)


def part_names(aero: str) -> tuple[str, ...]:
    """The parts whose forces a tunnel run reports, in ``forces``' order."""
    return SURFACES + (("carry_through", "trunk_drag") if aero == "unsteady" else ())


def run(
    bird,
    speed: float,
    alpha_deg: float,
    frequency_hz: float,
    amplitude_deg: float = 0.0,
    cycles: int = 3,
    kinematics: dict | None = None,
    inviscid: bool = False,
) -> dict:
    """Measure the forces over ``cycles`` wingbeats of ``frequency_hz`` at the bird's time step.

    Returns ``time`` (T,) s, ``phase_deg`` (T,), ``dihedral_deg`` (T,) (the right arm's),
    ``forces`` (T, P, 3) N per part (``part_names``) and ``parts``, and ``summary``
    (``summarize``). ``inviscid`` (unsteady model only): attached, inviscid flow, no profile or
    body drag (``vehicle.config_of``), the terms a vortex-lattice solver has.
    """
    period = 1.0 / frequency_hz
    n = int(round(cycles * period / bird.dt))
    t = np.arange(n) * bird.dt
    if kinematics is None:
        q, qd = flap_kinematics(amplitude_deg, frequency_hz, t)
    else:
        q, qd = table_kinematics(kinematics, t)
    qpos, qvel = _pose(bird, alpha_deg, q, qd)
    wind = jnp.asarray([-speed, 0.0, 0.0], jnp.float32)
    fn = _forces_fn(bird, bool(inviscid), n)
    forces = np.asarray(fn(jnp.asarray(qpos), jnp.asarray(qvel), wind), float)
    phase = 360.0 * ((t * frequency_hz) % 1.0)
    res = {
        "time": t,
        "phase_deg": phase,
        "dihedral_deg": np.degrees(q[:, JOINT_NAMES.index("r_arm_dihedral")]),
        "forces": forces,
        "parts": part_names(bird.physics.aero),
        "inviscid": bool(inviscid) and bird.physics.aero == "unsteady",
    }
    res["summary"] = summarize(res, frequency_hz, speed, bird.dt)
    return res


def _loads(f):
    """Lift (+z), thrust (+x) and side (+y) of force(s) f (..., 3)."""
    return f[..., 2], f[..., 0], f[..., 1]


def summarize(
    res: dict, frequency_hz: float, speed: float, dt: float, c_ref: float = 0.236
) -> dict:
    """Over the last whole cycle: cycle-mean lift and thrust, lift amplitude (half peak to peak),
    phase of peak lift, for the whole vehicle (``total``) and for the wings (``wing``: the 8 wing
    surfaces and, with the unsteady model, the carry-through strip; no tail, no body drag), and
    the reduced frequency k = pi f c / U (c = S / b = 0.236 m, the vehicle's mean chord)."""
    per = int(round(1.0 / frequency_hz / dt))
    sl = slice(len(res["time"]) - per, None)
    parts = res["parts"]
    wing = [i for i, p in enumerate(parts) if p in WING_SURFACES or p == "carry_through"]
    out = {
        "reduced_frequency_k": math.pi * frequency_hz * c_ref / speed,
        "cycle_s": [float(res["time"][sl][0]), float(res["time"][sl][-1])],
    }
    for name, idx in (("total", slice(None)), ("wing", wing)):
        f = res["forces"][sl][:, idx].sum(axis=1)
        lift, thrust, side = _loads(f)
        out[name] = {
            "mean_lift_N": float(lift.mean()),
            "lift_amplitude_N": float((lift.max() - lift.min()) / 2),
            "peak_lift_phase_deg": float(res["phase_deg"][sl][int(np.argmax(lift))]),
            "mean_thrust_N": float(thrust.mean()),
            "mean_side_N": float(side.mean()),
        }
    return out


def force_rows(res: dict):
    """(header, rows) of ``forces.csv``: per step time, phase, dihedral, the totals and every
    part's lift, thrust and side force."""
    parts = res["parts"]
    header = ["time_s", "phase_deg", "dihedral_deg", "lift_N", "thrust_N", "side_N"]
    for p in parts:
        header += [f"{p}_lift_N", f"{p}_thrust_N", f"{p}_side_N"]
    total = res["forces"].sum(axis=1)
    rows = []
    for k in range(len(res["time"])):
        lift, thrust, side = _loads(total[k])
        row = [res["time"][k], res["phase_deg"][k], res["dihedral_deg"][k], lift, thrust, side]
        for i in range(len(parts)):
            lift, thrust, side = _loads(res["forces"][k, i])
            row += [lift, thrust, side]
        rows.append([f"{v:.6g}" for v in row])
    return header, rows


#: Largest kinematics table read, bytes (about 100k rows of 16 columns).
MAX_KINEMATICS_BYTES = 16 * 2**20


def load_kinematics(path: str) -> dict:
    """A joint-angle history from CSV: header ``time_s`` and any of the 15 joint names
    (``constants.JOINT_NAMES``), angles in rad, times strictly increasing, >= 2 rows; validated,
    every error one line naming the file, the row and the column."""
    import csv
    import os
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"--kinematics {path!r} does not exist") from None
    if not stat.S_ISREG(st.st_mode):
        raise ValueError(f"--kinematics {path!r} is not a regular file")
    if st.st_size > MAX_KINEMATICS_BYTES:
        raise ValueError(
            f"--kinematics {path}: {st.st_size / 2**20:.1f} MiB, more than "
            f"{MAX_KINEMATICS_BYTES / 2**20:.0f} MiB"
        )
    try:
        with open(path, newline="", encoding="utf-8-sig") as f:
            rows = list(csv.reader(f))
    except UnicodeDecodeError as e:
        raise ValueError(f"--kinematics {path}: not a UTF-8 text file (byte {e.start})") from None
    except csv.Error as e:
        raise ValueError(f"--kinematics {path}: not a CSV file ({e})") from None
    if not rows:
        raise ValueError(f"--kinematics {path}: empty; expected a header time_s,<joint names>")
    header = [h.strip() for h in rows[0]]
    if "time_s" not in header:
        raise ValueError(f"--kinematics {path}: no time_s column in the header {header}")
    unknown = [h for h in header if h != "time_s" and h not in JOINT_NAMES]
    if unknown:
        raise ValueError(
            f"--kinematics {path}: unknown column(s) {unknown}; allowed: time_s and the joint "
            f"names {', '.join(JOINT_NAMES)}"
        )
    dup = sorted({h for h in header if header.count(h) > 1})
    if dup:
        raise ValueError(f"--kinematics {path}: duplicate column(s) {dup}")
    cols = {h: [] for h in header}
    for r, row in enumerate(rows[1:], start=1):
        if not any(cell.strip() for cell in row):
            continue
        if len(row) != len(header):
            raise ValueError(
                f"--kinematics {path}: row {r} has {len(row)} fields, expected {len(header)}"
            )
        for h, cell in zip(header, row):
            text = cell.strip()
            try:
                if "_" in text:
                    raise ValueError
                v = float(text)
            except ValueError:
                raise ValueError(
                    f"--kinematics {path}: row {r} column {h} = {cell!r} is not a number"
                ) from None
            bound = 3600.0 if h == "time_s" else math.pi
            if not (math.isfinite(v) and abs(v) <= bound):
                raise ValueError(
                    f"--kinematics {path}: row {r} column {h} = {cell} outside [-{bound:g}, {bound:g}]"
                    + (" s" if h == "time_s" else " rad")
                )
            cols[h].append(v)
    t = np.asarray(cols["time_s"])
    if len(t) < 2:
        raise ValueError(f"--kinematics {path}: {len(t)} row(s); at least 2 are needed")
    if not np.all(np.diff(t) > 0):
        r = int(np.argmax(np.diff(t) <= 0)) + 2
        raise ValueError(f"--kinematics {path}: time_s must increase strictly (row {r})")
    return {h: np.asarray(v) for h, v in cols.items()}
