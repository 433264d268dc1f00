"""Power and energy of a flight record (NumPy + C MuJoCo): where the work of a wingbeat goes.

For physics step k of a record (``sim.rollout``: the state q_k, v_k the step started from, the
torque ``ctrl[k]`` and wrench ``xfrc_applied[k]`` applied during it; the next record row holds
q_{k+1}, v_{k+1}), with h the timestep and v_bar = (v_k + v_{k+1}) / 2:

- actuator power  P_act = sum_i tau_i v_bar_i over the 15 joints (motors of gear 1, N m x rad/s);
  ``positive`` sums only the joints doing positive work, max(tau_i v_bar_i, 0);
- aerodynamic power  P_aero = sum_b F_b . (J_p,b v_bar) + T_b . (J_r,b v_bar): each body's
  xfrc_applied force F_b acts at the body's centre of mass ``xipos`` (MuJoCo applies xfrc_applied
  there; ``aero.aero`` takes its torques T_b about that point), J_p,b / J_r,b its translational
  and rotational Jacobians (``mj_jacBodyCom``) at q_k;
- damping loss  P_damp = sum_j D_j v_{k+1,j} v_bar_j: MuJoCo's Euler step with implicit damping
  solves (M + h D) qacc = f - D v_k, which is M qacc = f - D v_{k+1};
- mechanical energy  E = T + V with T = v^T M(q) v / 2 and V = -m g . x_com (MuJoCo's
  ``mj_energyVel`` and ``mj_energyPos`` with the energy flag on; armature is part of M).

The balance (P_act + P_aero - P_damp) h = E_{k+1} - E_k then holds up to the integrator's
discretisation (semi-implicit Euler: M changes along the step and the potential is not linear in
q; measured in tests/test_power.py). Gravity is in V, not in the powers.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np


def energy_model(mj: mujoco.MjModel) -> mujoco.MjModel:
    """A copy of ``mj`` with MuJoCo's energy flag on (so ``mj_forward`` fills ``d.energy``)."""
    m = copy.deepcopy(mj)
    m.opt.enableflags |= int(mujoco.mjtEnableBit.mjENBL_ENERGY)
    return m


def wingbeat_starts(theta: np.ndarray) -> np.ndarray:
    """Indices k where the wingbeat angle wraps through 0 (theta[k] < theta[k - 1])."""
    th = np.asarray(theta)
    return np.flatnonzero(th[1:] < th[:-1]) + 1


def step_powers(mj: mujoco.MjModel, records: dict, qpos_adr, dof_adr, i0: int, i1: int) -> dict:
    """Per-step powers (W) of steps i0 .. i1 - 1 and the energy (J) of states i0 .. i1.

    ``qpos_adr``/``dof_adr``: the 15 joints' addresses (``BirdModel``). Returns arrays
    ``actuator`` (n, 15) (per joint), ``aero`` (n,), ``damping`` (n,) (a loss, >= 0),
    ``kinetic``/``potential`` (n + 1,) and ``dt`` (s). Needs i1 < len(records["time"]).
    """
    n_rec = len(records["time"])
    if not 0 <= i0 < i1 < n_rec:
        raise ValueError(f"step_powers: need 0 <= i0 < i1 < {n_rec}, got {i0}, {i1}")
    m = energy_model(mj)
    d = mujoco.MjData(m)
    qpos = np.asarray(records["qpos"], np.float64)
    qvel = np.asarray(records["qvel"], np.float64)
    dof = np.asarray(dof_adr)
    n = i1 - i0
    act, aero_p, damp = np.zeros((n, len(dof))), np.zeros(n), np.zeros(n)
    kin, pot = np.zeros(n + 1), np.zeros(n + 1)
    jp, jr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for j, k in enumerate(range(i0, i1 + 1)):
        d.qpos[:], d.qvel[:] = qpos[k], qvel[k]
        mujoco.mj_forward(m, d)
        pot[j], kin[j] = d.energy
        if k == i1:
            break
        vbar = 0.5 * (qvel[k] + qvel[k + 1])
        act[j] = np.asarray(records["ctrl"][k], np.float64) * vbar[dof]
        damp[j] = float(np.sum(m.dof_damping * qvel[k + 1] * vbar))
        xfrc = np.asarray(records["xfrc_applied"][k], np.float64)
        for b in np.flatnonzero(np.any(xfrc != 0.0, axis=1)):
            mujoco.mj_jacBodyCom(m, d, jp, jr, int(b))
            aero_p[j] += xfrc[b, :3] @ (jp @ vbar) + xfrc[b, 3:] @ (jr @ vbar)
    return {
        "actuator": act,
        "aero": aero_p,
        "damping": damp,
        "kinetic": kin,
        "potential": pot,
        "dt": float(m.opt.timestep),
    }


def energy_balance(p: dict) -> dict:
    """Work (J) over the steps of ``step_powers``' result and the change of mechanical energy:
    actuator (net and positive), aero, damping, dE, and the residual W_act + W_aero - W_damp - dE."""
    h = p["dt"]
    w_act = float(p["actuator"].sum() * h)
    w_pos = float(np.maximum(p["actuator"], 0.0).sum() * h)
    w_aero = float(p["aero"].sum() * h)
    w_damp = float(p["damping"].sum() * h)
    e = p["kinetic"] + p["potential"]
    de = float(e[-1] - e[0])
    return {
        "actuator_J": w_act,
        "actuator_positive_J": w_pos,
        "aero_J": w_aero,
        "damping_J": w_damp,
        "energy_change_J": de,
        "residual_J": w_act + w_aero - w_damp - de,
    }


def cost_of_transport(mean_power: float, mass: float, speed: float, g: float = 9.81) -> float:
    """COT = P / (m g V), dimensionless (P in W, m in kg, V in m/s)."""
    return mean_power / (mass * g * speed)


def wingtip_positions(mj: mujoco.MjModel, qpos: np.ndarray, sites=("aero_r_hand", "aero_l_hand")):
    """World positions (n, 2, 3) (m) of the wingtips for each row of ``qpos``: the outer spanwise
    edge of each hand's surface (site centre + its half-span along the site's y axis, outward)."""
    d = mujoco.MjData(mj)
    ids = [mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, s) for s in sites]
    out = np.zeros((len(qpos), len(ids), 3))
    for r, q in enumerate(np.asarray(qpos, np.float64)):
        d.qpos[:] = q
        mujoco.mj_kinematics(mj, d)
        for c, i in enumerate(ids):
            outward = np.sign(mj.site_pos[i][1])
            y_axis = d.site_xmat[i].reshape(3, 3)[:, 1]
            out[r, c] = d.site_xpos[i] + outward * mj.site_size[i][1] * y_axis
    return out


def strouhal(frequency: float, tip_excursion: float, speed: float) -> float:
    """St = f A / V: wingbeat frequency (Hz) x peak-to-peak vertical tip excursion (m) / speed
    (m/s) (Taylor, Nudds & Thomas 2003, Nature 425: 707, with A the tip's excursion)."""
    return frequency * tip_excursion / speed


def wingbeat_report(mj, bird, records: dict, i0: int, i1: int, frequency: float) -> dict:
    """Mean powers (W), COT and Strouhal number of steps i0 .. i1 - 1 (e.g. one wingbeat).

    The speed is the mass centre's horizontal distance over the window's duration; the tip
    excursion is the mean over both wings of the peak-to-peak tip height above the mass centre;
    ``frequency`` (Hz) is the wingbeat frequency of the window.
    """
    p = step_powers(mj, records, bird.qpos_adr, bird.dof_adr, i0, i1)
    bal = energy_balance(p)
    dur = (i1 - i0) * p["dt"]
    com = np.asarray(records["com"], np.float64)
    speed = float(np.hypot(*(com[i1, :2] - com[i0, :2])) / dur)
    # Relative to the mass centre, so that a climb or descent over the window does not count.
    tips = wingtip_positions(mj, records["qpos"][i0:i1])[:, :, 2] - com[i0:i1, 2:3]
    excursion = float(np.mean(np.ptp(tips, axis=0)))
    mass = float(np.sum(mj.body_mass))
    p_act = bal["actuator_J"] / dur
    return {
        **bal,
        "duration_s": dur,
        "speed_m_s": speed,
        "climb_m": float(com[i1, 2] - com[i0, 2]),
        "actuator_W": p_act,
        "actuator_positive_W": bal["actuator_positive_J"] / dur,
        "aero_W": bal["aero_J"] / dur,
        "damping_W": bal["damping_J"] / dur,
        "cost_of_transport": cost_of_transport(p_act, mass, speed, -float(mj.opt.gravity[2])),
        "cost_of_transport_positive": cost_of_transport(
            bal["actuator_positive_J"] / dur, mass, speed, -float(mj.opt.gravity[2])
        ),
        "tip_excursion_m": excursion,
        "strouhal": strouhal(frequency, excursion, speed),
    }
