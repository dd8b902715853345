"""Figures of results: cumulative regret per policy with 1-sigma bands."""

import matplotlib.pyplot as plt
import xarray as xr  # noqa: E402

from bandits.files import save_figure  # noqa: E402

#: Axis label of each regret variable (the definitions: :mod:`evaluation.metrics`).
REGRET_LABELS = {
    "realized_regret": "cumulative realised regret\n(oracle reward − policy reward)",
    "site_regret": "cumulative site regret (eq. 2)\nΣ ψ*(f_t) − ψ_{a_t}(f_t)",
    "cumulative_regret": "cumulative pseudo-regret\nΣ ψ*_t − ψ_{a_t,t} at the pixels shown",
}


def policy_style(name: str, ds: xr.Dataset | None = None) -> dict:
    """Colour of the policy labelled ``name`` (of results ``ds``): its kind's registry colour
    (:data:`bandits.policies.POLICIES`, fixed so that figures compare at a glance), dashed for a classic policy on
    the running mean (:func:`evaluation.results.policy_facts`)."""
    from bandits.policies import POLICIES
    from evaluation.results import policy_facts

    facts = policy_facts(ds, name)
    entry = POLICIES.get(facts["kind"])
    return {"color": entry.color if entry is not None else None, "ls": "--" if facts["statistics"] == "running" else "-"}


def regret_label(variable: str) -> str:
    """The axis label of a regret variable."""
    return REGRET_LABELS.get(variable, variable.replace("_", " "))


def plot_cumulative_regret(ds: xr.Dataset, out=None, *, title: str | None = None, variable: str = "realized_regret"):
    """Mean ``variable`` (the paper's realised regret by default) over runs with a 1-sigma band, one line per policy.

    Returns the matplotlib Figure; writes a PNG when ``out`` is given.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5), constrained_layout=True)
    steps = ds["step"].values + 1
    for name in ds["policy"].values:
        reg = ds[variable].sel(policy=name)
        mean, sd = reg.mean("run").values, reg.std("run").values
        style = policy_style(name, ds)
        (line,) = ax.plot(steps, mean, label=str(name), lw=2, **style)
        ax.fill_between(steps, mean - sd, mean + sd, color=line.get_color(), alpha=0.12)
    if "target_name" in ds and len(set(ds["target_name"].values)) > 1:
        names = ds["target_name"].values
        for t in range(1, len(names)):
            if names[t] != names[t - 1]:
                ax.axvline(t + 0.5, color="green", ls=":", lw=1)
    ax.set_xlabel("decision step t")
    ax.axhline(0.0, color="grey", lw=0.8)
    ax.set_ylabel(regret_label(variable))
    ax.set_title(title or f"{ds.sizes['run']} runs, mean ± 1 sd")
    ax.legend(frameon=False, ncol=2)
    ax.grid(alpha=0.3)
    if out is not None:
        save_figure(fig, out, dpi=120)
        plt.close(fig)
    return fig
