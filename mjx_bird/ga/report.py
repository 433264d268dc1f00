"""The GA-vs-cosine comparison: one table of error against cost, and its figures.

Reads the run folders of ``mjx-bird ga`` (their ``summary.json`` and ``trajectory.csv``) and
writes ``comparison.csv`` / ``comparison.md`` and the figures. The cosine generator reproduces its
own flight exactly at 360 evaluations (= 360 simulated degrees) per wingbeat; the GA/cosine cost
ratio at equal accuracy is the cost of the cheapest GA run whose error stays within a bound over
every degree, divided by the cosine's cost over the same degrees.
"""

from __future__ import annotations

import csv
import json
import os

import numpy as np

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


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, int):
        return f"{v:,}"
    return str(v)


def write_table(out: str, rows: list[dict], extra: list[dict] = (), bounds=(0.10, 0.05)) -> dict:
    """comparison.csv, comparison.md and comparison.json (rows + equal-accuracy ratios)."""
    os.makedirs(out, exist_ok=True)
    table = [{k: r.get(k, "") for k in COLUMNS} for r in [*rows, *extra]]
    tmp = os.path.join(out, ".comparison.csv.tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, COLUMNS)
        w.writeheader()
        w.writerows(table)
    os.replace(tmp, os.path.join(out, "comparison.csv"))
    ratios = {f"{b:g}": equal_accuracy_ratio(rows, b) for b in bounds}
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_fmt(r[k]) for k in COLUMNS) + " |" for r in table]
    lines.append("")
    for b, r in ratios.items():
        if r is None:
            lines.append(f"No GA run stays within {b} m of the reference at every degree.")
        else:
            lines.append(
                f"GA/cosine cost at equal accuracy (every degree within {b} m): {r['case']}, "
                f"{r['evaluation_ratio']:.3g}x in evaluations, {r['degree_ratio']:.3g}x in "
                f"simulated degrees, {r['wall_ratio']:.3g}x in wall time."
            )
    tmp = os.path.join(out, ".comparison.md.tmp")
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, os.path.join(out, "comparison.md"))
    summary = {"rows": table, "equal_accuracy": ratios}
    tmp = os.path.join(out, ".comparison.json.tmp")
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=1, default=float)
    os.replace(tmp, os.path.join(out, "comparison.json"))
    return summary


def plot(out: str, rows: list[dict], highlight: str | None = None) -> list[str]:
    """Figures: the highlighted (default: most accurate) GA run against the reference, side and
    top views; the error per degree of every run; error against cost. Returns the paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    best = next((r for r in rows if r["case"] == highlight), None) or min(
        rows, key=lambda r: r["max_error_m"]
    )
    t = best["trajectory"]  # degree, time, reference xyz, ga xyz, error
    paths = []
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    ax[0].plot(t[:, 2], t[:, 4], lw=3, alpha=0.5, label="reference (cosine + guidance)")
    ax[0].plot(t[:, 5], t[:, 7], "--", label=f"GA ({best['case']})")
    ax[0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0].legend()
    ax[1].plot(t[:, 2], t[:, 3], lw=3, alpha=0.5)
    ax[1].plot(t[:, 5], t[:, 6], "--")
    ax[1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    fig.tight_layout()
    paths.append(os.path.join(out, "ga_vs_reference.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(9, 4.5))
    for r in rows:
        tr = r["trajectory"]
        ax.semilogy(tr[:, 0], np.maximum(tr[:, 8], 1e-6), lw=1, label=r["case"])
    ax.set(
        xlabel="degree of wingbeat since the start",
        ylabel="|GA - reference| (m)",
        title="position error per degree",
    )
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(os.path.join(out, "error_per_degree.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in rows:
        ax.loglog(r["simulated_degrees"], r["max_error_m"], "o")
        ax.annotate(r["case"], (r["simulated_degrees"], r["max_error_m"]), fontsize=7)
    ax.set(
        xlabel="cost (simulated degrees)",
        ylabel="max error over every degree (m)",
        title="error against cost (the cosine: 360 degrees per wingbeat, error 0)",
    )
    fig.tight_layout()
    paths.append(os.path.join(out, "error_vs_cost.png"))
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
