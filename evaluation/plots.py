"""Figures of results: cumulative regret per policy with 1-sigma bands."""

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import xarray as xr  # noqa: E402

#: A fixed colour per policy so figures compare at a glance.
COLORS = {"oracle": "black", "aif": "tab:orange", "softmax": "gold", "ts": "tab:blue", "ucb": "tab:green", "egreedy": "tab:purple"}


def plot_cumulative_regret(ds: xr.Dataset, out=None, *, title: str | None = None, variable: str = "cumulative_regret"):
    """Mean ``variable`` over runs with a 1-sigma band, one line per policy.

    Returns the matplotlib Figure; writes a PNG when ``out`` is given.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    steps = ds["step"].values + 1
    for name in ds["policy"].values:
        reg = ds[variable].sel(policy=name)
        mean, sd = reg.mean("run").values, reg.std("run").values
        color = COLORS.get(str(name))
        ax.plot(steps, mean, label=str(name), color=color, lw=2)
        ax.fill_between(steps, mean - sd, mean + sd, color=color, alpha=0.15)
    if "target_name" in ds and len(set(ds["target_name"].values)) > 1:
        names = ds["target_name"].values
        for t in range(1, len(names)):
            if names[t] != names[t - 1]:
                ax.axvline(t + 0.5, color="green", ls=":", lw=1)
    ax.set_xlabel("decision step t")
    ax.set_ylabel("cumulative pseudo-regret" if variable == "cumulative_regret" else variable.replace("_", " "))
    ax.set_title(title or f"{ds.sizes['run']} runs, mean ± 1 sd")
    ax.legend(frameon=False, ncol=2)
    ax.grid(alpha=0.3)
    if out is not None:
        Path(out).parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(out, dpi=120)
        plt.close(fig)
    return fig
