"""Audit a recorded flight on the unsteady aerodynamic model: windows of consecutive steps spread
over the record, each step's ``xfrc_applied`` recomputed from the record alone by the NumPy
float64 reference (``aero.unsteady_numpy.replay_forces``: the model's state chain included), and
the same windows replayed in C MuJoCo from the recorded state (``io.record.replay_c``).

    mjx-bird fly --aero unsteady --seconds 60 --out runs/fly_unsteady
    python experiments/flight_audit.py --record runs/fly_unsteady --out docs/results/aero/flight_audit.json

Errors: the largest force difference relative to the record's largest force, the torques'
relative to that force times 1 m (the semispan is 1.1 m), the state chain's per column relative
to the column's largest value; the C replay's largest qpos difference after ``--steps`` steps.
"""

import argparse
import json
import os

import numpy as np

from mjx_bird.io import record, writers
from mjx_bird.physics.aero import unsteady_numpy
from mjx_bird.physics.morphology import preset


def audit(rec: dict, mj, morph, dt: float, windows: int, steps: int) -> dict:
    """Per window: the NumPy reference's force, torque and state errors, the C replay's."""
    n = len(rec["time"])
    starts = np.linspace(0, n - steps - 2, windows).astype(int)
    rows = []
    for s in starts:
        part = {
            k: np.asarray(v)[s : s + steps + 1]
            for k, v in rec.items()
            if np.ndim(v) and len(v) == n
        }
        xf, info = unsteady_numpy.replay_forces(mj, morph, part, dt, state_rtol=None)
        got = np.asarray(part["xfrc_applied"], float)
        scale = np.abs(got[..., :3]).max()
        c = record.replay_c(mj, rec, start=int(s), n=steps)
        rows.append(
            {
                "t_s": float(rec["time"][s]),
                "force_rel": float(np.abs(xf[..., :3] - got[..., :3]).max() / scale),
                "torque_rel": float(np.abs(xf[..., 3:] - got[..., 3:]).max() / scale),
                "state_rel": float(np.max(info["state_rel"])),
                "c_replay_qpos_m": float(np.abs(c["qpos"] - c["qpos_rec"]).max()),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    return {
        "windows": rows,
        "worst": {k: max(r[k] for r in rows) for k in rows[0] if k != "t_s"},
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument(
        "--record", required=True, help="a run folder (record.npz, model.xml, summary.json)"
    )
    ap.add_argument("--windows", type=int, default=12)
    ap.add_argument("--steps", type=int, default=200, help="consecutive steps per window")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    rec, mj = record.load_record(a.record)
    summary = json.load(open(os.path.join(a.record, "summary.json")))
    morph = preset(summary.get("settings", {}).get("morphology", "seagull_vehicle"))
    res = audit(rec, mj, morph, float(mj.opt.timestep), a.windows, a.steps)
    res["record"] = a.record
    res["command"] = (
        f"python experiments/flight_audit.py --record {a.record} --windows {a.windows} --steps {a.steps}"
    )
    print(json.dumps(res["worst"]))
    if a.out:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        writers.write_json(a.out, res, indent=1)


if __name__ == "__main__":
    main()
