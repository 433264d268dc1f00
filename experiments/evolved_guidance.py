"""The evolved guidance (``mjx-bird learn``'s policy, a residual on the cascade) against the
cascade on the paper's three paths and combined, in still air and light and moderate Dryden
turbulence at the evaluation seeds 0-2 (``mjx_bird.studies.learn_compare``): flown, mean / max
error, the max error at the paper's tabled points, energy, wall time. Writes OUT/results.json,
OUT/results.csv, OUT/tally.csv and OUT/table.md.

    python experiments/evolved_guidance.py --policy runs/learn/policy.npz \
        --out docs/results/evolved_guidance
"""

import argparse
import os

import numpy as np

from mjx_bird.cosine.policy import PolicySpec
from mjx_bird.io import policy_file, writers
from mjx_bird.physics import model
from mjx_bird.studies import learn_compare


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--policy", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--paths", nargs="+", default=list(learn_compare.PATHS))
    ap.add_argument("--conditions", nargs="+", default=list(learn_compare.CONDITIONS))
    args = ap.parse_args()
    weights, meta = policy_file.read_policy(args.policy)
    spec = PolicySpec.from_dict(meta["architecture"])
    bird = model.build().bird
    res = learn_compare.compare(bird, spec, weights, args.paths, args.conditions)
    os.makedirs(args.out, exist_ok=True)
    rows = res["rows"]
    tally = learn_compare.tally(rows)
    writers.write_json(
        os.path.join(args.out, "results.json"),
        {"policy": args.policy, "policy_meta": meta, **res, "tally": tally},
    )
    writers.write_dicts(os.path.join(args.out, "results.csv"), rows, "%.5g")
    writers.write_dicts(os.path.join(args.out, "tally.csv"), tally)
    writers.write_text(os.path.join(args.out, "table.md"), _table(rows, tally, res["timing"]))
    print(_table(rows, tally, res["timing"]))


def _cell(r):
    if r["crashed"]:
        return f"crashed at {r['crash_time_s']:.1f} s, {r['n_reached']}/{r['n_points']}"
    tab = r["tabled_max_error_3d_m"]
    t = "" if tab is None else f", tabled max {tab:.3f}"
    stops = "" if r["inside_joint_stops"] else f", stops +{r['max_joint_violation_deg']:.1f} deg"
    ok = " **ok**" if r["ok"] else ""
    return (
        f"{r['mean_error_3d_m']:.3f} / {r['max_error_3d_m']:.2f}{t}, "
        f"{r['n_reached']}/{r['n_points']}{stops}, {r['energy_j']:.0f} J{ok}"
    )


def _table(rows, tally, timing) -> str:
    lines = ["| path | air | cascade | policy |", "|---|---|---|---|"]
    for path in dict.fromkeys(r["path"] for r in rows):
        for cond in dict.fromkeys(r["condition"] for r in rows):
            pair = {r["guidance"]: r for r in rows if r["path"] == path and r["condition"] == cond}
            lines.append(
                f"| {path} | {cond} | {_cell(pair['cascade'])} | {_cell(pair['policy'])} |"
            )
    lines += ["", writers.markdown_table(tally), "", writers.markdown_table(timing)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    np.set_printoptions(precision=4)
    main()
