"""Figures of a preference fit (:mod:`evaluation.logs.inverse_aif`) and of an off-policy evaluation (:mod:`evaluation.logs.off_policy`)."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import xarray as xr

from bandits.files import save_figure
from evaluation.logs.off_policy import ESTIMATORS


def plot_fit(tree: xr.DataTree, out, *, truth: dict | None = None) -> Path:
    """Posterior of gamma, of p_target (or the preference) and of each segment's target; ``truth`` marks known values."""
    post = tree["posterior"].to_dataset()
    truth = truth or {}
    target_model = "target_probs" in post
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6))
    group_dim = post["gamma"].dims[-1]
    for g in post[group_dim].values[:8]:
        axes[0].hist(post["gamma"].sel({group_dim: g}).values.ravel(), bins=40, alpha=0.5, density=True, label=f"{group_dim} {g}")
    axes[0].set(xlabel="gamma (precision)", ylabel="posterior density", title="precision")
    if "gamma" in truth:
        axes[0].axvline(truth["gamma"], color="k", ls="--", label="truth")
    axes[0].legend(fontsize=7)
    labels = list(post["outcome"].values)
    if target_model:
        for g in post[group_dim].values[:8]:
            axes[1].hist(post["p_target"].sel({group_dim: g}).values.ravel(), bins=40, alpha=0.5, density=True)
        axes[1].set(xlabel="p_target", title="preference on the target")
        if "p_target" in truth:
            axes[1].axvline(truth["p_target"], color="k", ls="--")
        probs = post["target_probs"].mean(("chain", "draw")).values  # (segment, outcome)
        title = "posterior of each segment's target"
    else:
        mean = post["preference"].mean(("chain", "draw")).values
        lo, hi = post["preference"].quantile([0.05, 0.95], ("chain", "draw")).values
        x = np.arange(len(labels))
        axes[1].errorbar(x, mean[0], yerr=[mean[0] - lo[0], hi[0] - mean[0]], fmt="o")
        axes[1].set(xticks=x, title="preference of segment 0 (90 % interval)")
        axes[1].set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
        probs = mean
        title = "posterior mean preference per segment"
    image = axes[2].imshow(probs[:40], aspect="auto", cmap="viridis", vmin=0, vmax=1)
    axes[2].set_yticks(np.arange(min(len(probs), 40)))
    axes[2].set(xticks=np.arange(len(labels)), ylabel="segment", title=title)
    axes[2].set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
    logged = tree.attrs.get("segment_logged_target")
    if logged is not None:
        logged = np.atleast_1d(np.asarray(logged))[:40]
        axes[2].scatter(logged, np.arange(len(logged)), marker="x", color="r", s=15, label="logged target")
        axes[2].legend(fontsize=7, loc="lower right")
    fig.colorbar(image, ax=axes[2])
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return Path(out)


def plot_evaluation(ds: xr.Dataset, out) -> Path:
    """Each target policy's estimates with 95 % intervals, the truth (simulated logs) and the behaviour's own rate."""
    names = list(ds["policy"].values)
    fig, ax = plt.subplots(figsize=(1.8 + 1.6 * len(names), 3.8))
    shown = [e for e in ESTIMATORS if e != "wpdis"]
    width = 0.8 / len(shown)
    for i, est in enumerate(shown):
        x = np.arange(len(names)) + (i - (len(shown) - 1) / 2) * width
        v = ds["value"].sel(estimator=est).values
        se = ds["se"].sel(estimator=est).values
        own = est == "pdis"  # another estimand: the target's own trajectory
        ax.errorbar(
            x,
            v,
            yerr=1.96 * np.nan_to_num(se),
            fmt="s" if own else "o",
            mfc="none" if own else None,
            ms=4,
            capsize=2,
            label="pdis (its own trajectory)" if own else est,
        )
    truth = ds["truth"].values
    if np.any(np.isfinite(truth)):
        ax.scatter(np.arange(len(names)), truth, marker="_", s=900, color="k", zorder=3, label="truth (every site's outcome)")
    ax.axhline(float(ds.attrs.get("behaviour_rate", np.nan)), color="grey", ls=":", label=f"behaviour ({ds.attrs.get('behaviour', '?')})")
    ax.set(xticks=np.arange(len(names)), ylabel="hit rate of the target per decision", ylim=(-0.05, 1.05))
    ax.set_xticklabels(names)
    ax.set_title("off-policy value on the log's histories (95 % intervals)")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, out, dpi=110)
    plt.close(fig)
    return Path(out)
