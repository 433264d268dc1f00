"""The GA-vs-cosine comparison of several runs (``mjx_bird.runs.ga_runs`` writes each run's
folder): each run's row (``load_run``; ``whole_wingbeat_row`` for a whole-wingbeat method of
``mjx_bird.grad``), the cheapest run within an error bound at every degree and its cost ratios to
the cosine generator (``equal_accuracy_ratio``), and the table (``write_comparison``).
"""

from __future__ import annotations

import json
import os

import numpy as np

from mjx_bird.io import writers

#: The columns of a comparison row.
COLUMNS = (
    "case",
    "optimizer",
    "genes",
    "P",
    "G",
    "H",
    "score",
    "step",
    "degrees",
    "evaluations",
    "simulated_degrees",
    "run_s",
    "max_error_m",
    "mean_error_m",
    "evaluation_ratio",
    "degree_ratio",
    "wall_ratio",
)


def load_run(folder: str) -> dict:
    """One GA run's row (``COLUMNS``) from its folder, plus its trajectory."""
    with open(os.path.join(folder, "summary.json")) as f:
        s = json.load(f)
    m, c = s["measured"], s["config"]
    traj = np.loadtxt(os.path.join(folder, "trajectory.csv"), delimiter=",", skiprows=1, ndmin=2)
    return {
        "case": os.path.basename(os.path.normpath(folder)),
        "optimizer": c["optimizer"],
        "genes": c["genes"],
        "P": c["population_size"],
        "G": c["generations"],
        "H": c["horizon_degrees"],
        "score": c["score"],
        "step": c["step"] if c["optimizer"] == "paper_ga" else "-",
        "degrees": s["degrees"],
        "evaluations": m["ga"]["evaluations"],
        "simulated_degrees": m["ga"]["simulated_degrees"],
        "run_s": m["ga"]["run_s"],
        "max_error_m": m["position_error_m"]["max"],
        "mean_error_m": m["position_error_m"]["mean"],
        "evaluation_ratio": m["ratio"]["evaluations"],
        "degree_ratio": m["ratio"]["simulated_degrees"],
        "wall_ratio": m["ratio"]["wall"],
        "cosine_run_s": m["cosine"]["run_s"],
        "trajectory": traj,
    }


def equal_accuracy_ratio(rows: list[dict], bound_m: float) -> dict | None:
    """The cheapest run (in simulated degrees) whose max error is within ``bound_m``, and its
    cost ratios to the cosine generator; None if no run is."""
    ok = [r for r in rows if r["max_error_m"] is not None and r["max_error_m"] <= bound_m]
    if not ok:
        return None
    best = min(ok, key=lambda r: r["simulated_degrees"])
    return {
        "bound_m": bound_m,
        "case": best["case"],
        "evaluation_ratio": best["evaluation_ratio"],
        "degree_ratio": best["degree_ratio"],
        "wall_ratio": best["wall_ratio"],
    }


def write_comparison(out: str, rows: list[dict], bounds=(0.10, 0.05)) -> dict:
    """comparison.csv, comparison.md (the table and the GA/cosine cost ratios at equal
    accuracy) and comparison.json; returns what comparison.json holds."""
    os.makedirs(out, exist_ok=True)
    table = [{k: r.get(k, "") for k in COLUMNS} for r in rows]
    writers.write_dicts(os.path.join(out, "comparison.csv"), table)
    ratios = {f"{b:g}": equal_accuracy_ratio(rows, b) for b in bounds}
    lines = [writers.markdown_table(table), ""]
    for b, r in ratios.items():
        if r is None:
            lines.append(f"No GA run stays within {b} m of the reference at every degree.")
        else:
            lines.append(
                f"GA/cosine cost at equal accuracy (every degree within {b} m): {r['case']}, "
                f"{r['evaluation_ratio']:.3g}x in evaluations, {r['degree_ratio']:.3g}x in "
                f"simulated degrees, {r['wall_ratio']:.3g}x in wall time."
            )
    writers.write_text(os.path.join(out, "comparison.md"), "\n".join(lines) + "\n")
    summary = {"rows": table, "equal_accuracy": ratios}
    writers.write_json(os.path.join(out, "comparison.json"), summary, indent=1)
    return summary


def whole_wingbeat_row(case: str, result, desired, times, cosine_s_per_degree: float) -> dict:
    """A comparison row (``COLUMNS``) of a whole-wingbeat method of ``mjx_bird.grad``
    (``grad.Result``: CMA-ES or gradient descent over one gene set per wingbeat) on the same
    desired positions. Its evaluations are vehicles advanced one degree, so they count both
    units; its wall ratio is against the cosine generator's time per degree."""
    com = np.asarray(result.com)
    n = len(com)
    ref = np.asarray(desired)[:n]
    err = np.linalg.norm(com - ref, axis=1)
    traj = np.column_stack([np.arange(n), np.asarray(times)[:n], ref, com, err])
    return {
        "case": case,
        "optimizer": result.method,
        "genes": "mirrored",
        "P": result.settings.get("population_size", "-"),
        "G": result.settings.get("generations", result.settings.get("steps", "-")),
        "H": "wingbeat",
        "score": "sum",
        "step": "-",
        "degrees": n,
        "evaluations": int(result.evaluations),
        "simulated_degrees": int(result.evaluations),
        "run_s": float(result.run_s),
        "max_error_m": float(err.max()),
        "mean_error_m": float(err.mean()),
        "evaluation_ratio": result.evaluations / n,
        "degree_ratio": result.evaluations / n,
        "wall_ratio": result.run_s / max(cosine_s_per_degree * n, 1e-12),
        "cosine_run_s": cosine_s_per_degree * n,
        "trajectory": traj,
    }
