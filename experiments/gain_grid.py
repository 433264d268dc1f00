"""A grid of guidance gains flown as one vmapped population from the perch (``envelope.fly_population``):
each member's failure code and time, and its mean height and forward speed over the last three
wingbeats it flew. A quick map of where a vehicle and aerodynamic model fly before a search.

    python experiments/gain_grid.py --aero unsteady --frequency 1.5 --seconds 10 \
        --grid '{"twist_trim": [-0.35, -0.2, -0.1, 0, 0.1, 0.2, 0.35],
                 "theta_trim": [-0.09, 0.05], "k_q": [0.098, 0.3]}' \
        --out docs/results/aero/gain_grid_1.5hz.json
"""

import argparse
import itertools
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.io import writers
from mjx_bird.physics import model
from mjx_bird.physics.morphology import preset
from mjx_bird.studies import envelope


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="unsteady")
    ap.add_argument("--morphology", default="seagull_vehicle")
    ap.add_argument("--frequency", type=float, default=1.5, help="wingbeat frequency, Hz")
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument(
        "--grid", required=True, help="JSON {gain: [values]}: every combination is a member"
    )
    ap.add_argument(
        "--base", default="{}", help="JSON of gains over the preset's paper-model gains"
    )
    ap.add_argument(
        "--settle", type=float, default=15.0, help="s after which the height band is measured"
    )
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    grid, extra = json.loads(a.grid), json.loads(a.base)
    fixed = [k for k in grid if k not in G.traced_fields(G.GuidanceGains)]
    if fixed:
        ap.error(f"{', '.join(fixed)}: not a traced gain; set it in --base (one run per value)")
    bird = model.build(
        preset(a.morphology), model.Physics(flap_frequency_hz=a.frequency, aero=a.aero)
    ).bird
    base = presets.flight(a.morphology, "paper").gains.replace(**extra)
    names, combos = list(grid), list(itertools.product(*grid.values()))
    n = len(combos)
    g = jax.tree.map(lambda x: jnp.full((n,), x, jnp.float32), base)
    g = g.replace(
        **{k: jnp.asarray([c[i] for c in combos], jnp.float32) for i, k in enumerate(names)}
    )
    cfg = envelope.EnvelopeConfig(speeds=(base.v_ref,) * n, seconds=a.seconds, measure_wingbeats=3)
    t0 = time.time()
    fl = envelope.fly_population(bird, cfg, gains=g)
    com, t = fl["com"], fl["time"]
    beat = 1.0 / a.frequency
    rows = []
    for i, c in enumerate(combos):
        ok = int(fl["fail"][i]) == 0
        t_end = float(t[-1]) if ok else float(fl["fail_time"][i])
        m = (t > max(t_end - 3 * beat, 0.0)) & (t < t_end)
        v = (
            float(np.diff(com[i, :, 0])[m[1:]].mean() / (t[1] - t[0]))
            if m.sum() > 2
            else float("nan")
        )
        after = (t >= a.settle) & (t < t_end)
        band = (
            (float(com[i, after, 2].min()), float(com[i, after, 2].max()))
            if after.any()
            else (None, None)
        )
        rows.append(
            {
                **dict(zip(names, c)),
                "fail": int(fl["fail"][i]),
                "flew_s": t_end,
                "z_last_m": float(com[i, m, 2].mean()),
                "v_last_m_s": v,
                "z_min_after_settle_m": band[0],
                "z_max_after_settle_m": band[1],
            }
        )
        print(json.dumps(rows[-1]), flush=True)
    out = {
        "command": "python experiments/gain_grid.py "
        + " ".join(f"--{k} '{v}'" for k, v in vars(a).items()),
        "rows": rows,
        "wall_s": time.time() - t0,
    }
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    writers.write_json(a.out, out, indent=1)


if __name__ == "__main__":
    main()
