"""Figures of the EFE approximation analysis (:mod:`evaluation.efe_analysis`)."""

import warnings
from pathlib import Path

import arviz as az  # noqa: E402
import matplotlib.pyplot as plt
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from bandits.files import save_figure  # noqa: E402
from evaluation.efe_analysis import analysis_tree, summary_table  # noqa: E402


def backend_color(name: str):
    """The back-end's registry colour (:data:`inference.backends.BACKENDS`), or ``None`` (the next of the cycle)."""
    from inference.backends import BACKENDS

    entry = BACKENDS.get(name)
    return entry.color if entry is not None else None


def plot_error_distributions(ds: xr.Dataset, out) -> Path:
    """ArviZ forest plot of the relative EFE error per (approximation, back-end), over all states and arms."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        # the file's efe_error group as it is: every (state, arm) is one sample of a pair's error
        az.plot_forest(
            analysis_tree(ds),
            group="efe_error",
            var_names=["relative_error"],
            sample_dims=["state", "arm"],
            combined=True,
            point_estimate="median",
            ci_kind="eti",
            ci_probs=(0.5, 0.94),
        )
    fig = plt.gcf()
    fig.suptitle(
        "relative EFE error (G - G_ref) / |G_ref| over states and arms\n"
        "point: median, thick: 50 %, thin: 94 % equal-tailed interval; G_ref: Monte Carlo over long NUTS draws"
    )
    save_figure(fig, out, dpi=120)
    plt.close(fig)
    return Path(out)


def plot_agreement(ds: xr.Dataset, out) -> Path:
    """Heatmaps (back-end x approximation): EFE error, rank and choice agreement, action KL."""
    table = summary_table(ds)
    panels = [
        ("abs_relative_error", "mean |relative EFE error|", "magma_r"),
        ("rank_agreement", "Spearman rank agreement of arms", "viridis"),
        ("choice_agreement", "argmin G agrees with reference", "viridis"),
        ("action_kl", "KL(q_ref(a) || q(a))", "magma_r"),
    ]
    fig, axes = plt.subplots(1, 4, figsize=(17, 3.8), constrained_layout=True)
    backends, approx = list(ds["backend"].values), list(ds["approximation"].values)
    for ax, (var, title, cmap) in zip(axes, panels):
        values = table[var].transpose("backend", "approximation").values
        im = ax.imshow(values, cmap=cmap, aspect="auto")
        for i in range(len(backends)):
            for j in range(len(approx)):
                ax.text(
                    j,
                    i,
                    f"{values[i, j]:.2f}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if im.norm(values[i, j]) > 0.6 else "black",
                )
        ax.set_xticks(range(len(approx)), approx, rotation=30, ha="right")
        ax.set_yticks(range(len(backends)), backends)
        ax.set_title(title, fontsize=10)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.suptitle(f"agreement with the reference over {ds.sizes['state']} states x {ds.sizes['arm']} arms")
    save_figure(fig, out, dpi=120)
    plt.close(fig)
    return Path(out)


def plot_regret(ds: xr.Dataset, out) -> Path:
    """Final cumulative regret (mean ± 1 se) when each (back-end, approximation) drives the agent."""
    table = summary_table(ds)
    backends, approx = list(ds["backend"].values), list(ds["approximation"].values)
    fig, ax = plt.subplots(figsize=(9, 4), constrained_layout=True)
    width = 0.8 / len(backends)
    for i, name in enumerate(backends):
        x = np.arange(len(approx)) + (i - (len(backends) - 1) / 2) * width
        mean = table["final_regret"].sel(backend=name).values
        se = table["final_regret_se"].sel(backend=name).values
        ax.bar(x, mean, width, yerr=se, label=name, color=backend_color(name), capsize=2)
    ax.set_xticks(range(len(approx)), approx)
    ax.set_ylabel("final cumulative regret")
    runs = int(ds["final_regret"].count("regret_run").max())
    ax.set_title(f"AIF driven by each pair: {runs} runs, mean ± 1 se (same draws for every pair)")
    ax.legend(title="back-end", fontsize=8)
    save_figure(fig, out, dpi=120)
    plt.close(fig)
    return Path(out)


def plot_efe_scatter(ds: xr.Dataset, out) -> Path:
    """G of every (state, arm) against the reference, one panel per approximation, one colour per back-end."""
    approx = list(ds["approximation"].values)
    fig, axes = plt.subplots(1, len(approx), figsize=(3.4 * len(approx), 3.4), constrained_layout=True, squeeze=False)
    ref = ds["G_ref"].values.ravel()
    lo, hi = np.nanmin(ref), np.nanmax(ref)
    for ax, name in zip(axes[0], approx):
        for backend in ds["backend"].values:
            g = ds["G"].sel(approximation=name, backend=backend).values.ravel()
            ax.scatter(ref, g, s=8, alpha=0.6, label=str(backend), color=backend_color(str(backend)))
            lo, hi = min(lo, np.nanmin(g)), max(hi, np.nanmax(g))
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.8)
        ax.set_title(name)
        ax.set_xlabel("G reference (NUTS + MC)")
    axes[0, 0].set_ylabel("G of the pair")
    axes[0, 0].legend(fontsize=7)
    save_figure(fig, out, dpi=120)
    plt.close(fig)
    return Path(out)


def plot_all(ds: xr.Dataset, out_dir) -> list[Path]:
    """Every figure of the analysis into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [
        plot_error_distributions(ds, out_dir / "efe_error_forest.png"),
        plot_agreement(ds, out_dir / "agreement.png"),
        plot_efe_scatter(ds, out_dir / "efe_scatter.png"),
    ]
    if np.isfinite(ds["final_regret"].values).any():
        paths.append(plot_regret(ds, out_dir / "regret.png"))
    return paths
