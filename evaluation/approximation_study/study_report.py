"""``ANALYSIS.md``: the approximation study written from an analysis file (``aif-cmab report --analysis``).

Every number in the text is a reduction of a variable of the file, and each
table names the variables it comes from. The mechanism the issue proposed is
tested, not assumed: each of its three parts gets a verdict from the
numbers (supported, contradicted, or not judged with the reason), and the
report states the conditions (prior, gamma, horizon, instance) it holds
under.
"""

import json
from pathlib import Path

import numpy as np
import xarray as xr

from evaluation.approximation_study.decomposition import TERMS, check_decomposable
from evaluation.approximation_study.exploration import CURVES, PER_RUN
from evaluation.approximation_study.figures import plot_study
from evaluation.approximation_study.summary import study_tables

#: The paper's pair: online Laplace belief, Laplace EFE.
PAPER_PAIR = ("laplace", "laplace")

#: The analyses of ``make analysis`` (folders of results/study/), in the order the study's table shows them.
CONDITIONS = ("paper", "gamma", "prior1", "horizon")

#: A difference counts as shown when it is this many standard errors from zero.
Z = 2.0

TERM_NAMES = {"G": "G", "risk": "risk", "ambiguity": "ambiguity", "info_gain": "info gain"}


def _f(x, digits=3) -> str:
    x = float(x)
    return "n/a" if not np.isfinite(x) else f"{x:.{digits}f}"


def _pm(mean, se, digits=2, signed=False) -> str:
    sign = "+" if signed else ""
    mean, se = float(mean), float(se)
    if not np.isfinite(mean):
        return "n/a"
    return f"{mean:{sign}.{digits}f} ± {se:.{digits}f}" if np.isfinite(se) else f"{mean:{sign}.{digits}f}"


def _ci(mean, se, digits=2) -> str:
    """``mean [lo, hi]``: the normal 95 % interval ``mean +- 1.96 se`` (the mean alone when se is undefined)."""
    mean, se = float(mean), float(se)
    if not np.isfinite(mean):
        return "n/a"
    if not np.isfinite(se):
        return f"{mean:+.{digits}f}"
    return f"{mean:+.{digits}f} [{mean - 1.96 * se:+.{digits}f}, {mean + 1.96 * se:+.{digits}f}]"


def _table(rows, header) -> str:
    from evaluation.report import markdown_table

    return markdown_table(rows, header)


def _cells(value: xr.DataArray, where) -> tuple[float, float, int]:
    """Mean, standard error (cells taken as independent) and count of ``value`` over the cells where ``where``."""
    v = value.where(where).values.ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return np.nan, np.nan, 0
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(v.size)) if v.size > 1 else np.nan, int(v.size)


def _has(ds, pair) -> bool:
    return pair[0] in ds["backend"].values and pair[1] in ds["approximation"].values


def conditions(ds: xr.Dataset) -> dict:
    """The conditions the study holds under, from the file's attributes."""
    from evaluation.scenarios import get_scenario

    config = json.loads(ds.attrs["config"])
    scenario = get_scenario(config["scenario"])
    provenance = json.loads(ds.attrs.get("instance_provenance", "{}"))
    return {
        "scenario": config["scenario"],
        "model": config.get("model", "softmax_arm"),
        "prior": f"N({scenario.prior_mean:g}, {scenario.prior_var:g} I)",
        "gamma": config["gamma"],
        "horizon": config["regret_steps"],
        "regret_runs": config["regret_runs"],
        "states": ds.sizes["state"],
        "arms": ds.sizes["arm"],
        "state_steps": config["state_steps"],
        "reference": f"{config['reference_chains']} x {config['reference_draws']} NUTS draws per (state, arm)",
        "n_samples": config["n_samples"],
        "gamma_grid": config.get("gamma_grid", []),
        "instance": provenance.get("name") or provenance.get("source") or "see instance_provenance",
    }


def verdicts(ds: xr.Dataset, tables: dict, reference: tuple) -> list[dict]:
    """The three parts of the proposed mechanism, each with its numbers and a verdict."""
    from evaluation.approximation_study.decomposition import decompose

    parts = decompose(ds)
    visited = ds["n_obs"] > 0
    out = []
    # (1) the exact EFE explores too much at this prior, gamma and horizon
    claim = (
        "the exact EFE explores too much: the reference pair picks more new sites (not chosen since the last change "
        "of target) and has more regret than the paper's pair"
    )
    if _has(ds, reference) and _has(ds, PAPER_PAIR) and np.isfinite(ds["final_regret"].values).any():
        ref = {k: ds[k].sel(backend=reference[0], approximation=reference[1]) for k in ("explore_new_site_picks", "final_regret")}
        pap = {k: ds[k].sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1]) for k in ("explore_new_site_picks", "final_regret")}
        d_new = ref["explore_new_site_picks"] - pap["explore_new_site_picks"]
        d_reg = ref["final_regret"] - pap["final_regret"]
        n = d_new.count("regret_run")
        new_m, new_se = float(d_new.mean()), float(d_new.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan
        reg_m, reg_se = float(d_reg.mean()), float(d_reg.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan
        mass = float(
            ds["explore_unvisited_mass"].sel(backend=reference[0], approximation=reference[1]).mean()
            - ds["explore_unvisited_mass"].sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1]).mean()
        )
        numbers = (
            f"reference minus paper, paired over {int(n)} runs: new-site picks {_pm(new_m, new_se, signed=True)}, "
            f"final regret {_pm(reg_m, reg_se, signed=True)}; mean q(a) mass on never-chosen sites {mass:+.3f} "
            "(a curve averaged over runs, so without a standard error: not part of the verdict)"
        )
        if not (np.isfinite(new_se) and np.isfinite(reg_se)):
            verdict = "not judged (fewer than two regret runs)"
        elif new_m > Z * new_se and reg_m > Z * reg_se:
            verdict = "supported"
        elif new_m < -Z * new_se or reg_m < -Z * reg_se:
            verdict = "contradicted"
        else:
            verdict = "not shown (differences within 2 se)"
    else:
        numbers, verdict = "", f"not judged (needs the pairs {'+'.join(reference)} and {'+'.join(PAPER_PAIR)} with regret runs)"
    out.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    # (2) the Laplace integral over-estimates the ambiguity of unvisited arms, so it damps their exploration
    claim = (
        "the Laplace integral over-estimates the ambiguity of unvisited arms (integral error of the ambiguity > 0 there), "
        "and so damps exploration (the paper's pair disfavours unvisited arms more than the reference EFE)"
    )
    if "laplace" in ds["approximation"].values and (~visited).any():
        amb = parts["ambiguity_integral"].sel(approximation="laplace")
        m, se, n = _cells(amb, ~visited)
        gap = tables["unvisited_gap"]
        if _has(ds, PAPER_PAIR):
            g, g_se = (float(gap[v].sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1])) for v in ("gap", "gap_se"))
        else:
            g, g_se = np.nan, np.nan
        numbers = (
            f"ambiguity integral error of laplace at {n} unvisited arms {_pm(m, se, 3, True)} nats; "
            f"unvisited-visited G gap of {'+'.join(PAPER_PAIR)} minus the reference's {_pm(g, g_se, 3, True)} nats "
            f"over {int(gap['n_states'])} states"
        )
        if not np.isfinite(se):
            verdict = "not judged (too few unvisited arms)"
        elif m > Z * se and (not np.isfinite(g_se) or g > Z * g_se):
            verdict = "supported"
        elif m < -Z * se or (np.isfinite(g_se) and g < -Z * g_se):
            verdict = "contradicted"
        else:
            verdict = "not shown (within 2 se)"
    else:
        numbers, verdict = "", "not judged (no laplace approximation, or no unvisited arm among the states)"
    out.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    # (3) a Laplace belief's flatter predictive inflates Monte Carlo's information gain
    claim = (
        "a Laplace belief's flatter predictive inflates Monte Carlo's information gain at visited arms "
        "(belief error of the information gain of laplace + mc > 0)"
    )
    if _has(ds, ("laplace", "mc")) and visited.any():
        ig = parts["info_gain_belief"].sel(backend="laplace", approximation="mc")
        m, se, n = _cells(ig, visited)
        numbers = f"information-gain belief error of laplace + mc at {n} visited arms {_pm(m, se, 3, True)} nats"
        if not np.isfinite(se):
            verdict = "not judged (too few visited arms)"
        elif m > Z * se:
            verdict = "supported"
        elif m < -Z * se:
            verdict = "contradicted"
        else:
            verdict = "not shown (within 2 se)"
    else:
        numbers, verdict = "", "not judged (no laplace + mc pair, or no visited arm)"
    out.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    return out


def _decomposition_section(ds, tables) -> list[str]:
    dec = tables["decomposition"]
    lines = ["## 1. EFE error by term and by source", ""]
    lines.append(
        "Mean absolute error in nats of each term against the reference, split into the part from the belief "
        "(the pair's value minus the approximation's rule on the reference draws) and the part from the integral "
        "(the rule on the reference draws minus the reference). Signed means are in the file's study variables; "
        "`mc`'s integral part is zero by construction (Monte Carlo over the reference draws is the reference)."
    )
    for flag in (True, False):
        n_arms = int(dec["n_arms"].sel(visited=flag))
        lines += [
            "",
            f"**{'Visited' if flag else 'Unvisited'} arms** ({n_arms} (state, arm) cells{'' if flag else ': the belief is the prior'}):",
            "",
        ]
        if n_arms == 0:
            lines.append("none among the states.")
            continue
        rows = []
        for b in ds["backend"].values:
            for a in ds["approximation"].values:
                row = [b, a]
                for term in TERMS:
                    sel = dict(visited=flag, backend=b, approximation=a)
                    row.append(
                        f"{_f(dec[f'abs_{term}_total'].sel(sel))} = {_f(dec[f'abs_{term}_belief'].sel(sel))} / "
                        f"{_f(dec[f'abs_{term}_integral'].sel(visited=flag, approximation=a))}"
                    )
                rows.append(row)
        lines.append(_table(rows, ["back-end", "approximation"] + [f"{TERM_NAMES[t]}: total = belief / integral" for t in TERMS]))
    lines += [
        "",
        "(The three columns are means of absolute values, so total is not the sum of the two parts; the signed parts "
        "add exactly.) Sources: `G`, `risk`, `ambiguity`, `q` (the pair), `G_refbelief`, `risk_refbelief`, "
        "`ambiguity_refbelief`, `q_refbelief` (the rule on the reference draws), `G_ref`, `risk_ref`, `ambiguity_ref`, "
        "`q_ref` (the reference), `n_obs`.",
        "",
        "![EFE error by source](figures/error_sources.png)",
        "",
    ]
    return lines


def _calibration_section(ds, tables) -> list[str]:
    cal = tables["calibration"]
    lines = ["## 2. Calibration of each belief", ""]
    if "calib_sd_ratio_coef" not in cal or not np.isfinite(cal["calib_sd_ratio_coef"].values).any():
        lines += [
            "The coefficient measures need a model whose beliefs share the reference's coordinates (a Gaussian prior); "
            "not computed for this model.",
            "",
        ]
    else:
        rows = []
        for b in ds["backend"].values:
            for nb in cal["n_bin"].values:
                c = cal.sel(backend=b, n_bin=nb)
                if int(c["n_arms"]) == 0:
                    continue
                rows.append(
                    [b, nb, int(c["n_arms"])]
                    + [_f(c[v]) for v in ("calib_sd_ratio_coef", "calib_sd_ratio_logit", "calib_coverage_50", "calib_coverage_90")]
                )
        lines.append(
            _table(
                rows,
                [
                    "back-end",
                    "n at the arm",
                    "cells",
                    "sd ratio, coefficients",
                    "sd ratio, logits",
                    "coverage of ref. 50 %",
                    "coverage of ref. 90 %",
                ],
            )
        )
        lines += ["", "Sources: `calib_sd_ratio_coef`, `calib_sd_ratio_logit`, `calib_coverage_50`, `calib_coverage_90`, `n_obs`.", ""]
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            c = cal.sel(backend=b, approximation=a)
            row = [b, a]
            for nb in cal["n_bin"].values:
                cc = c.sel(n_bin=nb)
                row.append(
                    "" if int(cc["n_arms"]) == 0 else f"{_f(cc['predictive_tv'])} ({_f(cc['unseen_mass'])} vs {_f(cc['unseen_mass_ref'])})"
                )
            rows.append(row)
    lines += [
        "Predictive distance TV(q(o), q_ref(o)) per pair and observation count; in brackets the mass the pair gives to "
        "labels never seen at the arm, against the reference's.",
        "",
        _table(rows, ["back-end", "approximation"] + [f"n {nb}" for nb in cal["n_bin"].values]),
        "",
        "Sources: `q`, `q_ref`, `history_observed`, `history_mask`, `n_obs`.",
        "",
        "![calibration](figures/calibration.png)",
        "",
    ]
    return lines


def _exploration_section(ds, tables) -> list[str]:
    ex = tables["exploration"]
    lines = ["## 3. Decisions and exploration in the regret runs", ""]
    if not np.isfinite(ex["new_site_picks"].values).any():
        return lines + ["No regret runs in this analysis (regret_runs = 0).", ""]
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            e = ex.sel(backend=b, approximation=a)
            rows.append([b, a] + [_pm(e[m], e[f"{m}_se"], 2 if m != "best_share" else 3) for m in PER_RUN] + [_f(e[m]) for m in CURVES])
    lines += [
        _table(
            rows,
            [
                "back-end",
                "approximation",
                "new-site picks per run",
                "share at the best site",
                "steps to the best site after a switch",
                "mean best-site rate",
                "mean H[q(a)] (nats)",
                "mean q(a) on unvisited sites",
            ],
        ),
        "",
        "Per-run measures: mean ± se over runs. Sources: `explore_new_site_picks`, `explore_best_share`, "
        "`explore_first_best_step` (per run), `explore_best_rate`, `explore_action_entropy`, `explore_unvisited_mass` (per step).",
        "",
        "![exploration](figures/exploration.png)",
        "",
    ]
    return lines


def _regret_section(ds, tables, reference) -> list[str]:
    r = tables["regret"]
    cond = conditions(ds)
    lines = ["## 4. Regret at the paper's gamma and at each pair's best gamma", ""]
    if not np.isfinite(r["mean"].values).any():
        return lines + ["No regret runs in this analysis (regret_runs = 0).", ""]
    has_ref = _has(ds, reference)
    grid = tables.get("best_gamma")
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            rr = r.sel(backend=b, approximation=a)
            row = [b, a, _pm(rr["mean"], rr["se"]), _ci(rr["diff"], rr["diff_se"]) if has_ref else "n/a"]
            if grid is not None:
                g = grid.sel(backend=b, approximation=a)
                row += [
                    f"{float(g['best_gamma']):g}",
                    _pm(g["mean"], g["se"]),
                    _ci(g["diff"], g["diff_se"]) if has_ref else "n/a",
                ]
            rows.append(row)
    header = ["back-end", "approximation", f"final regret, gamma {cond['gamma']:g}", f"Δ vs {'+'.join(reference)}"]
    if grid is not None:
        header += ["best gamma (tuning draws)", "final regret at best gamma", f"Δ vs {'+'.join(reference)} at its best gamma"]
    lines += [
        _table(rows, header),
        "",
        f"Final cumulative pseudo-regret after {cond['horizon']} steps, {cond['regret_runs']} runs, mean ± se; Δ: the paired "
        "difference run by run (every pair sees the same draws), mean [95 % interval, mean ± 1.96 se]. "
        + (
            f"Best gamma: the least mean regret over the grid {', '.join(f'{g:g}' for g in cond['gamma_grid'])} on the tuning "
            "draws (another seed), then evaluated on the analysis' draws, so the selection's optimism is not in the number. "
            if grid is not None
            else "No gamma grid in this analysis (analyze-efe --gammas adds one). "
        )
        + "Sources: `final_regret`"
        + (", `grid_regret`, `best_gamma`, `best_gamma_regret`." if grid is not None else "."),
        "",
        "![regret](figures/regret.png)",
        "",
    ]
    if grid is not None:
        order_main = r["mean"].stack(pair=("backend", "approximation"))
        order_best = grid["mean"].stack(pair=("backend", "approximation"))
        best_main = order_main["pair"].values[int(np.nanargmin(order_main.values))]
        best_best = order_best["pair"].values[int(np.nanargmin(order_best.values))]
        from scipy.stats import spearmanr

        rho = spearmanr(order_main.values, order_best.values, nan_policy="omit").statistic
        lines += [
            f"Ranking: least regret at gamma {cond['gamma']:g} is {'+'.join(best_main)}, at each pair's best gamma {'+'.join(best_best)}; "
            f"Spearman correlation of the two orders {_f(rho, 2)}.",
            "",
        ]
    return lines


def study_markdown(ds: xr.Dataset, reference: tuple | None = None) -> str:
    """The text of ``ANALYSIS.md`` (figures referenced under ``figures/``)."""
    from evaluation.efe_analysis import REFERENCE_PAIR

    reference = reference or REFERENCE_PAIR
    check_decomposable(ds)
    tables = study_tables(ds, reference)
    cond = conditions(ds)
    lines = [
        "# The approximation study: why the EFE approximations rank as they do in regret",
        "",
        "Written by `aif-cmab report --analysis` from the analysis file beside it; every number below is a reduction of a "
        "named variable of that file. Method: docs/design.md section 9.",
        "",
        "## Conditions",
        "",
        _table(
            [
                ["scenario", cond["scenario"]],
                ["model", cond["model"]],
                ["prior", cond["prior"]],
                ["gamma (the paper's)", f"{cond['gamma']:g}"],
                ["horizon of the regret runs", f"{cond['horizon']} steps x {cond['regret_runs']} runs"],
                ["states", f"{cond['states']} (steps {', '.join(map(str, cond['state_steps']))}) x {cond['arms']} arms"],
                ["reference", cond["reference"]],
                ["Monte Carlo draws of `mc`", cond["n_samples"]],
                ["gamma grid", ", ".join(f"{g:g}" for g in cond["gamma_grid"]) or "none"],
                ["instance", cond["instance"]],
            ],
            ["condition", "value"],
        ),
        "",
        "The conclusions below hold under these conditions only: another prior scale, gamma or horizon is another analysis.",
        "",
    ]
    lines += _decomposition_section(ds, tables)
    lines += _calibration_section(ds, tables)
    lines += _exploration_section(ds, tables)
    lines += _regret_section(ds, tables, reference)
    lines += ["## 5. What the numbers support", ""]
    for i, v in enumerate(verdicts(ds, tables, reference), 1):
        lines.append(f"{i}. *Hypothesis:* {v['claim']}.  ")
        lines.append(f"   *Measured:* {v['numbers'] or 'nothing to measure'}.  ")
        lines.append(f"   *Verdict:* **{v['verdict']}**.")
        lines.append("")
    lines.append(
        f"A difference counts as shown at {Z:g} standard errors; the se over (state, arm) cells treats them as "
        "independent, which they are not within a state, so a verdict near the threshold is weaker than it reads."
    )
    return "\n".join(lines) + "\n"


def select_pairs(ds: xr.Dataset, backends=None, approximations=None) -> xr.Dataset:
    """``ds`` restricted to ``backends`` and ``approximations`` (None: all); one the file lacks is a ``ValueError`` naming it."""
    for dim, wanted in (("backend", backends), ("approximation", approximations)):
        if wanted is None:
            continue
        have = [str(v) for v in ds[dim].values]
        missing = [w for w in wanted if w not in have]
        if missing:
            raise ValueError(f"the analysis has no {dim} {', '.join(missing)}; it computed {', '.join(have)}")
        if not wanted:
            raise ValueError(f"no {dim} selected")
        ds = ds.sel({dim: list(wanted)})
    return ds


def write_study(analysis_path, out=None, reference: tuple | None = None, select=None) -> Path:
    """Read an analysis file, write the study to ``out`` (default: ``ANALYSIS.md`` beside the file), figures in ``figures/`` beside it.

    ``select`` (``Dataset -> Dataset``, e.g. :func:`select_pairs`) restricts the study before anything is written.
    """
    from bandits.files import write_text

    path = Path(analysis_path)
    ds = _open_study(path, select)
    reference = reference or _reference()
    out = Path(out) if out is not None else path.parent / "ANALYSIS.md"
    text = study_markdown(ds, reference)
    plot_study(study_tables(ds, reference), ds, out.parent / "figures")
    return write_text(out, text)


def _reference() -> tuple:
    from evaluation.efe_analysis import REFERENCE_PAIR

    return REFERENCE_PAIR


def _open_study(path: Path, select=None) -> xr.Dataset:
    from evaluation.efe_analysis import open_analysis

    ds = open_analysis(path)
    check_decomposable(ds, source=str(path))
    return select(ds) if select is not None else ds


def conditions_rows(paths, select=None, reference: tuple | None = None, start=".", files=None) -> list[list[str]]:
    """One row per analysis: its conditions, the paper's and the reference pair's regret, the least-regret pair, the verdicts.

    Each row links to the ``ANALYSIS.md`` beside ``paths[i]``, relative to the folder ``start``; the analysis is
    read from ``files[i]`` (default: ``paths[i]`` itself).
    """
    import os

    reference = reference or _reference()
    rows = []
    for i, path in enumerate(paths):
        path = Path(path)
        ds = _open_study(Path(files[i]) if files is not None else path, select)
        tables = study_tables(ds, reference)
        cond = conditions(ds)
        r = tables["regret"]
        mean = r["mean"].stack(pair=("backend", "approximation"))
        finite = np.isfinite(mean.values)
        least = "+".join(mean["pair"].values[int(np.nanargmin(mean.values))]) if finite.any() else "n/a"

        def pair_regret(pair):
            if not _has(ds, pair):
                return "n/a"
            rr = r.sel(backend=pair[0], approximation=pair[1])
            return _pm(rr["mean"], rr["se"])

        if _has(ds, PAPER_PAIR) and _has(ds, reference):
            rr = r.sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1])
            delta = _ci(rr["diff"], rr["diff_se"])
        else:
            delta = "n/a"
        best = "none"
        if "best_gamma" in tables:
            g = tables["best_gamma"]["mean"].stack(pair=("backend", "approximation"))
            best = "+".join(g["pair"].values[int(np.nanargmin(g.values))]) if np.isfinite(g.values).any() else "n/a"
        rel = Path(os.path.relpath(path.parent.resolve() / "ANALYSIS.md", start=Path(start).resolve())).as_posix()
        rows.append(
            [
                f"[{path.parent.name}]({rel})",
                cond["prior"],
                f"{cond['gamma']:g}" + (f" (grid {', '.join(f'{x:g}' for x in cond['gamma_grid'])})" if cond["gamma_grid"] else ""),
                f"{cond['horizon']} x {cond['regret_runs']}",
                pair_regret(PAPER_PAIR),
                pair_regret(reference),
                delta,
                least,
                best,
                " / ".join(v["verdict"].split(" (")[0] for v in verdicts(ds, tables, reference)),
            ]
        )
    return rows


def write_conditions(paths, out, select=None, reference: tuple | None = None, files=None) -> Path:
    """``ANALYSIS.md`` across several analyses (one row per condition), each linking to its own study
    (:func:`conditions_rows`; ``files``: where the analyses are read when not at ``paths``)."""
    from bandits.files import write_text

    reference = reference or _reference()
    rows = conditions_rows(paths, select, reference, start=Path(out).parent, files=files)
    text = "\n".join(
        [
            "# The approximation study across conditions",
            "",
            "Written by `aif-cmab report --analysis` from the analyses below; each row's numbers are those of its own "
            "`ANALYSIS.md` (linked), read from its `efe_analysis.nc`. Regret: final cumulative pseudo-regret, mean ± se "
            f"over runs; Δ: {'+'.join(PAPER_PAIR)} minus {'+'.join(reference)}, paired run by run, mean [95 % interval]. "
            "Verdicts, in order: "
            "(1) the exact EFE explores too much; (2) the Laplace integral over-estimates the ambiguity of unvisited "
            "arms and damps their exploration; (3) a Laplace belief inflates Monte Carlo's information gain.",
            "",
            _table(
                rows,
                [
                    "analysis",
                    "prior",
                    "gamma",
                    "horizon x runs",
                    f"regret {'+'.join(PAPER_PAIR)}",
                    f"regret {'+'.join(reference)}",
                    "Δ (paired)",
                    "least regret at gamma",
                    "least regret at own best gamma",
                    "verdicts (1) / (2) / (3)",
                ],
            ),
            "",
            "A conclusion holds under the conditions of the rows that support it; a row that does not is where it stops holding.",
            "",
        ]
    )
    return write_text(out, text)


def write_study_pages(analyses: dict, folder) -> Path:
    """The docs site's study pages: ``folder/<name>/ANALYSIS.md`` (with figures) per analysis file, and ``folder/index.md``.

    ``analyses`` maps a page name to an analysis file. The index is
    :func:`write_conditions`'s table under the label ``(study)=``, with a
    hidden toctree of the pages, so that the site builds them all.
    """
    from bandits.files import write_text

    folder = Path(folder)
    pages = {name: write_study(path, folder / name / "ANALYSIS.md") for name, path in analyses.items()}
    index = folder / "index.md"
    write_conditions([folder / name / "efe_analysis.nc" for name in pages], index, files=list(analyses.values()))
    toctree = "\n".join(["", "```{toctree}", ":hidden:", "", *[f"{name}/ANALYSIS" for name in pages], "```", ""])
    return write_text(index, "(study)=\n" + index.read_text() + toctree)


#: Variables a study does not read, left out of the analyses committed for the docs (:func:`strip_for_docs`).
DOCS_DROPPED = ("history_context", "context")


def strip_for_docs(analysis_path, out) -> Path:
    """A copy of an analysis file without what the study does not read: the reference draws (``posterior``,
    ``sample_stats``) and the histories' contexts (:data:`DOCS_DROPPED`); ``make study-data`` writes
    ``docs/study_data/`` with it. The study written from the copy equals the study of the original."""
    from evaluation.efe_analysis import open_analysis, write_analysis

    ds = open_analysis(analysis_path)
    ds = ds.drop_vars([v for v in ds.data_vars if v.startswith("ref_")] + [v for v in DOCS_DROPPED if v in ds])
    ds = ds.drop_dims([d for d in ("chain", "draw", "feature") if d in ds.dims])
    return write_analysis(ds, out)


def main(argv=None) -> int:
    """``python -m evaluation.approximation_study.study_report STUDY OUT``: :func:`strip_for_docs` of each of
    :data:`CONDITIONS` in the folder STUDY (``make analysis``'s) into ``OUT/<condition>.nc``."""
    import argparse

    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("study", help="folder of make analysis (results/study)")
    parser.add_argument("out", help="folder to write (docs/study_data)")
    args = parser.parse_args(argv)
    for condition in CONDITIONS:
        print(strip_for_docs(Path(args.study) / condition / "efe_analysis.nc", Path(args.out) / f"{condition}.nc"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
