"""Number formatting and small lookups shared by the study's writers."""

import numpy as np
import xarray as xr


def number(x, digits=3) -> str:
    """``x`` with ``digits`` decimals, ``n/a`` when it is not finite."""
    x = float(x)
    return "n/a" if not np.isfinite(x) else f"{x:.{digits}f}"


def mean_se(mean, se, digits=2, signed=False) -> str:
    """``mean ± se`` (the mean alone when se is undefined, ``n/a`` when the mean is)."""
    sign = "+" if signed else ""
    mean, se = float(mean), float(se)
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean:{sign}.{digits}f} ± {se:.{digits}f}" if np.isfinite(se) else f"{mean:{sign}.{digits}f}"


def interval(mean, se, digits=2) -> str:
    """``mean [lo, hi]``: the normal 95 % interval ``mean +- 1.96 se`` (the mean alone when se is undefined)."""
    mean, se = float(mean), float(se)
    if not np.isfinite(mean):
        return "n/a"
    if not np.isfinite(se):
        return f"{mean:+.{digits}f}"
    return f"{mean:+.{digits}f} [{mean - 1.96 * se:+.{digits}f}, {mean + 1.96 * se:+.{digits}f}]"


def markdown_table(rows, header) -> str:
    """The report's Markdown table (:func:`evaluation.report.markdown_table`), imported when first used."""
    from evaluation.report import markdown_table as table

    return table(rows, header)


def cell_mean(value: xr.DataArray, where) -> tuple[float, float, int]:
    """Mean, standard error (cells taken as independent) and count of ``value`` over the cells where ``where``."""
    v = value.where(where).values.ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.nan, np.nan, 0
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else np.nan, int(v.size)


def has_pair(ds, pair) -> bool:
    """Whether the analysis ``ds`` computed the (back-end, approximation) ``pair``."""
    return pair[0] in ds["backend"].values and pair[1] in ds["approximation"].values
