"""The paper's figures from results Datasets (PNG, matplotlib).

- :func:`plot_regret_split`: per policy, the runs whose final regret is above
  and below the overall mean, each group's mean and 1-sigma band (Fig. 10).
- :func:`plot_choice_traces`: the arm chosen at each step in the best and the
  worst run of two policies, over the oracle's choice, with preference
  switches marked (Figs. 11 and 13).
- :func:`plot_preference_schedules`: the preferred label over time per scenario (Fig. 12).
- :func:`plot_stuck_share`: the share of runs stuck or still exploring per
  policy, by both rules (:data:`STUCK_RULES`).

The regret figures plot the paper's realised regret unless told otherwise
(``variable``), and say which on their axes.
"""

import matplotlib.pyplot as plt
import numpy as np  # noqa: E402
import xarray as xr  # noqa: E402

from bandits.files import save_figure  # noqa: E402
from evaluation.metrics import stuck_by_site, stuck_runs  # noqa: E402
from evaluation.plots import policy_style, regret_label  # noqa: E402

#: The two rules for a run that is stuck or still exploring (:mod:`evaluation.metrics`):
#: by where it is at the end (works on the realised regret) and by its pseudo-regret rate.
STUCK_RULES = {
    "best-site": "chose the best site at fewer than half of the last 25 % of steps",
    "regret-rate": "late pseudo-regret rate > half the early rate (first/last 25 % of steps)",
}


def _learning_policies(ds):
    return [str(p) for p in ds["policy"].values if str(p) != "oracle"]


def _switches(ds):
    names = ds["target_name"].values
    return [t for t in range(1, len(names)) if names[t] != names[t - 1]]


def _save(fig, path):
    try:
        return save_figure(fig, path, dpi=110)
    finally:
        plt.close(fig)


def plot_regret_split(ds: xr.Dataset, path, title: str = "", variable: str = "realized_regret"):
    """Runs above and below the mean final regret, per policy, each with its mean and 1-sigma band."""
    policies = _learning_policies(ds)
    ncols = min(4, len(policies))
    nrows = -(-len(policies) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(3.2 * ncols, 2.9 * nrows), sharey=True, squeeze=False, constrained_layout=True)
    steps = ds["step"].values + 1
    for ax, name in zip(axes.ravel(), policies):
        reg = ds[variable].sel(policy=name).values
        final = reg[:, -1]
        high = final > final.mean()
        own = policy_style(name, ds)["color"] or "grey"
        for group, colour, label in ((high, "tab:cyan", "above mean"), (~high, own, "below mean")):
            if not group.any():
                continue
            mean, sd = reg[group].mean(0), reg[group].std(0)
            ax.plot(steps, reg[group].T, color=colour, lw=0.3, alpha=0.25)
            ax.plot(steps, mean, color=colour, lw=2, label=f"{label} ({group.mean():.0%})")
            ax.fill_between(steps, mean - sd, mean + sd, color=colour, alpha=0.2)
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7, frameon=False)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(policies) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel("step")
    for ax in axes[:, 0]:
        ax.set_ylabel(regret_label(variable), fontsize=8)
    fig.suptitle(title or "runs above and below the mean final regret")
    return _save(fig, path)


def plot_choice_traces(ds: xr.Dataset, path, policies=("aif", "softmax"), title: str = "", variable: str = "realized_regret"):
    """Chosen arm per step in the best and worst run (final ``variable``) of each policy, over the oracle's arm."""
    policies = [p for p in policies if p in ds["policy"].values]
    fig, axes = plt.subplots(
        2, len(policies), figsize=(5.5 * len(policies), 5.5), sharex=True, sharey=True, squeeze=False, constrained_layout=True
    )
    steps = ds["step"].values + 1
    best_arm = ds["psi"].values.argmax(-1)  # (run, step)
    site_names = [str(a) for a in ds["arm"].values]
    for j, name in enumerate(policies):
        final = ds[variable].sel(policy=name).isel(step=-1).values
        for i, (run, label) in enumerate(((int(final.argmin()), "good run"), (int(final.argmax()), "bad run"))):
            ax = axes[i, j]
            ax.scatter(steps, best_arm[run], s=28, facecolors="none", edgecolors="lightgrey", label="oracle's arm")
            ax.scatter(
                steps, ds["choice"].sel(policy=name).values[run], s=8, color=policy_style(name, ds)["color"] or "k", label=f"{name}'s arm"
            )
            for t in _switches(ds):
                ax.axvline(t + 0.5, color="green", ls=":", lw=1)
            ax.set_title(f"{name}, {label} (run {run}, final {variable.replace('_', ' ')} {final[run]:.1f})", fontsize=9)
            ax.set_yticks(range(len(site_names)))
            ax.set_yticklabels(site_names, fontsize=7)
            if i == 0 and j == 0:
                ax.legend(fontsize=7, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("step")
    fig.suptitle(title or "chosen site per step; green dotted lines: preference switches")
    return _save(fig, path)


def plot_preference_schedules(datasets: dict, path):
    """``p(o)`` of the preferred label over steps for each scenario, the target named at each switch."""
    fig, axes = plt.subplots(len(datasets), 1, figsize=(8, 1.8 * len(datasets) + 0.6), squeeze=False, constrained_layout=True)
    for ax, (name, ds) in zip(axes[:, 0], datasets.items()):
        pref = ds["preference"].values  # (step, outcome)
        labels = [str(o) for o in ds["outcome"].values]
        im = ax.imshow(
            pref.T,
            aspect="auto",
            cmap="Greens",
            vmin=0,
            vmax=1,
            interpolation="nearest",
            extent=(0.5, pref.shape[0] + 0.5, len(labels) - 0.5, -0.5),
        )
        ax.set_yticks(range(len(labels)))
        ax.set_yticklabels(labels, fontsize=6)
        targets = ds["target_name"].values
        for t in [0, *_switches(ds)]:
            ax.text(t + 1.5, -0.8, str(targets[t]), fontsize=7, va="bottom")
        ax.set_title(f"{name}", fontsize=9, pad=12)
    axes[-1, 0].set_xlabel("step")
    fig.colorbar(im, ax=axes[:, 0], label="preference p(o)", fraction=0.03)
    return _save(fig, path)


def stuck_share(ds: xr.Dataset, rule: str = "best-site") -> dict:
    """``policy -> share of runs stuck or still exploring`` by ``rule`` (:data:`STUCK_RULES`).

    ``"best-site"``: :func:`evaluation.metrics.stuck_by_site` on the chosen
    sites and ``best_site``; ``"regret-rate"``: :func:`evaluation.metrics.stuck_runs`
    on the per-step pseudo-regret.
    """
    if rule not in STUCK_RULES:
        raise ValueError(f"unknown stuck rule {rule!r}; choose one of {', '.join(STUCK_RULES)}")
    if rule == "best-site":
        best = ds["best_site"].values
        return {name: float(stuck_by_site(ds["choice"].sel(policy=name).values, best).mean()) for name in _learning_policies(ds)}
    return {name: float(stuck_runs(ds["regret"].sel(policy=name).values).mean()) for name in _learning_policies(ds)}


def plot_stuck_share(datasets: dict, path, paper_share: float = 0.35):
    """Bars of the stuck share per policy and scenario, one panel per rule, the paper's 35 % as a line."""
    fig, axes = plt.subplots(len(STUCK_RULES), 1, figsize=(9, 3.2 * len(STUCK_RULES)), sharex=True, constrained_layout=True)
    names = list(datasets)
    policies = list(dict.fromkeys(p for ds in datasets.values() for p in _learning_policies(ds)))
    width = 0.8 / len(names)
    for ax, (rule, text) in zip(np.atleast_1d(axes), STUCK_RULES.items()):
        for i, scen in enumerate(names):
            share = stuck_share(datasets[scen], rule)
            ax.bar(np.arange(len(policies)) + i * width, [share.get(p, np.nan) for p in policies], width, label=scen)
        ax.axhline(paper_share, color="k", ls="--", lw=1, label=f"paper: about {paper_share:.0%} (stationary)")
        ax.set_ylim(0, 1)
        ax.set_ylabel("share of runs")
        ax.set_title(f"{rule}: {text}", fontsize=9)
        ax.legend(fontsize=8, frameon=False)
    ax.set_xticks(np.arange(len(policies)) + width * (len(names) - 1) / 2)
    ax.set_xticklabels(policies, rotation=30, ha="right", fontsize=8)
    return _save(fig, path)
