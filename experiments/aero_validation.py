"""Both aerodynamic models against the independent solver in the wind tunnel: every case of the
committed PteraSoftware reference (``mjx_bird/data/uvlm``, made by experiments/uvlm_reference.py),
flown by ``mjx-bird tunnel``'s code with the paper's model, the unsteady model as a vortex-lattice
solver sees the air (inviscid, attached: no separation, no profile or body drag) and the whole
unsteady model. Writes the table (markdown and JSON) and a figure of the lift over the last cycle.

    python experiments/aero_validation.py --out docs/results/aero
"""

import argparse
import json
import os
from importlib import resources

import numpy as np

from mjx_bird.io import writers
from mjx_bird.physics import model
from mjx_bird.runs import tunnel

MODELS = (
    ("paper", "paper", False),
    ("unsteady, inviscid", "unsteady", True),
    ("unsteady", "unsteady", False),
)


def _score(m: dict, u: dict) -> dict:
    dphase = (m["peak_lift_phase_deg"] - u["peak_lift_phase_deg"] + 180) % 360 - 180
    return {
        "mean_lift_err": m["mean_lift_N"] / u["mean_lift_N"] - 1,
        "lift_amp_err": m["lift_amplitude_N"] / u["lift_amplitude_N"] - 1,
        "phase_err_deg": dphase,
        "thrust_N": m["mean_thrust_N"],
        "uvlm_thrust_N": u["mean_thrust_N"],
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/results/aero")
    ap.add_argument("--cycles", type=int, default=3)
    a = ap.parse_args()
    data = resources.files("mjx_bird") / "data" / "uvlm"
    cases = json.loads((data / "cases.json").read_text())["cases"]
    birds = {}
    rows, traces = [], {}
    for name, c in cases.items():
        f = c["frequency_hz"]
        u = c["summary_last_cycle"]
        row = {"case": name, "k": round(np.pi * f * 0.236 / c["speed_m_s"], 3),
               "uvlm_lift_N": u["mean_lift_N"], "uvlm_amp_N": u["lift_amplitude_N"],
               "uvlm_phase_deg": u["peak_lift_phase_deg"], "uvlm_thrust_N": u["mean_thrust_N"]}  # fmt: skip
        for label, aero, inviscid in MODELS:
            key = (aero, f)
            if key not in birds:
                birds[key] = model.build(physics=model.Physics(aero=aero, flap_frequency_hz=f)).bird
            res = tunnel.run(
                birds[key],
                c["speed_m_s"],
                c["alpha_deg"],
                f,
                c["amplitude_deg"],
                a.cycles,
                inviscid=inviscid,
            )
            m = res["summary"]["wing"]
            s = _score(m, u)
            row[f"{label}: lift"] = f"{m['mean_lift_N']:.2f} ({100 * s['mean_lift_err']:+.0f} %)"
            row[f"{label}: amplitude"] = (
                f"{m['lift_amplitude_N']:.2f} ({100 * s['lift_amp_err']:+.0f} %)"
            )
            row[f"{label}: phase"] = f"{m['peak_lift_phase_deg']:.0f} ({s['phase_err_deg']:+.0f})"
            row[f"{label}: thrust"] = f"{m['mean_thrust_N']:.2f}"
            per = int(round(1 / f / birds[key].dt))
            wing = [
                i
                for i, p in enumerate(res["parts"])
                if p in tunnel.WING_SURFACES or p == "carry_through"
            ]
            lift = res["forces"][-per:][:, wing].sum(1)[:, 2]
            traces.setdefault(name, {})[label] = (res["phase_deg"][-per:], lift)
            print(name, label, json.dumps(s), flush=True)
        rows.append(row)
    os.makedirs(a.out, exist_ok=True)
    writers.write_json(os.path.join(a.out, "validation.json"), rows)
    writers.write_text(os.path.join(a.out, "validation.md"), writers.markdown_table(rows) + "\n")
    from mjx_bird.viz.figures import new_figure, save_figure

    show = [n for n in ("a5_f2.0_A30_U8", "a0_f1.5_A15_U10") if n in traces]
    fig = new_figure(6 * len(show), 4)
    for i, name in enumerate(show):
        ax = fig.add_subplot(1, len(show), i + 1)
        ref = np.loadtxt(str(data / f"{name}.csv"), delimiter=",", skiprows=1)
        spc = cases[name]["steps_per_cycle"]
        ax.plot(ref[-spc:, 1], ref[-spc:, 3], "k.", label="PteraSoftware (UVLM)")
        for label, (ph, lift) in traces[name].items():
            ax.plot(ph, lift, label=label)
        ax.set_xlabel("phase of the wingbeat, deg")
        ax.set_ylabel("lift of the wings, N")
        ax.set_title(name)
        ax.legend(fontsize=8)
    save_figure(fig, os.path.join(a.out, "lift_over_cycle.png"))


if __name__ == "__main__":
    main()
