"""The aerodynamic moment's response to the trunk's body rates at one instant of a flight from the
perch, on each aerodynamic model and on the unsteady model with terms switched off: does the air
damp a roll (dM_x/dp < 0) or drive it?

The flight is flown with the guidance gains ``--gains`` (JSON over the preset's paper-model gains)
on the unsteady model, up to ``--time``; at that state each model's forces are evaluated in a
fully developed flow (``vehicle.initial_state``) with the body rates p, q, r raised by 1 rad/s in
turn, and the change of the total moment about the mass centre is written (body axes, N m per
rad/s).

    python experiments/roll_damping.py --gains '{"twist_trim": -0.2}' --time 0.89 \
        --out docs/results/aero/roll_damping.json
"""

import argparse
import json
import os

import jax
import jax.numpy as jnp
import numpy as np
from mujoco import mjx

from mjx_bird import presets
from mjx_bird.io import writers
from mjx_bird.physics import model, sim
from mjx_bird.physics.aero import paper, vehicle
from mjx_bird.physics.morphology import preset
from mjx_bird.runs import flight


def _forward(bird, qpos, qvel):
    d = mjx.make_data(bird.mx).replace(qpos=qpos, qvel=qvel)
    d = mjx.kinematics(bird.mx, d)
    d = mjx.com_pos(bird.mx, d)
    return mjx.com_vel(bird.mx, d)


def _moment(bird, d, xfrc):
    """Total force and moment about the mass centre, in the trunk's axes."""
    m = bird.mx.body_mass[:, None]
    com = jnp.sum(m * d.xipos, 0) / jnp.sum(m)
    force = xfrc[:, :3].sum(0)
    moment = (xfrc[:, 3:] + jnp.cross(d.xipos - com, xfrc[:, :3])).sum(0)
    rot = d.xmat[bird.trunk_id]
    return force @ rot, moment @ rot


def models(bird) -> dict:
    """name -> jitted (qpos, qvel) -> (force, moment) in the trunk's axes."""
    full = vehicle.config_of(bird)
    configs = {
        "unsteady": full,
        "unsteady, no separation": full.replace(separation=False),
        "unsteady, inviscid": vehicle.config_of(bird, inviscid=True),
        "unsteady, 2D strips": full.replace(finite_span=False),
    }
    fns = {}
    for name, cfg in configs.items():

        def f(qpos, qvel, cfg=cfg):
            d = _forward(bird, qpos, qvel)
            out, _ = vehicle.aero(bird, d, vehicle.initial_state(bird, d, config=cfg), config=cfg)
            return _moment(bird, d, out["xfrc"])

        fns[name] = jax.jit(f)

    def f_paper(qpos, qvel):
        d = _forward(bird, qpos, qvel)
        return _moment(bird, d, paper.aero(bird, d)["xfrc"])

    fns["paper"] = jax.jit(f_paper)
    return fns


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--gains", default="{}", help="JSON of guidance gains over the preset's")
    ap.add_argument("--frequency", type=float, default=1.5)
    ap.add_argument("--time", type=float, required=True, help="s after the release")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    bird = model.build(
        preset("seagull_vehicle"), model.Physics(flap_frequency_hz=a.frequency, aero="unsteady")
    ).bird
    gains = presets.gains("seagull_vehicle").replace(**json.loads(a.gains))
    try:
        rec, _ = flight.fly(bird, seconds=a.time + 2 * bird.dt, gains=gains, progress=False)
    except sim.SimulationDiverged as e:
        raise SystemExit(f"the flight ended before {a.time} s: {e}") from None
    k = int(round(a.time / bird.dt))
    qpos, qvel = np.asarray(rec["qpos"][k]), np.asarray(rec["qvel"][k])
    rows = {}
    for name, fn in models(bird).items():
        f0, m0 = fn(qpos, qvel)
        row = {"force_body_N": np.asarray(f0).round(4).tolist()}
        for axis, i in (("p", 3), ("q", 4), ("r", 5)):
            v = qvel.copy()
            v[i] += 1.0
            _, m1 = fn(qpos, v)
            row[f"dM_d{axis}_Nm_s"] = np.asarray(m1 - m0).round(4).tolist()
        rows[name] = row
        print(name, json.dumps(row), flush=True)
    res = {
        "command": f"python experiments/roll_damping.py --gains '{a.gains}' --frequency {a.frequency} --time {a.time}",
        "time_s": float(rec["time"][k]),
        "trunk_velocity_m_s": qvel[:3].round(3).tolist(),
        "separation_f_min": float(np.asarray(rec["aero_state"])[k, :, 8].min()),
        "models": rows,
    }
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        writers.write_json(a.out, res, indent=1)


if __name__ == "__main__":
    main()
