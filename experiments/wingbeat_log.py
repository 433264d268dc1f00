"""One flight from the perch with given guidance gains, summarised wingbeat by wingbeat: height,
forward and climb speed, the wingbeat's mean Delta (``envelope.mean_delta``), the trunk's pitch
range and, on the unsteady model, the least separation function f of the hands' and the inner
wings' strips (1 attached, 0 separated). A flight that crashes or diverges is logged up to its end.

    python experiments/wingbeat_log.py --aero unsteady --frequency 2 --seconds 12 \
        --gains '{"theta_dive": -0.95, "v_flap": 6.0, "delta_min": 0.35, "k_v": 0.3, "v_ref": 7.5}' \
        --out docs/results/aero/wingbeats_vref7.5.csv
"""

import argparse
import json
import os

import numpy as np

from mjx_bird import presets
from mjx_bird.io import writers
from mjx_bird.physics import model, sim
from mjx_bird.physics.morphology import preset
from mjx_bird.runs import flight
from mjx_bird.studies import envelope

#: Strips of the unsteady model's layout (``aero.vehicle.layout``, two per wing segment): the
#: hands (segment 4 of each wing) and the inner wings (segment 1).
HANDS, INNER = [6, 7, 14, 15], [0, 1, 8, 9]


def _fly_to_the_end(bird, seconds, gains):
    """The records of the flight, also where it crashed or diverged (simulated chunk by chunk
    until the failure; the step that failed is the record's last)."""
    try:
        rec, _ = flight.fly(bird, seconds=seconds, gains=gains, progress=False)
    except sim.SimulationDiverged as e:  # a crash too: the records up to the failure
        rec = e.records
    rec = {k: np.asarray(v) for k, v in rec.items()}
    ok = np.all(np.isfinite(rec["qvel"]), axis=1) & (rec["com"][:, 2] > 0)
    ok &= np.max(np.abs(rec["qvel"]), axis=1) <= bird.physics.qvel_limit
    end = int(np.argmin(ok)) if not ok.all() else len(ok)
    return {k: v[:end] for k, v in rec.items()}


def rows(bird, rec: dict, frequency: float) -> list[dict]:
    t = rec["time"]
    n = int(round(1.0 / frequency / bird.dt))
    tab = flight.trajectory_table(rec, bird.dt)
    out = []
    for i0 in range(0, len(t) - n + 1, n):
        sl = slice(i0, i0 + n)
        com = rec["com"][sl]
        v = (com[-1] - com[0]) / (t[i0 + n - 1] - t[i0])
        row = {
            "t_s": round(float(t[i0]), 3),
            "z_m": round(float(com[:, 2].mean()), 3),
            "vx_m_s": round(float(v[0]), 3),
            "vz_m_s": round(float(v[2]), 3),
            "delta": round(float(envelope.mean_delta(bird, rec, i0, i0 + n)), 3),
            "pitch_min_deg": round(float(tab["pitch_deg"][sl].min()), 1),
            "pitch_max_deg": round(float(tab["pitch_deg"][sl].max()), 1),
        }
        if "aero_state" in rec:
            f = rec["aero_state"][sl][:, :, 8]
            row["f_min_hands"] = round(float(f[:, HANDS].min()), 2)
            row["f_min_inner"] = round(float(f[:, INNER].min()), 2)
        out.append(row)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="unsteady")
    ap.add_argument("--frequency", type=float, default=1.5)
    ap.add_argument("--seconds", type=float, default=12.0)
    ap.add_argument(
        "--gains", default="{}", help="JSON of guidance gains over the preset's paper-model gains"
    )
    ap.add_argument("--out", default=None, help="CSV")
    a = ap.parse_args()
    bird = model.build(
        preset("seagull_vehicle"), model.Physics(flap_frequency_hz=a.frequency, aero=a.aero)
    ).bird
    gains = presets.gains("seagull_vehicle").replace(**json.loads(a.gains))
    table = rows(bird, _fly_to_the_end(bird, a.seconds, gains), a.frequency)
    for r in table:
        print(json.dumps(r))
    if a.out and table:
        os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
        cols = list(table[0])
        text = (
            ",".join(cols) + "\n" + "".join(",".join(str(r[c]) for c in cols) + "\n" for r in table)
        )
        writers.write_text(a.out, text)


if __name__ == "__main__":
    main()
