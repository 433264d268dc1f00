"""Landings from level cruise: on the ground 100 m past the approach start, on a perch bar, and
from start offsets (20 m lateral, 5 m higher, 2 m lower); writes docs/results/landing.

python experiments/landing.py --out docs/results/landing --runs runs/landing
python experiments/landing.py --aero unsteady --out docs/results/landing/unsteady --runs runs/landing_u

Each case is one ``mjx-bird land`` run (``landing.land``) into ``--runs``/<case>: the record
(``record.npz`` + ``model.xml``, replayable in C MuJoCo), ``trajectory.csv`` and
``summary.json``; ``--out`` gets ``README.md`` (the table), ``summaries.json`` (every case's
summary) and ``flare_sheet.png`` (the ground case's flare and touchdown, side and following views;
render with ``MUJOCO_GL=egl`` on a headless machine).
"""

import argparse
import json
import os

import numpy as np

from mjx_bird.io import writers
from mjx_bird.physics import airfield, model, sim
from mjx_bird.physics.morphology import seagull_vehicle
from mjx_bird.runs import landing, touchdown
from mjx_bird.studies.landing_search import SETTING_OPTIONS, cruise_setting
from mjx_bird.viz import render

#: name -> (target (x, y, z) m, perch, cruise altitude m): the start cases, and the perch bar
_START = {k: (t, False, z) for k, (t, z) in landing.START_CASES.items()}
CASES = {
    "ground": _START["ground"],
    "perch": ((200.0, 0.0, 1.0), True, 10.0),
    **{k: v for k, v in _START.items() if k != "ground"},
}

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/results/landing")
    ap.add_argument("--runs", default="runs/landing")
    ap.add_argument("--cases", nargs="*", default=list(CASES), choices=list(CASES))
    ap.add_argument(
        "--plan",
        default="{}",
        help="JSON of LandingPlan fields over the default landing plan (landing.PLAN), flown "
        "on every case (a plan that names every field, e.g. one of docs/results/landing/"
        "plan_*.json, flies as it is)",
    )
    ap.add_argument(
        "--turbulence",
        choices=list(airfield.W20_KNOTS),
        help="fly every case in Dryden turbulence of this intensity (MIL-F-8785C low altitude at "
        "the case's cruise altitude), from 6 s after release (or the start: --onset), ramped "
        "in over 4 s, as the robustness report's (default: still air)",
    )
    ap.add_argument("--wind-seed", type=int, default=0, help="seed of the turbulence")
    ap.add_argument(
        "--aero",
        choices=list(model.AERO_MODELS),
        default="paper",
        help="aerodynamic model; the preset's frequency and gains on it, the landing plan as given",
    )
    for flag, kw in SETTING_OPTIONS:
        ap.add_argument(flag, **kw)
    args = ap.parse_args()
    try:
        cruise, orbit_in_cruise, in_cruise = cruise_setting(args.rough, args.rough_orbit)
    except ValueError as e:
        raise SystemExit(str(e)) from None
    overrides = landing.plan_overrides(json.loads(args.plan))
    rows = {}
    built = {}
    for name in args.cases:
        target, perch, cruise_z = CASES[name]
        bar = landing.perch_geometry(target) if perch else None
        if bar not in built:
            built[bar] = model.build(seagull_vehicle(), landing.landing_physics(args.aero, bar))
        c = built[bar]
        air = None
        if args.turbulence:
            onset = None
            if args.onset == "start":
                onset = landing.start_time(c.bird, target, cruise_z, overrides)
            air = landing.turbulence(args.turbulence, args.wind_seed, cruise_z, onset)
        try:
            _, summary = landing.land(
                c.bird,
                c.mj,
                target,
                perch=perch,
                cruise_z=cruise_z,
                plan_overrides=overrides or None,
                out_dir=os.path.join(args.runs, name),
                progress=False,
                air=air,
                cruise=cruise,
                orbit_in_cruise=orbit_in_cruise,
                in_cruise=in_cruise,
            )
        except sim.SimulationDiverged as e:
            summary = {
                "settings": {"target_m": list(target), "perch": perch, "cruise_z_m": cruise_z},
                "landing": {"touched_down": False, "failed": str(e)},
            }
        rows[name] = summary
        print(name, summary["landing"], flush=True)
    # the cases not run this time keep their earlier figures
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "summaries.json")
    if os.path.exists(path):
        with open(path) as f:
            rows = {**json.load(f), **rows}
    rows = {k: rows[k] for k in CASES if k in rows}
    command = touchdown.LANDING_COMMAND
    title = "Landings"
    if args.aero != "paper":
        command = f"python experiments/landing.py --aero {args.aero} --out {args.out} --runs RUNS"
        title = f"Landings on the {args.aero} aerodynamic model"
    touchdown.write_results_table(os.path.join(args.out, "README.md"), rows, command, title)
    writers.write_json(path, rows)
    # the flare to touchdown of the ground case, side and following views
    ground = rows.get("ground", {}).get("landing", {})
    if "ground" in args.cases and ground.get("touched_down"):
        t_td = float(ground["touchdown_time_s"])
        sheet = render.time_sheet(
            os.path.join(args.runs, "ground"),
            os.path.join(args.out, "flare_sheet.png"),
            np.linspace(t_td - 3.0, t_td + 0.5, 8),
            header=f"Flare and touchdown (first contact at t = {t_td:.2f} s)",
        )
        print("flare:", sheet)
