"""Fly paths under gain variants of the guidance (each variant one member of one batched flight
per path) in still air or in one of the robustness report's air conditions; print mean / max
3D error per path and variant ("X": crashed).

    python experiments/guidance_trials.py --variants docs/results/robustness/trials/v9.json \
        --paths descending_turn s_curve helix turn_left turn_right straight_climb combined
    python experiments/guidance_trials.py --variants FILE.json --paths combined \
        --condition light_turbulence_s2 still
"""

import argparse
import json

from mjx_bird import model, paths, robustness

if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--variants", required=True, help="JSON list of {gain: value} over defaults")
    ap.add_argument("--paths", nargs="+", required=True)
    ap.add_argument(
        "--condition", nargs="*", default=["still"], help="robustness condition names or 'still'"
    )
    a = ap.parse_args()
    variants = json.load(open(a.variants))
    bird = model.build().bird
    z0 = bird.morph.perch_height
    known = dict(paths.report_paths(z0))
    rows = {i: [] for i in range(len(variants))}
    for name in a.paths:
        pts = known[name]
        for cond in a.condition:
            still = cond == "still"
            spec = None if still else robustness.conditions(pts, z0)[cond]
            for i, m in enumerate(robustness.gain_trials(bird, pts, variants, spec)):
                tag = name if still else f"{name}/{cond}"
                crash = "X" if m["crashed"] else ""
                rows[i].append(f"{tag} {m['mean_error_3d_m']:.3f}/{m['max_error_3d_m']:.3f}{crash}")
    for i, v in enumerate(variants):
        print(json.dumps(v), "|", " | ".join(rows[i]))
