"""Figures of the GA and the optimisers: best fitness per degree and its convergence
(``ga_fitness``), error against evaluations (``error_vs_evaluations``), a GA run beside its
reference (``ga_trajectory``) and the comparison of GA settings (``ga_comparison``).

Each function writes PNGs and returns their paths (``mjx_bird.viz.figures``: Agg, no pyplot).
"""

from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from mjx_bird.io import writers
from mjx_bird.viz.figures import new_figure, save_figure

_DEG_COLS = ("degree", "deg", "theta_deg", "theta", "wingbeat_angle")
_FIT_COLS = ("best_fitness", "best", "fitness", "mse", "error")
_GEN_COLS = ("generation", "gen")


def load_ga(csv_or_array):
    """(degrees (D,), best (D,), history (D, G) or None) from an array or a CSV file.

    Arrays: (D,) best per degree; (D, G) best so far per generation for each degree. CSV: with a
    header naming a degree column and a fitness column (and optionally a generation column, long
    format; a GA run's ``per_degree.csv`` reads as degree, best_fitness_m2), or
    plain numbers: one column (best per degree) or two (degree, best).
    """
    if isinstance(csv_or_array, (str, os.PathLike)):
        path = os.fspath(csv_or_array)
        with open(path) as f:
            first = f.readline()
        has_header = any(
            ch.isalpha()
            for ch in first.replace("e-", "")
            .replace("e+", "")
            .replace("nan", "")
            .replace("inf", "")
        )
        if has_header:
            data = np.genfromtxt(path, delimiter=",", names=True, dtype=float)
            cols = {n.lower(): n for n in data.dtype.names}
            dcol = next((cols[c] for c in _DEG_COLS if c in cols), None)
            fcol = next((cols[c] for c in _FIT_COLS if c in cols), None)
            if fcol is None:  # e.g. a GA run's per_degree.csv: best_fitness_m2
                fcol = next((cols[c] for c in cols if "fitness" in c), None)
            gcol = next((cols[c] for c in _GEN_COLS if c in cols), None)
            if fcol is None:
                raise ValueError(f"{path}: no fitness column (one of {_FIT_COLS})")
            fit = np.atleast_1d(data[fcol])
            deg = np.atleast_1d(data[dcol]) if dcol else np.arange(len(fit), dtype=float)
            if gcol is None:
                return deg, fit, None
            gen = np.atleast_1d(data[gcol]).astype(int)
            degs = np.unique(deg)
            G = gen.max() - gen.min() + 1
            hist = np.full((len(degs), G), np.nan)
            for d_, g_, f_ in zip(deg, gen - gen.min(), fit, strict=True):
                hist[np.searchsorted(degs, d_), g_] = f_
            hist = np.fmin.accumulate(np.where(np.isnan(hist), np.inf, hist), axis=1)
            return degs, hist.min(axis=1), hist
        arr = np.atleast_1d(np.loadtxt(path, delimiter=","))
        if arr.ndim == 2 and arr.shape[1] >= 2:
            return arr[:, 0], arr[:, 1], None
        arr = arr.reshape(-1)
        return np.arange(len(arr), dtype=float), arr, None
    arr = np.asarray(csv_or_array, float)
    if arr.ndim == 1:
        return np.arange(len(arr), dtype=float), arr, None
    if arr.ndim == 2:
        hist = np.fmin.accumulate(np.where(np.isnan(arr), np.inf, arr), axis=1)
        return np.arange(arr.shape[0], dtype=float), hist[:, -1], hist
    raise ValueError(
        f"GA fitness array must be (degrees,) or (degrees, generations), got {arr.shape}"
    )


def ga_fitness(csv_or_array, out: str) -> str:
    """GA best fitness (minimised: mean squared position error, m^2) per degree of wingbeat
    angle, log y; with a per-generation history, convergence curves of some degrees beside it."""
    deg, best, hist = load_ga(csv_or_array)
    floor = 1e-12
    fig = new_figure(12.0 if hist is not None else 8.0, 4.6)
    axes = fig.subplots(1, 2 if hist is not None else 1, squeeze=False)[0]
    ax = axes[0]
    ok = np.isfinite(best)
    ax.semilogy(deg[ok], np.maximum(best[ok], floor), color="tab:blue", lw=1.4, marker=".", ms=3)
    ax.set_xlabel("wingbeat angle \u0398 (deg)")
    ax.set_ylabel("best fitness (MSE, m$^2$)")
    ax.set_title("GA best fitness per degree", fontsize=11)
    ax.grid(alpha=0.3, which="both")
    if len(deg) > 1 and 45 < deg.max() <= 360:
        ax.set_xlim(0, 360)
        ax.set_xticks(range(0, 361, 45))
    if hist is not None:
        ax2 = axes[1]
        pick = np.unique(np.linspace(0, len(deg) - 1, min(8, len(deg))).round().astype(int))
        from matplotlib import colormaps

        cmap = colormaps["viridis"]
        for n, i in enumerate(pick):
            h = hist[i]
            g = np.flatnonzero(np.isfinite(h))
            ax2.semilogy(
                g,
                np.maximum(h[g], floor),
                color=cmap(n / max(len(pick) - 1, 1)),
                lw=1.3,
                label=f"\u0398 = {deg[i]:g}\u00b0",
            )
        ax2.set_xlabel("generation")
        ax2.set_ylabel("best fitness so far")
        ax2.set_title("convergence", fontsize=11)
        ax2.grid(alpha=0.3, which="both")
        ax2.legend(fontsize=8, ncol=2)
    fig.subplots_adjust(left=0.08, right=0.98, top=0.9, bottom=0.13, wspace=0.25)
    return save_figure(fig, out)


def error_vs_evaluations(out: str, curves, title: str = "") -> str:
    """RMS position error (m, sqrt of the best loss so far) against evaluations, log-log, one
    line per method. ``curves``: (label, evaluations, best loss m^2, note, degrees done) each; a
    single point is a marker, an "x" where the method diverged (``note``)."""
    fig = Figure(figsize=(8.5, 7.0), facecolor="white")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    for label, evals, best, note, n_done in curves:
        x = np.asarray(evals, float)
        y = np.sqrt(np.maximum(np.asarray(best, float), 1e-30))
        if len(x) > 1:
            ax.loglog(x, y, "-", label=label)
        elif note:
            ax.loglog(
                x,
                y,
                "x",
                ms=9,
                mew=2,
                label=f"{label}: diverged after {n_done} deg (RMS over those)",
            )
        else:
            ax.loglog(x, y, "o", ms=8, label=label)
    ax.set(
        xlabel="evaluations (vehicle advanced one degree)",
        ylabel="RMS position error over the wingbeat (m), best so far",
        title=title,
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.13))
    fig.tight_layout()
    path = os.path.join(out, "error_vs_evaluations.png")
    with writers.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path


def ga_trajectory(out_dir: str, ga, ref, fitness, title: str = "") -> str:
    """A GA run beside its reference: side and top views of the mass centre (m), the distance
    between them per degree and the best fitness per degree (m^2). ``ga``/``ref`` (n, 3);
    writes ``out_dir/trajectory.png``."""
    ga, ref, fitness = np.asarray(ga), np.asarray(ref), np.asarray(fitness)
    deg = np.arange(len(ga))
    fig = new_figure(11.0, 8.0)
    ax = fig.subplots(2, 2)
    ax[0, 0].plot(ref[:, 0], ref[:, 2], label="reference (desired)", lw=2)
    ax[0, 0].plot(ga[:, 0], ga[:, 2], "--", label="GA")
    ax[0, 0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0, 0].legend()
    ax[0, 1].plot(ref[:, 0], ref[:, 1], lw=2)
    ax[0, 1].plot(ga[:, 0], ga[:, 1], "--")
    ax[0, 1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    ax[1, 0].semilogy(deg, np.maximum(np.linalg.norm(ga - ref, axis=1), 1e-12))
    ax[1, 0].set(xlabel="degree of wingbeat", ylabel="|GA - reference| (m)", title="position error")
    ax[1, 1].semilogy(deg, np.maximum(fitness, 1e-20))
    ax[1, 1].set(xlabel="degree of wingbeat", ylabel="best fitness (m^2)", title="per-degree best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return save_figure(fig, os.path.join(out_dir, "trajectory.png"))


def ga_comparison(out_dir: str, rows: list[dict], highlight: str | None = None) -> list[str]:
    """Figures of the GA-vs-cosine comparison (``ga_comparison.load_run`` rows): the highlighted
    (default: most accurate) run against the reference, side and top views; every run's error
    per degree; max error against cost in simulated degrees. Returns the paths."""
    best = next((r for r in rows if r["case"] == highlight), None) or min(
        rows, key=lambda r: r["max_error_m"]
    )
    t = best["trajectory"]  # degree, time, reference xyz, GA xyz, error
    fig = new_figure(12.0, 4.2)
    ax = fig.subplots(1, 2)
    ax[0].plot(t[:, 2], t[:, 4], lw=3, alpha=0.5, label="reference (cosine + guidance)")
    ax[0].plot(t[:, 5], t[:, 7], "--", label=f"GA ({best['case']})")
    ax[0].set(xlabel="x (m)", ylabel="z (m)", title="side view")
    ax[0].legend()
    ax[1].plot(t[:, 2], t[:, 3], lw=3, alpha=0.5)
    ax[1].plot(t[:, 5], t[:, 6], "--")
    ax[1].set(xlabel="x (m)", ylabel="y (m)", title="top view")
    fig.tight_layout()
    paths = [save_figure(fig, os.path.join(out_dir, "ga_vs_reference.png"))]

    fig = new_figure(9.0, 4.5)
    ax = fig.subplots()
    for r in rows:
        tr = r["trajectory"]
        ax.semilogy(tr[:, 0], np.maximum(tr[:, 8], 1e-6), lw=1, label=r["case"])
    ax.set(
        xlabel="degree since the start",
        ylabel="|GA - reference| (m)",
        title="position error per degree",
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    paths.append(save_figure(fig, os.path.join(out_dir, "error_per_degree.png")))

    fig = new_figure(7.5, 4.8)
    ax = fig.subplots()
    for r in rows:
        ax.loglog(r["simulated_degrees"], r["max_error_m"], "o")
        ax.annotate(r["case"], (r["simulated_degrees"], r["max_error_m"]), fontsize=7)
    ax.set(
        xlabel="cost (simulated degrees)",
        ylabel="max error over every degree (m)",
        title="GA error against cost (cosine: 360 degrees per wingbeat, error 0)",
    )
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    paths.append(save_figure(fig, os.path.join(out_dir, "error_vs_cost.png")))
    return paths
