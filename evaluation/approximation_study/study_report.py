"""``ANALYSIS.md``: the approximation study written from an analysis file (``aif-cmab report --analysis``).

Every number in the text is a reduction of a variable of the file, and each
table names the variables it comes from. The mechanism the issue proposed is
tested, not assumed: each of its three parts gets a verdict from the
numbers (supported, contradicted, or not judged with the reason), and the
report states the conditions (prior, gamma, horizon, instance) it holds
under.
"""

from pathlib import Path
from typing import NamedTuple

import numpy as np
import xarray as xr

from evaluation.approximation_study.decomposition import TERMS, check_decomposable
from evaluation.approximation_study.exploration import CURVES, PER_RUN
from evaluation.approximation_study.figures import plot_study
from evaluation.approximation_study.summary import study_tables
from evaluation.approximation_study.text import has_pair, interval, markdown_table, mean_se, number
from evaluation.approximation_study.verdicts import PAPER_PAIR, Z, conditions, verdicts

#: The analyses of ``make analysis`` (folders of results/study/), in the order the study's table shows them.
CONDITIONS = ("paper", "gamma", "prior1", "horizon")

TERM_NAMES = {"G": "G", "risk": "risk", "ambiguity": "ambiguity", "info_gain": "info gain"}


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
                        f"{number(dec[f'abs_{term}_total'].sel(sel))} = {number(dec[f'abs_{term}_belief'].sel(sel))} / "
                        f"{number(dec[f'abs_{term}_integral'].sel(visited=flag, approximation=a))}"
                    )
                rows.append(row)
        lines.append(markdown_table(rows, ["back-end", "approximation"] + [f"{TERM_NAMES[t]}: total = belief / integral" for t in TERMS]))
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
                    + [number(c[v]) for v in ("calib_sd_ratio_coef", "calib_sd_ratio_logit", "calib_coverage_50", "calib_coverage_90")]
                )
        lines.append(
            markdown_table(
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
                tv, unseen, unseen_ref = (number(cc[v]) for v in ("predictive_tv", "unseen_mass", "unseen_mass_ref"))
                row.append("" if int(cc["n_arms"]) == 0 else f"{tv} ({unseen} vs {unseen_ref})")
            rows.append(row)
    lines += [
        "Predictive distance TV(q(o), q_ref(o)) per pair and observation count; in brackets the mass the pair gives to "
        "labels never seen at the arm, against the reference's.",
        "",
        markdown_table(rows, ["back-end", "approximation"] + [f"n {nb}" for nb in cal["n_bin"].values]),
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
            per_run = [mean_se(e[m], e[f"{m}_se"], 2 if m != "best_share" else 3) for m in PER_RUN]
            rows.append([b, a] + per_run + [number(e[m]) for m in CURVES])
    lines += [
        markdown_table(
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
    has_ref = has_pair(ds, reference)
    grid = tables.get("best_gamma")
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            rr = r.sel(backend=b, approximation=a)
            row = [b, a, mean_se(rr["mean"], rr["se"]), interval(rr["diff"], rr["diff_se"]) if has_ref else "n/a"]
            if grid is not None:
                g = grid.sel(backend=b, approximation=a)
                row += [
                    f"{float(g['best_gamma']):g}",
                    mean_se(g["mean"], g["se"]),
                    interval(g["diff"], g["diff_se"]) if has_ref else "n/a",
                ]
            rows.append(row)
    header = ["back-end", "approximation", f"final regret, gamma {cond['gamma']:g}", f"Δ vs {'+'.join(reference)}"]
    if grid is not None:
        header += ["best gamma (tuning draws)", "final regret at best gamma", f"Δ vs {'+'.join(reference)} at its best gamma"]
    lines += [
        markdown_table(rows, header),
        "",
        f"Final cumulative pseudo-regret after {cond['horizon']} steps, {cond['regret_runs']} runs, mean ± se; Δ: the paired "
        "difference run by run (every pair sees the same draws), mean [95 % interval, mean ± 1.96 se]. "
        + (
            f"Best gamma: the least mean regret over the grid {', '.join(f'{g:g}' for g in cond['gamma_grid'])} on "
            f"{cond['tuning_runs']} runs of the tuning draws (another seed), then evaluated on the analysis' draws, "
            "so the selection's optimism is not in the number. "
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
            f"Spearman correlation of the two orders {number(rho, 2)}.",
            "",
        ]
    return lines


def study_markdown(ds: xr.Dataset, reference: tuple | None = None, tables: dict | None = None) -> str:
    """The text of ``ANALYSIS.md`` (figures referenced under ``figures/``); ``tables``: :func:`study_tables`'s, when the
    caller has them already."""
    from evaluation.efe_analysis import REFERENCE_PAIR

    reference = reference or REFERENCE_PAIR
    check_decomposable(ds)
    tables = study_tables(ds, reference) if tables is None else tables
    cond = conditions(ds)
    lines = [
        f"# The approximation study: {cond['scenario'].rsplit('/', 1)[-1].removesuffix('.toml')}, prior {cond['prior']}, "
        f"gamma {cond['gamma']:g}{' with a gamma grid' if cond['gamma_grid'] else ''}, {cond['horizon']} steps",
        "",
        "Why the EFE approximations rank as they do in regret.",
        "",
        "Written by `aif-cmab report --analysis` from the analysis file beside it; every number below is a reduction of a "
        "named variable of that file. Method: docs/design.md section 9.",
        "",
        "## Conditions",
        "",
        markdown_table(
            [
                ["scenario", cond["scenario"]],
                ["model", cond["model"]],
                ["prior", cond["prior"]],
                ["gamma (the paper's)", f"{cond['gamma']:g}"],
                ["horizon of the regret runs", f"{cond['horizon']} steps x {cond['regret_runs']} runs"],
                ["states", f"{cond['states']} (steps {', '.join(map(str, cond['state_steps']))}) x {cond['arms']} arms"],
                ["reference", cond["reference"]],
                ["Monte Carlo draws of `mc`", cond["n_samples"]],
                [
                    "gamma grid",
                    f"{', '.join(f'{g:g}' for g in cond['gamma_grid'])} ({cond['tuning_runs']} tuning runs each)"
                    if cond["gamma_grid"]
                    else "none",
                ],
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


class Study(NamedTuple):
    """One analysis as the study reads it: the (selected) dataset and :func:`study_tables`' tables of it."""

    ds: xr.Dataset
    tables: dict


def read_study(analysis_path, select=None, reference: tuple | None = None) -> Study:
    """Open an analysis file for the study (checked to be decomposable), restrict it with ``select``, compute its tables.

    Reading and tabulating is about a third of a study page's time (the figures are the rest);
    :func:`write_study_pages` and ``report --analysis`` read each analysis once and give the result to
    :func:`write_study` and :func:`write_conditions`.
    """
    ds = _open_study(Path(analysis_path), select)
    return Study(ds, study_tables(ds, reference or _reference()))


def write_study(analysis_path, out=None, reference: tuple | None = None, select=None, study: Study | None = None) -> Path:
    """Read an analysis file, write the study to ``out`` (default: ``ANALYSIS.md`` beside the file), figures in ``figures/`` beside it.

    ``select`` (``Dataset -> Dataset``, e.g. :func:`select_pairs`) restricts the study before anything is written;
    ``study``: the file already read by :func:`read_study` (with the same ``select`` and ``reference``).
    """
    from bandits.files import write_text

    path = Path(analysis_path)
    reference = reference or _reference()
    study = study or read_study(path, select, reference)
    out = Path(out) if out is not None else path.parent / "ANALYSIS.md"
    text = study_markdown(study.ds, reference, study.tables)
    plot_study(study.tables, study.ds, out.parent / "figures")
    return write_text(out, text)


def _reference() -> tuple:
    from evaluation.efe_analysis import REFERENCE_PAIR

    return REFERENCE_PAIR


def _open_study(path: Path, select=None) -> xr.Dataset:
    from evaluation.efe_analysis import open_analysis

    ds = open_analysis(path)
    check_decomposable(ds, source=str(path))
    return select(ds) if select is not None else ds


def conditions_rows(paths, select=None, reference: tuple | None = None, start=".", files=None, studies=None) -> list[list[str]]:
    """One row per analysis: its conditions, the paper's and the reference pair's regret, the least-regret pair, the verdicts.

    Each row links to the ``ANALYSIS.md`` beside ``paths[i]``, relative to the folder ``start``; the analysis is
    read from ``files[i]`` (default: ``paths[i]`` itself), or given already read as ``studies[i]`` (:func:`read_study`).
    """
    import os

    reference = reference or _reference()
    rows = []
    for i, path in enumerate(paths):
        path = Path(path)
        ds, tables = studies[i] if studies is not None else read_study(files[i] if files is not None else path, select, reference)
        cond = conditions(ds)
        r = tables["regret"]
        mean = r["mean"].stack(pair=("backend", "approximation"))
        finite = np.isfinite(mean.values)
        least = "+".join(mean["pair"].values[int(np.nanargmin(mean.values))]) if finite.any() else "n/a"

        def pair_regret(pair):
            if not has_pair(ds, pair):
                return "n/a"
            rr = r.sel(backend=pair[0], approximation=pair[1])
            return mean_se(rr["mean"], rr["se"])

        if has_pair(ds, PAPER_PAIR) and has_pair(ds, reference):
            rr = r.sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1])
            delta = interval(rr["diff"], rr["diff_se"])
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
                str(cond["states"]),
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


def write_conditions(paths, out, select=None, reference: tuple | None = None, files=None, studies=None) -> Path:
    """``ANALYSIS.md`` across several analyses (one row per condition), each linking to its own study
    (:func:`conditions_rows`; ``files``: where the analyses are read when not at ``paths``; ``studies``: them read)."""
    from bandits.files import write_text

    reference = reference or _reference()
    rows = conditions_rows(paths, select, reference, start=Path(out).parent, files=files, studies=studies)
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
            markdown_table(
                rows,
                [
                    "analysis",
                    "states",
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
    studies = {name: read_study(path) for name, path in analyses.items()}
    pages = {name: write_study(path, folder / name / "ANALYSIS.md", study=studies[name]) for name, path in analyses.items()}
    index = folder / "index.md"
    write_conditions([folder / name / "efe_analysis.nc" for name in pages], index, studies=list(studies.values()))
    toctree = "\n".join(["", "```{toctree}", ":hidden:", "", *[f"{name}/ANALYSIS" for name in pages], "```", ""])
    return write_text(index, "(study)=\n" + index.read_text() + toctree)
