"""The predictive guidance (``mjx_bird.cosine.planner``) against the cascaded guidance alone, path by path
and air by air: mean / max 3D error, every point reached, crash, and the wall time per simulated
second. The cascade flies as in the robustness report (``robustness.gain_trials``); the planned
flight's record (replayable in C MuJoCo) goes to OUT/flights/PATH__CONDITION/. With
``--rough-air auto`` both fly the preset's rough-air setting in turbulence, as ``mjx-bird track``
does (``presets.rough_air``, ``presets.rough_planner``).

    python experiments/planner.py --out docs/results/planner --paths turn_left combined \
        --conditions still light_turbulence_s0
    python experiments/planner.py --out runs/planner_rough --paths turn_left --horizon 3 \
        --conditions light_turbulence_s0 light_turbulence_s1 --rough-air auto
"""

import argparse
import dataclasses
import json
import os
import time

import numpy as np

from mjx_bird import presets
from mjx_bird.cosine import guidance as G
from mjx_bird.cosine import paths, planner
from mjx_bird.io import record, writers
from mjx_bird.physics import model
from mjx_bird.runs import tracking
from mjx_bird.studies import robustness


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", required=True)
    ap.add_argument("--paths", nargs="+", default=["turn_left"])
    ap.add_argument("--conditions", nargs="+", default=["still"])
    # flag -> PlannerConfig field; a flag left out keeps the planner's default (in rough air the
    # rough-air setting's, presets.rough_planner)
    fields = {
        "population": "population",
        "generations": "generations",
        "horizon": "horizon_beats",
        "w_rates": "w_rates",
        "v_min": "v_min",
        "w_speed": "w_speed",
        "air_samples": "air_samples",
        "condition_samples": "condition_samples",  # a switch: sampled fields read the probe now
    }
    for flag in fields:
        name = "--" + flag.replace("_", "-")
        if flag == "condition_samples":
            ap.add_argument(name, action="store_const", const=True, default=None)
            continue
        kind = float if flag in ("w_rates", "v_min", "w_speed") else int
        ap.add_argument(name, type=kind, default=None)
    ap.add_argument("--seeds", type=int, nargs="+", default=None, help="turbulence seeds")
    ap.add_argument("--seconds", type=float, default=None, help="default: the planned flight")
    ap.add_argument(
        "--gains",
        default="{}",
        help="JSON {field: value} of GuidanceGains over the defaults, for both guidances",
    )
    ap.add_argument(
        "--rough-air",
        choices=("auto", "off"),
        default="off",
        help="auto: in turbulence both guidances fly the preset's rough-air setting "
        "(presets.rough_air, as the robustness report's cascade); off (default): the calm-air one",
    )
    ap.add_argument(
        "--oracle",
        action="store_true",
        help="a diagnostic upper bound, not a guidance: the planner's futures fly the flight's "
        "own air ahead (planner.track's oracle); its rows say guidance 'oracle'",
    )
    a = ap.parse_args()
    given = {f: getattr(a, flag) for flag, f in fields.items() if getattr(a, flag) is not None}
    planner.PlannerConfig(**given).validate()  # a bad setting is refused before anything flies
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
        specs = robustness.conditions(pts, z0, *([a.seeds] if a.seeds else []))
        for cond in a.conditions:
            spec = None if cond == "still" else specs[cond]
            seconds = a.seconds or robustness.paths_seconds(z0, pts, [] if spec is None else [spec])
            rough = a.rough_air == "auto" and tracking.is_rough(spec)
            variant = {**gains, **presets.rough_variant(bird.morph.name)} if rough else gains
            freq, g_plan, f_plan = (
                presets.rough_air(bird.morph.name, guidance_gains)
                if rough
                else (None, guidance_gains, None)
            )
            t0 = time.perf_counter()
            casc = robustness.gain_trials(bird, pts, [variant], spec, seconds)[0]
            t_casc = time.perf_counter() - t0
            cfg = presets.rough_planner(bird.morph.name) if rough else planner.PlannerConfig()
            cfg = dataclasses.replace(cfg, **given).validate()
            oracle = a.oracle and spec is not None
            rec, log = planner.track(
                bird,
                pts,
                seconds,
                cfg,
                g_plan,
                f_plan,
                spec,
                check=False,
                frequency=freq,
                oracle=oracle,
            )
            plan = robustness.case_metrics(bird, pts, rec, log["fail"], log["fail_time"])
            case = f"{name}__{cond}"
            record.save_record(
                os.path.join(a.out, "flights", case),
                rec,
                bird.xml,
                extra={f"plan_{k}": log[k] for k in ("time", "u", "cost", "cost_cascade")},
            )
            flown = float(rec["time"][-1] + bird.dt)
            planned = "oracle" if oracle else "predictive"
            for guidance, m, wall in (("cascade", casc, t_casc), (planned, plan, None)):
                row = {"path": name, "condition": cond, "guidance": guidance}
                row["setting"] = "rough air" if rough else "calm air"
                row.update({k: v for k, v in m.items() if not k.startswith("_")})
                wall = log["wall_s"] if wall is None else wall
                row["wall_s"] = wall
                row["wall_s_per_sim_s"] = wall / flown
                improved = log["cost"] < log["cost_cascade"]
                row["beats_adjusted"] = (
                    f"{int(improved.sum())}/{len(improved)}" if guidance != "cascade" else ""
                )
                rows.append(row)
                print(json.dumps({k: row[k] for k in list(row)[:6] + ["crashed"]}), flush=True)
    writers.write_table(a.out, rows, "table")
    writers.write_json(
        os.path.join(a.out, "config.json"),
        {
            "planner": given,
            "gains": gains,
            "rough_air": a.rough_air,
            "seeds": a.seeds,
            "oracle": a.oracle,
        },
    )
    print("wrote", a.out, np.round([r["mean_error_3d_m"] for r in rows], 3))


if __name__ == "__main__":
    main()
