"""The analysis' summary: per pair, the agreement metrics and the regret with its paired difference."""

import json

import numpy as np
import xarray as xr

from evaluation.efe_analysis.config import REFERENCE_PAIR


def paired_regret_difference(ds: xr.Dataset, reference: tuple = REFERENCE_PAIR) -> xr.Dataset:
    r"""Final regret of every pair minus the reference pair's, run by run, with its standard error.

    Every pair's experiment sees the same draws (run ``r`` of one pair faces
    the contexts and outcomes of run ``r`` of any other), so the difference is
    paired: :math:`d_r = R_r(b, a) - R_r(b_0, a_0)`, its mean
    :math:`\bar d` and standard error :math:`s_d / \sqrt{n}` with
    :math:`s_d` the sample standard deviation (ddof 1) of the :math:`n` runs.
    The shared draws cancel from :math:`s_d` only as far as the two pairs'
    regrets stay correlated: once their decisions part, the runs face the
    same draws at different sites. At 100 runs x 150 steps on the default
    instance :math:`s_d / \sqrt{n}` came out about as large as either
    regret's own standard error (0.56-1.1 against 0.55-1.05).

    Returns a Dataset with ``regret_difference`` and ``regret_difference_se``
    over (backend, approximation), NaN where the reference pair was not run.
    """
    regret = ds["final_regret"]
    b0, a0 = reference
    if b0 not in ds["backend"].values or a0 not in ds["approximation"].values:
        nan = xr.full_like(regret.isel(regret_run=0), np.nan).drop_vars("regret_run", errors="ignore")
        return xr.Dataset({"regret_difference": nan, "regret_difference_se": nan})
    d = regret - regret.sel(backend=b0, approximation=a0)
    n = d.count("regret_run")
    return xr.Dataset(
        {
            "regret_difference": d.mean("regret_run"),
            "regret_difference_se": d.std("regret_run", ddof=1) / np.sqrt(n.where(n > 1)),
        }
    )


def summary_table(ds: xr.Dataset) -> xr.Dataset:
    """Per (backend, approximation): mean absolute relative EFE error, rank and choice agreement, mean action KL, regret.

    The regret is given as its mean with standard error, and as the paired
    difference against :data:`REFERENCE_PAIR` (:func:`paired_regret_difference`).
    """
    regret = ds["final_regret"]
    n = regret.count("regret_run")
    return xr.Dataset(
        {
            "abs_relative_error": np.abs(ds["relative_error"]).mean(("state", "arm")),
            "rank_agreement": ds["rank_agreement"].mean("state"),
            "choice_agreement": ds["choice_agreement"].mean("state"),
            "action_kl": ds["action_kl"].mean("state"),
            "final_regret": regret.mean("regret_run"),
            "final_regret_se": regret.std("regret_run", ddof=1) / np.sqrt(n.where(n > 1)),
            **paired_regret_difference(ds).data_vars,
            "regret_seconds": ds["regret_seconds"],
        }
    )


def summary_markdown(ds: xr.Dataset) -> str:
    """The summary table as Markdown, with the reference's convergence and the sizes."""
    from evaluation.report import markdown_table

    table = summary_table(ds)
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            r = table.sel(backend=b, approximation=a)
            rows.append(
                [b, a]
                + [f"{float(r[v]):.3f}" for v in ("abs_relative_error", "rank_agreement", "choice_agreement", "action_kl")]
                + [
                    f"{float(r['final_regret']):.2f} ± {float(r['final_regret_se']):.2f}",
                    f"{float(r['regret_difference']):+.2f} ± {float(r['regret_difference_se']):.2f}",
                    f"{float(r['regret_seconds']):.1f}",
                ]
            )
    config = json.loads(ds.attrs["config"])
    b0, a0 = REFERENCE_PAIR
    has_ref = b0 in ds["backend"].values and a0 in ds["approximation"].values
    return "\n".join(
        [
            f"# EFE approximation analysis: {ds.sizes['state']} states x {ds.sizes['arm']} arms, scenario {config['scenario']}, "
            f"model {config.get('model', 'softmax_arm')}",
            "",
            f"Reference: Monte Carlo over {config['reference_chains']} x {config['reference_draws']} NUTS draws per (state, arm); "
            f"max r_hat {float(ds['reference_rhat'].max(skipna=False)):.3f}, "
            f"min bulk ESS {float(ds['reference_ess_bulk'].min(skipna=False)):.0f}, "
            f"median standard error of G_ref {float(ds['G_ref_se'].median()):.4f}.",
            f"Regret: final cumulative (pseudo-)regret of the AIF agent, {config['regret_runs']} runs x {config['regret_steps']} "
            "steps per pair, the same draws for every pair; mean ± standard error over runs. "
            + (
                f"Δ regret: the paired difference against {b0} + {a0}, run by run, mean ± its standard error "
                "(negative: less regret than the reference pair)."
                if has_ref
                else f"Δ regret: not computed, the reference pair {b0} + {a0} was not run."
            )
            + " Regret run s: the wall-clock seconds of each pair's experiment, compilation included (on a shared "
            "or paused machine not a timing).",
            "",
            markdown_table(
                rows,
                [
                    "back-end",
                    "approximation",
                    "mean abs rel. EFE error",
                    "rank agreement",
                    "choice agreement",
                    "KL q(a)",
                    "final regret",
                    f"Δ regret vs {b0}+{a0}",
                    "regret run s (wall)",
                ],
            ),
            "",
        ]
    )
