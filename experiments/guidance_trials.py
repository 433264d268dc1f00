"""Fly paths under gain variants of the guidance in still air or in the robustness report's air
conditions: per path, every variant under every condition is one member of one batched flight.
Prints mean / max 3D error and points reached per path, condition and variant ("X" and the
time: crashed; "ok": every point reached in order, no crash, joints inside their stops).

A variant is a dict of ``GuidanceGains`` and ``FollowerGains`` fields over the defaults, and
optionally ``frequency`` (the wingbeat frequency, Hz, from the release).

    python experiments/guidance_trials.py --variants docs/results/robustness/trials/v9.json \
        --paths descending_turn s_curve helix turn_left turn_right straight_climb combined
    python experiments/guidance_trials.py --variants FILE.json --paths combined \
        --condition still light_turbulence_s3 light_turbulence_s4 --seeds 3 4

``--aero unsteady``: the unsteady model at its preset's frequency, each variant over the
preset's gains on that model (``presets.flight``) instead of the defaults.
"""

import argparse
import json

from mjx_bird import presets
from mjx_bird.cosine import paths
from mjx_bird.physics import model
from mjx_bird.studies import robustness

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", required=True, help="JSON list of {gain: value} over defaults")
    ap.add_argument("--paths", nargs="+", required=True)
    ap.add_argument(
        "--condition", nargs="*", default=["still"], help="robustness condition names or 'still'"
    )
    ap.add_argument(
        "--seeds", type=int, nargs="*", default=list(robustness.SEEDS), help="turbulence seeds"
    )
    ap.add_argument("--json", default=None, help="also write every case's metrics here")
    ap.add_argument("--aero", choices=list(model.AERO_MODELS), default="paper")
    a = ap.parse_args()
    variants = json.load(open(a.variants))
    bird = model.build(physics=presets.physics("seagull_vehicle", a.aero)).bird
    # the preset's gains on the model under each variant (none on the paper model)
    base = presets.gain_fields("seagull_vehicle", a.aero)
    flown = [{**base, **v} for v in variants]
    z0 = bird.morph.perch_height
    known = dict(paths.report_paths(z0))
    rows = {i: [] for i in range(len(variants))}
    cases = []
    for name in a.paths:
        pts = known[name]
        conds = robustness.conditions(pts, z0, tuple(a.seeds))
        members = [(i, c) for i in range(len(variants)) for c in a.condition]
        specs = [conds[c] for _, c in members]
        trials = robustness.gain_trials(bird, pts, [flown[i] for i, _ in members], specs)
        for (i, cond), m in zip(members, trials):
            m.pop("_metrics")
            tag = name if cond == "still" else f"{name}/{cond}"
            crash = f"X{m['crash_time_s']:.0f}" if m["crashed"] else ""
            ok = " ok" if m["ok"] else ""
            rows[i].append(
                f"{tag} {m['mean_error_3d_m']:.3f}/{m['max_error_3d_m']:.3f} "
                f"{m['n_reached']}/{m['n_points']}{crash}{ok}"
            )
            cases.append({"path": name, "condition": cond, "variant": variants[i], **m})
    for i, v in enumerate(variants):
        print(json.dumps(v), "|", " | ".join(rows[i]))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(cases, f, indent=1)
