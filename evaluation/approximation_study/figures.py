"""The study's figures, drawn from its tables (:func:`~evaluation.approximation_study.summary.study_tables`)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bandits.files import save_figure
from evaluation.approximation_study.decomposition import TERMS

TERM_TITLES = {"G": "G", "risk": "risk", "ambiguity": "ambiguity", "info_gain": "information gain"}


#: Line styles by back-end (colours by approximation), so 25 pairs stay legible.
STYLES = ("-", "--", ":", "-.", (0, (5, 1, 1, 1, 1, 1)))


def _style(ds, backend, approximation) -> dict:
    """Colour by approximation, line style by back-end."""
    i = [str(b) for b in ds["backend"].values].index(str(backend))
    j = [str(a) for a in ds["approximation"].values].index(str(approximation))
    return {"color": f"C{j}", "linestyle": STYLES[i % len(STYLES)]}


def _pairs(ds):
    return [(str(b), str(a)) for b in ds["backend"].values for a in ds["approximation"].values]


def plot_error_sources(tables, ds, path):
    """Mean absolute EFE error from the belief and from the integral, per pair and term, unvisited and visited arms."""
    dec = tables["decomposition"]
    pairs = _pairs(ds)
    fig, axes = plt.subplots(2, len(TERMS), figsize=(4.2 * len(TERMS), 7.5), sharey="col", squeeze=False)
    y = np.arange(len(pairs))
    for row, flag in enumerate((False, True)):
        for col, term in enumerate(TERMS):
            ax = axes[row, col]
            for k, (source, color) in enumerate((("belief", "tab:blue"), ("integral", "tab:orange"), ("total", "0.3"))):
                values = [
                    float(dec[f"abs_{term}_{source}"].sel(visited=flag, backend=b, approximation=a))
                    if source != "integral"
                    else float(dec[f"abs_{term}_integral"].sel(visited=flag, approximation=a))
                    for b, a in pairs
                ]
                ax.barh(y + (k - 1) * 0.27, values, height=0.27, color=color, label=source)
            ax.set_yticks(y, [f"{b} + {a}" for b, a in pairs], fontsize=7)
            ax.invert_yaxis()
            ax.set_title(
                f"{TERM_TITLES[term]}, {'visited' if flag else 'unvisited'} arms ({int(dec['n_arms'].sel(visited=flag))})", fontsize=9
            )
            ax.set_xlabel("mean |error| (nats)")
    axes[0, 0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_calibration(tables, ds, path):
    """The coefficient sd ratio and the 50 % / 90 % coverage per back-end against the arm's observation count."""
    cal = tables["calibration"]
    labels = [str(v) for v in cal["n_bin"].values]
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    x = np.arange(len(labels))
    for b in ds["backend"].values:
        for ax, (var, ideal) in zip(axes, (("calib_sd_ratio_coef", 1.0), ("calib_coverage_50", 0.5), ("calib_coverage_90", 0.9))):
            if var in cal:
                ax.plot(x, cal[var].sel(backend=b).values, marker="o", label=str(b))
                ax.axhline(ideal, color="0.6", lw=0.8, ls="--")
                ax.set_title(var.removeprefix("calib_").replace("_", " "), fontsize=10)
                ax.set_xticks(x, labels)
                ax.set_xlabel("observations at the arm")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_exploration(ds, path, window: int = 5):
    """Best-site rate, q(a)'s entropy and the mass on unvisited sites over the steps, per pair (moving mean;
    colour: approximation, line style: back-end)."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    kernel = np.ones(window) / window
    for b, a in _pairs(ds):
        for ax, var in zip(axes, ("explore_best_rate", "explore_action_entropy", "explore_unvisited_mass")):
            curve = ds[var].sel(backend=b, approximation=a).values
            smooth = np.convolve(curve, kernel, mode="valid") if curve.size >= window else curve
            ax.plot(np.arange(smooth.size) + (curve.size - smooth.size), smooth, lw=1.2, label=f"{b} + {a}", **_style(ds, b, a))
            ax.set_title(var.removeprefix("explore_").replace("_", " "), fontsize=10)
            ax.set_xlabel("step")
    axes[0].legend(fontsize=6, ncol=2)
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_regret(tables, ds, path):
    """Final regret per pair at the analysis' gamma and at its best gamma (mean +- se), and the tuning curves."""
    pairs = _pairs(ds)
    has_grid = "best_gamma" in tables
    fig, axes = plt.subplots(1, 2 if has_grid else 1, figsize=(13 if has_grid else 7, 4.2), squeeze=False)
    ax = axes[0, 0]
    y = np.arange(len(pairs))
    r = tables["regret"]
    ax.errorbar(
        [float(r["mean"].sel(backend=b, approximation=a)) for b, a in pairs],
        y - 0.15,
        xerr=[float(r["se"].sel(backend=b, approximation=a)) for b, a in pairs],
        fmt="o",
        label="paper's gamma",
    )
    if has_grid:
        g = tables["best_gamma"]
        ax.errorbar(
            [float(g["mean"].sel(backend=b, approximation=a)) for b, a in pairs],
            y + 0.15,
            xerr=[float(g["se"].sel(backend=b, approximation=a)) for b, a in pairs],
            fmt="s",
            label="own best gamma",
        )
        tune = axes[0, 1]
        for b, a in pairs:
            curve = g["tuning"].sel(backend=b, approximation=a).values
            tune.plot(ds["gamma"].values, curve, marker=".", label=f"{b} + {a}", **_style(ds, b, a))
        tune.set_xscale("log")
        tune.set_xlabel("gamma")
        tune.set_ylabel("mean final regret, tuning draws")
        tune.legend(fontsize=6, ncol=2)
    ax.set_yticks(y, [f"{b} + {a}" for b, a in pairs], fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("final regret")
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def plot_study(tables, ds, folder) -> dict:
    """Every figure into ``folder``; returns ``{name: path}``."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = {name: folder / f"{name}.png" for name in ("error_sources", "calibration", "exploration", "regret")}
    plot_error_sources(tables, ds, paths["error_sources"])
    plot_calibration(tables, ds, paths["calibration"])
    plot_exploration(ds, paths["exploration"])
    plot_regret(tables, ds, paths["regret"])
    return paths
