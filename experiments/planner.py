"""The predictive guidance (``mjx_bird.planner``) against the cascaded guidance alone, path by path
and air by air: mean / max 3D error, every point reached, crash, and the wall time per simulated
second. The cascade flies as in the robustness report (``robustness.gain_trials``); the planned
flight's record (replayable in C MuJoCo) goes to OUT/flights/PATH__CONDITION/.

    python experiments/planner.py --out docs/results/planner --paths turn_left combined \
        --conditions still light_turbulence_s0
"""

import argparse
import json
import os
import time

import numpy as np

from mjx_bird import model, paths, planner, record, robustness, writers
from mjx_bird.cosine import guidance as G


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    ap.add_argument("--paths", nargs="+", default=["turn_left"])
    ap.add_argument("--conditions", nargs="+", default=["still"])
    ap.add_argument("--population", type=int, default=planner.PlannerConfig.population)
    ap.add_argument("--generations", type=int, default=planner.PlannerConfig.generations)
    ap.add_argument("--horizon", type=int, default=planner.PlannerConfig.horizon_beats)
    ap.add_argument("--w-rates", type=float, default=planner.PlannerConfig.w_rates)
    ap.add_argument("--air-samples", type=int, default=planner.PlannerConfig.air_samples)
    ap.add_argument("--seconds", type=float, default=None, help="default: the planned flight")
    ap.add_argument(
        "--gains",
        default="{}",
        help="JSON {field: value} of GuidanceGains over the defaults, for both guidances",
    )
    a = ap.parse_args()
    cfg = planner.PlannerConfig(
        population=a.population,
        generations=a.generations,
        horizon_beats=a.horizon,
        w_rates=a.w_rates,
        air_samples=a.air_samples,
    ).validate()
    gains = json.loads(a.gains)
    try:
        guidance_gains = G.GuidanceGains(**gains)
    except TypeError as e:
        raise SystemExit(f"--gains: {e}") from None
    bird = model.build().bird
    z0 = bird.morph.perch_height
    known = dict(paths.report_paths(z0))
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for name in a.paths:
        pts = known[name]
        specs = robustness.conditions(pts, z0)
        for cond in a.conditions:
            spec = None if cond == "still" else specs[cond]
            seconds = a.seconds or robustness.paths_seconds(z0, pts, [] if spec is None else [spec])
            t0 = time.perf_counter()
            casc = robustness.gain_trials(bird, pts, [gains], spec, seconds)[0]
            t_casc = time.perf_counter() - t0
            rec, log = planner.track(bird, pts, seconds, cfg, guidance_gains, air=spec, check=False)
            plan = robustness.case_metrics(bird, pts, rec, log["fail"], log["fail_time"])
            case = f"{name}__{cond}"
            record.save_record(
                os.path.join(a.out, "flights", case),
                rec,
                bird.xml,
                extra={f"plan_{k}": log[k] for k in ("time", "u", "cost", "cost_cascade")},
            )
            flown = float(rec["time"][-1] + bird.dt)
            for guidance, m, wall in (("cascade", casc, t_casc), ("predictive", plan, None)):
                row = {"path": name, "condition": cond, "guidance": guidance}
                row.update({k: v for k, v in m.items() if not k.startswith("_")})
                wall = log["wall_s"] if wall is None else wall
                row["wall_s"] = wall
                row["wall_s_per_sim_s"] = wall / flown
                improved = log["cost"] < log["cost_cascade"]
                row["beats_adjusted"] = (
                    f"{int(improved.sum())}/{len(improved)}" if guidance == "predictive" else ""
                )
                rows.append(row)
                print(json.dumps({k: row[k] for k in list(row)[:6] + ["crashed"]}), flush=True)
    writers.write_table(a.out, rows, "table")
    writers.write_json(
        os.path.join(a.out, "config.json"), {"planner": cfg.__dict__, "gains": gains}
    )
    print("wrote", a.out, np.round([r["mean_error_3d_m"] for r in rows], 3))


if __name__ == "__main__":
    main()
