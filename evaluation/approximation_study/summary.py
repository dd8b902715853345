r"""The study's tables as xarray Datasets, each number a reduction of named analysis variables.

:func:`study_tables` gathers what ``ANALYSIS.md`` prints:

- ``decomposition``: :func:`~evaluation.approximation_study.decomposition.decomposition_summary`;
- ``calibration``: per (backend, n bin) the means of ``calib_*`` and, per pair,
  the predictive distance and unseen-label mass;
- ``exploration``: per pair the run means of ``explore_*`` (with standard errors)
  and the curves' means;
- ``regret``: per pair the final regret at the analysis' gamma and, with a grid,
  at the pair's best gamma, each with the paired difference against the
  reference pair (:data:`~evaluation.efe_analysis.REFERENCE_PAIR`);
- ``unvisited_gap``: per pair, :math:`\Delta = [\bar G_{\text{unvisited}} - \bar G_{\text{visited}}]_{b,a} - [\cdot]^\star`
  averaged over states with both kinds of arm: positive when the pair
  disfavours the sites it has not sampled more than the reference EFE does.
"""

import numpy as np
import xarray as xr

from evaluation.approximation_study.calibration import COEFFICIENT_MEASURES, predictive_calibration
from evaluation.approximation_study.decomposition import decomposition_summary
from evaluation.approximation_study.exploration import CURVES, PER_RUN

#: Bins of the arms' observation counts in the calibration table (lower edges; the last is open).
N_BINS = (0, 1, 6, 21, 51)


def _tuning_dim(grid_regret: xr.DataArray) -> str:
    """The run dim of ``grid_regret``: ``tuning_run``, or ``regret_run`` in files written before ``tuning_runs``."""
    return "tuning_run" if "tuning_run" in grid_regret.dims else "regret_run"


def n_bin_labels(edges=N_BINS) -> list[str]:
    """``["0", "1-5", ..., ">= 51"]`` for the bins of :data:`N_BINS`."""
    labels = []
    for lo, hi in zip(edges, list(edges[1:]) + [None]):
        labels.append(f">= {lo}" if hi is None else (str(lo) if hi == lo + 1 else f"{lo}-{hi - 1}"))
    return labels


def _se(x: xr.DataArray, dim: str) -> xr.DataArray:
    n = x.count(dim)
    return x.std(dim, ddof=1) / np.sqrt(n.where(n > 1))


def paired(regret: xr.DataArray, reference: tuple) -> xr.Dataset:
    """Mean and se of ``regret`` over runs, and of its paired difference against the ``reference`` pair."""
    b0, a0 = reference
    if b0 in regret["backend"].values and a0 in regret["approximation"].values:
        d = regret - regret.sel(backend=b0, approximation=a0)
    else:  # the reference pair was not run: no paired difference
        d = xr.full_like(regret, np.nan)
    return xr.Dataset(
        {"mean": regret.mean("regret_run"), "se": _se(regret, "regret_run"), "diff": d.mean("regret_run"), "diff_se": _se(d, "regret_run")}
    )


def calibration_table(ds: xr.Dataset) -> xr.Dataset:
    """Per (backend, n bin): means of the coefficient measures; per (backend, approximation, n bin): predictive measures."""
    n = ds["n_obs"]
    edges = np.r_[N_BINS, np.inf]
    index = xr.apply_ufunc(np.digitize, n, kwargs={"bins": edges[1:-1]}).rename("n_bin")
    pred = predictive_calibration(ds)
    parts = {f"calib_{m}": ds[f"calib_{m}"] for m in COEFFICIENT_MEASURES if f"calib_{m}" in ds}
    parts.update({k: pred[k] for k in pred.data_vars})
    rows = []
    for i in range(len(N_BINS)):
        where = index == i
        rows.append(xr.Dataset({k: v.where(where).mean(("state", "arm")) for k, v in parts.items()}).assign(n_arms=int(where.sum())))
    return xr.concat(rows, dim="n_bin").assign_coords(n_bin=n_bin_labels())


def exploration_table(ds: xr.Dataset) -> xr.Dataset:
    """Per pair: mean and se over runs of each per-run measure, and the mean over steps of each curve."""
    out = {}
    for m in PER_RUN:
        out[m] = ds[f"explore_{m}"].mean("regret_run")
        out[f"{m}_se"] = _se(ds[f"explore_{m}"], "regret_run")
    for m in CURVES:
        out[m] = ds[f"explore_{m}"].mean("regret_step")
    return xr.Dataset(out)


def unvisited_gap(ds: xr.Dataset) -> xr.Dataset:
    """The module docstring's Delta per pair, its standard error over states, and the states it averages."""
    visited = ds["n_obs"] > 0
    both = visited.any("arm") & (~visited).any("arm")

    def gap(g):
        return g.where(~visited).mean("arm") - g.where(visited).mean("arm")

    delta = (gap(ds["G"]) - gap(ds["G_ref"])).where(both)
    return xr.Dataset({"gap": delta.mean("state"), "gap_se": _se(delta, "state"), "n_states": int(both.sum())})


def study_tables(ds: xr.Dataset, reference: tuple) -> dict:
    """The tables of the module docstring, keyed by name (``regret`` lacks the best-gamma part without a grid)."""
    regret = paired(ds["final_regret"], reference)
    tables = {
        "decomposition": decomposition_summary(ds),
        "calibration": calibration_table(ds),
        "exploration": exploration_table(ds),
        "regret": regret,
        "unvisited_gap": unvisited_gap(ds),
    }
    if "best_gamma_regret" in ds:
        tables["best_gamma"] = paired(ds["best_gamma_regret"], reference).assign(
            best_gamma=ds["best_gamma"], tuning=ds["grid_regret"].mean(_tuning_dim(ds["grid_regret"]))
        )
    return tables
