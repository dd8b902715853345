"""The analysis file: an ArviZ DataTree in netCDF groups, written atomically and read back."""

import xarray as xr

from bandits.netcdf import check_format
from evaluation.approximation_study.calibration import COEFFICIENT_MEASURES
from evaluation.approximation_study.exploration import CURVES, PER_RUN

#: Title of an analysis file (``attrs["title"]``).
TITLE = "aif-cmab EFE approximation analysis"


#: The groups of an analysis file and the variables of the in-memory Dataset each holds.
GROUPS = {
    "efe": (
        "G",
        "risk",
        "ambiguity",
        "q",
        "G_ref",
        "G_ref_se",
        "q_ref",
        "risk_ref",
        "ambiguity_ref",
        "G_refbelief",
        "risk_refbelief",
        "ambiguity_refbelief",
        "q_refbelief",
    ),
    "calibration": tuple(f"calib_{name}" for name in COEFFICIENT_MEASURES),
    "exploration": tuple(f"explore_{name}" for name in PER_RUN + CURVES),
    "gamma_grid": ("grid_regret", "best_gamma", "best_gamma_regret"),
    "efe_error": ("relative_error",),
    "metrics": (
        "choice_agreement",
        "rank_agreement",
        "action_kl",
        "final_regret",
        "regret_seconds",
        "reference_rhat",
        "reference_ess_bulk",
    ),
    "states": ("n_obs", "history_context", "history_observed", "history_mask", "context", "preference"),
}


#: In-memory name -> ``sample_stats`` name of the reference NUTS run's statistics.
SAMPLE_STATS = {
    "ref_diverging": "diverging",
    "ref_accept_prob": "acceptance_rate",
    "ref_tree_depth": "tree_depth",
    "ref_step_size": "step_size",
}


def analysis_tree(ds: xr.Dataset) -> xr.DataTree:
    """The analysis Dataset as an ArviZ DataTree: the groups of :data:`GROUPS`, ``posterior`` and ``sample_stats``.

    The root holds the attributes (config, timings, versions, provenance).
    ``posterior`` holds the kept reference draws as ``theta`` (softmax arm:
    dims ``chain, draw, state, arm, coef, outcome``) or ``latent`` (another
    model's unconstrained latent), absent when none were kept.
    """
    children = {group: xr.DataTree(ds[[v for v in names if v in ds]]) for group, names in GROUPS.items()}
    draws = [v for v in ("ref_theta", "ref_latent") if v in ds]
    if draws:
        posterior = ds[draws].rename({v: v.removeprefix("ref_") for v in draws})
        posterior.attrs["description"] = "reference NUTS draws per (state, arm), thinned evenly (kept_draw: each draw's index in its chain)"
        children["posterior"] = xr.DataTree(posterior)
        stats = ds[[v for v in SAMPLE_STATS if v in ds]].rename({k: v for k, v in SAMPLE_STATS.items() if k in ds})
        children["sample_stats"] = xr.DataTree(stats)
    root = xr.Dataset(attrs=ds.attrs)
    return xr.DataTree(root, children=children)


def write_analysis(ds: xr.Dataset, path):
    """Write the analysis atomically as netCDF groups (:func:`analysis_tree`); returns the path."""
    from bandits.netcdf import write_netcdf

    return write_netcdf(analysis_tree(ds), path)


def open_analysis(path) -> xr.Dataset:
    """Read an analysis file (grouped, or an older one-group file) back into the in-memory Dataset.

    Raises
    ------
    ValueError
        For a missing file, or a file that is not an analysis (an experiment's
        results are named as such).
    """
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        raise ValueError(f"no such analysis file: {path}")
    try:
        tree = xr.open_datatree(path, engine="netcdf4").load()
    except (OSError, ValueError, RuntimeError, KeyError) as err:
        raise ValueError(
            f"{path} is not a readable analysis file ({str(err).splitlines()[0] if str(err) else type(err).__name__})"
        ) from None
    attrs = dict(tree.attrs)
    if attrs.get("title") != TITLE:
        if "cumulative_regret" in tree.to_dataset():
            raise ValueError(
                f"{path} is an experiment results file (aif-cmab run), not an EFE analysis; open it with evaluation.open_results"
            )
        raise ValueError(f"{path} is not an aif-cmab EFE analysis file (no attribute title = {TITLE!r})")
    check_format(attrs, "analysis", path)
    if not tree.children:  # an older file: every variable in the root group
        return tree.to_dataset()
    parts = [tree[g].to_dataset() for g in GROUPS if g in tree.children]
    if "posterior" in tree.children:
        post = tree["posterior"].to_dataset()
        parts.append(post.rename({v: f"ref_{v}" for v in post.data_vars}))
        stats = tree["sample_stats"].to_dataset()
        parts.append(stats.rename({v: k for k, v in SAMPLE_STATS.items() if v in stats}))
    ds = xr.merge(parts, combine_attrs="drop_conflicts", compat="override", join="outer")
    for part in parts:  # merge drops per-variable attributes that differ: keep each variable's own
        for name in part.data_vars:
            ds[name].attrs = part[name].attrs
    ds.attrs = attrs
    return ds


def require_groups(path, groups) -> xr.DataTree:
    """Open an analysis file as a DataTree and check it has ``groups``; a missing one is a clear error."""
    tree = xr.open_datatree(path, engine="netcdf4")
    missing = [g for g in groups if g not in tree.children]
    if missing:
        raise ValueError(
            f"{path} has no group {', '.join(missing)}: it was written by an older aif-cmab "
            "(one group) or with keep_draws = 0; run aif-cmab analyze-efe again"
        )
    return tree
