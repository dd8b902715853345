"""``results/REPORT.md``: the paper's figures, the final-regret tables and the paper's claims beside ours.

The headline regret is the paper's: the **realised regret**, the best-fit
oracle's reward minus the policy's on the same draws. The site regret (the
paper's eq. 2) and the contextual pseudo-regret sit beside it
(:mod:`evaluation.metrics`). The claims, their rules and what each policy
knows are in :mod:`evaluation.paper_claims`; this module assembles the report
around them (the instance, the trials, the figures and their captions).
"""

import json
import time
from pathlib import Path

import numpy as np
import xarray as xr

from bandits.files import write_text
from evaluation.paper_claims import (  # noqa: F401  (re-exported: the notebooks and tests read them here)
    CLASSIC,
    HEADLINE,
    MIN_RUNS,
    MIN_STEPS,
    PAPER_POLICIES,
    PAPER_STUCK_SHARE,
    claims,
    evidence_problem,
    knowledge,
    random_choice_regret,
    target_landscape,
)
from evaluation.paper_figures import (
    plot_choice_traces,
    plot_preference_schedules,
    plot_regret_split,
    plot_stuck_share,
)
from evaluation.plots import plot_cumulative_regret
from evaluation.results import REGRETS, final_regret_table, open_results, trouble_lines


def markdown_table(rows, header) -> str:
    """A Markdown table of ``rows`` (sequences of cells) under ``header``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def psi_table(datasets: dict) -> str:
    """Site x target table of ``site_psi`` for every target of the scenarios; the best site of each in bold.

    The last row gives, per target, the ratio of the best site's psi to the runner-up's.
    """
    ds = next(iter(datasets.values()))
    targets = list(dict.fromkeys(str(n) for d in datasets.values() for n in d["target_name"].values))
    psi = np.stack([ds["site_psi"].sel(outcome=t).values for t in targets], axis=1)  # (arm, target)
    best = psi.argmax(0)
    rows = []
    for k, arm in enumerate(ds["arm"].values):
        cells = [f"**{psi[k, j]:.3f}**" if best[j] == k else f"{psi[k, j]:.3f}" for j in range(len(targets))]
        rows.append([str(arm), *cells])
    ordered = np.sort(psi, axis=0)
    rows.append(["best / runner-up", *(f"{ordered[-1, j] / max(ordered[-2, j], 1e-12):.2f}" for j in range(len(targets)))])
    return markdown_table(rows, ["site", *targets])


def _instance_section(instance_ds, datasets, recorded: dict) -> list[str]:
    lines = ["## The instance", "", f"The results were run on {describe_instance(recorded)}.", ""]
    if instance_ds is not None:
        acc = instance_ds["test_accuracy"].values
        n = instance_ds.sizes["feature"]
        evr = float(np.sum(instance_ds["explained_variance_ratio"].values[:n]))
        prov = json.loads(instance_ds.attrs.get("provenance", "{}"))
        source = prov.get("scene", {}).get("source", "unknown scene")
        rule = prov.get("pipeline", {}).get("site_rule", "not recorded")
        lines += [
            f"{instance_ds.sizes['arm']} sites from a {source}; {n} PCA features (explained variance {evr:.4f}; paper "
            f"0.999); Theta*_k test accuracy mean {acc.mean():.1%}, min {acc.min():.1%}, max {acc.max():.1%} "
            f"(paper 76.7 %, 62.3-93.1 %). Site rule: {rule}.",
            "",
        ]
    lines += [
        "psi per site and target: each site's mean probability of the target over its pixels under Theta* (the "
        "psi_k of the paper's eq. 2); bold marks the best site of each target.",
        "",
        psi_table(datasets),
        "",
    ]
    return lines


def _provenance(ds) -> dict:
    return json.loads(ds.attrs.get("instance_provenance", "{}"))


def describe_instance(provenance: dict) -> str:
    """A one-line name of the instance a provenance describes (scene source and site rule, or the generator)."""
    if "scene" in provenance:
        source = provenance["scene"].get("source", "a scene")
        return f"{source}, seed {provenance['scene'].get('seed', '?')}"
    return f"{provenance.get('generator', 'an unnamed instance')}, seed {provenance.get('seed', '?')}"


def check_same_instance(data: dict, instance_ds=None) -> dict:
    """The instance provenance all results share; refuses results from different instances.

    Raises
    ------
    ValueError
        When the results files were run on different instances, or when
        ``instance_ds`` (the instance to summarise) is not the one they were
        run on.
    """
    provenances = {name: _provenance(ds) for name, ds in data.items()}
    first_name, first = next(iter(provenances.items()))
    for name, prov in provenances.items():
        if prov != first:
            raise ValueError(
                f"{name}.nc and {first_name}.nc were run on different instances "
                f"({describe_instance(prov)} and {describe_instance(first)}); report on one instance at a time"
            )
    if instance_ds is not None and json.loads(instance_ds.attrs.get("provenance", "{}")) != first:
        raise ValueError(
            f"the results were run on {describe_instance(first)}, not on the instance given to the report "
            "(pass that instance with --instance, or --instance none)"
        )
    return first


def _trouble_section(data) -> list[str]:
    """What the back-ends reported as trouble (divergences, unconverged Newton solves, failed ELBOs), with counts."""
    lines = [f"- {scen}: {line}" for scen, ds in data.items() for line in trouble_lines(ds)]
    if not lines:
        return ["The back-ends reported no trouble (no NUTS divergence, unconverged Newton solve or failed ELBO).", ""]
    return ["**Back-end trouble**, counted over all updates:", "", *lines, ""]


def _regret_rows(data) -> list[list[str]]:
    tables = {scen: {v: final_regret_table(ds, v) for v in REGRETS} for scen, ds in data.items()}
    rows = []
    for scen, ds in data.items():
        for name in ds["policy"].values:
            cells = []
            for v in REGRETS:
                row = tables[scen][v].sel(policy=name)
                cells.append(f"{float(row['mean']):.2f} ± {float(row['sd']):.2f}")
            median = float(tables[scen][HEADLINE].sel(policy=name)["median"])
            rows.append([scen, str(name), cells[0], f"{median:.2f}", *cells[1:]])
        rnd = [random_choice_regret(ds, v) for v in REGRETS]
        rows.append([scen, "(random sites)", f"{rnd[0][0]:.2f} ± {rnd[0][1]:.2f}", "", *(f"{m:.2f} ± {s:.2f}" for m, s in rnd[1:])])
    return rows


def _figures(data, figs) -> dict:
    paths = {}
    for scen, ds in data.items():
        runs = ds.sizes["run"]
        paths[f"{scen}_regret"] = figs / f"{scen}_regret.png"
        plot_cumulative_regret(ds, paths[f"{scen}_regret"], title=f"{scen} preference: realised regret, {runs} runs, mean ± 1 sd")
        paths[f"{scen}_site_regret"] = figs / f"{scen}_site_regret.png"
        plot_cumulative_regret(
            ds,
            paths[f"{scen}_site_regret"],
            variable="site_regret",
            title=f"{scen} preference: site regret (eq. 2), {runs} runs, mean ± 1 sd",
        )
        paths[f"{scen}_split"] = plot_regret_split(
            ds, figs / f"{scen}_split.png", title=f"{scen}: runs above and below the mean final realised regret"
        )
    paths["stationary_choices"] = plot_choice_traces(data["stationary"], figs / "stationary_choices.png", ("aif", "softmax"))
    paths["dynamic_choices"] = plot_choice_traces(data["dynamic"], figs / "dynamic_choices.png", ("aif", "ts"))
    paths["schedules"] = plot_preference_schedules(data, figs / "preference_schedules.png")
    paths["stuck"] = plot_stuck_share(data, figs / "stuck_share.png", PAPER_STUCK_SHARE)
    return paths


CAPTIONS = {
    "stationary_regret": "Cumulative realised regret (oracle reward minus policy reward), stationary preference (paper Fig. 10, top left).",
    "stationary_site_regret": "Cumulative site regret (paper eq. 2), stationary preference.",
    "stationary_split": "Runs above (cyan) and below the mean final realised regret, per policy (paper Fig. 10).",
    "stationary_choices": "Chosen site per step in the best and worst AIF and softmax runs by realised regret (paper Fig. 11).",
    "dynamic_regret": "Cumulative realised regret, dynamic preference (paper Fig. 13, top left); "
    "dashed: classic baselines on running statistics.",
    "dynamic_site_regret": "Cumulative site regret (paper eq. 2), dynamic preference.",
    "dynamic_split": "Runs above and below the mean final realised regret, dynamic preference.",
    "dynamic_choices": "Chosen site per step in the best and worst AIF and TS runs, preference switches dotted (paper Fig. 14).",
    "schedules": "The preference schedules (paper Fig. 12).",
    "stuck": "Share of runs stuck or still exploring, by both rules (in the panel titles).",
}


def read_trials(trials_path) -> xr.Dataset:
    """The initial trials file, refused by name when it is not one (before any figure is written).

    Raises
    ------
    ValueError
        For an unreadable file or one without the trials' variables.
    """
    from bandits.netcdf import open_netcdf

    trials = open_netcdf(trials_path, "trials file", hint="write it with 'aif-cmab trials'")
    missing = [v for v in ("mean", "se", "policy", "is_paper") if v not in trials] + [
        d for d in ("setting", "scenario") if d not in trials.dims
    ]
    if missing or "n_runs" not in trials.attrs:
        lacking = ", ".join(missing or ["n_runs attribute"])
        raise ValueError(f"{trials_path} is not an initial-trials file (no {lacking}); write it with 'aif-cmab trials'")
    return trials


def _trials_section(trials) -> list[str]:
    regret = trials.attrs.get("regret", "cumulative_regret")
    lines = [
        "## Initial trials",
        "",
        f"Each setting on each scenario, {trials.attrs['n_runs']} runs (mean final {REGRETS.get(regret, regret)} ± 1 se); "
        "**bold** marks the best setting of each policy, * the paper's choice (or the scenario file's).",
        "",
    ]
    rows = []
    for setting in trials["setting"].values:
        row = [str(setting)]
        for scen in trials["scenario"].values:
            cell = trials.sel(scenario=scen, setting=setting)
            policy = str(cell["policy"].values)
            same = trials.sel(scenario=scen).where(trials["policy"] == policy, drop=True)
            best = str(same["setting"].values[int(np.argmin(same["mean"].values))]) == str(setting)
            text = f"{float(cell['mean']):.2f} ± {float(cell['se']):.2f}" + ("*" if bool(cell["is_paper"]) else "")
            row.append(f"**{text}**" if best else text)
        rows.append(row)
    return lines + [markdown_table(rows, ["setting", *[str(s) for s in trials["scenario"].values]]), ""]


def write_report(results_dir, out=None, *, instance_ds=None, instance_figures: str | None = None) -> Path:
    """Write the figures into ``results_dir/figures`` and the report to ``out`` (default ``results_dir/REPORT.md``).

    Reads ``stationary.nc`` and ``dynamic.nc`` (required) and ``trials.nc`` (optional) from ``results_dir``.
    The report is its sections in order: :func:`_header` (with the instance), :func:`_regret_section`,
    the trouble counts, :func:`_claims_section`, :func:`_figures_section` and the initial trials.

    Raises
    ------
    ValueError
        If a required results file is missing or was written before the site regret existed.
    """
    results_dir = Path(results_dir)
    out = results_dir / "REPORT.md" if out is None else Path(out)
    data = read_report_results(results_dir)
    trials_path = results_dir / "trials.nc"
    trials = read_trials(trials_path) if trials_path.exists() else None
    recorded = check_same_instance(data, instance_ds)
    lines = _header(data, instance_ds, recorded) + _regret_section(data) + _trouble_section(data) + _claims_section(data)
    lines += _figures_section(data, results_dir / "figures", out, instance_figures)
    if trials is not None:
        lines += _trials_section(trials)
    return write_text(out, "\n".join(lines) + "\n")


def read_report_results(results_dir: Path) -> dict:
    """``{"stationary": ds, "dynamic": ds}`` from ``results_dir``, refusing files without the regrets the report needs."""
    data = {name: open_results(results_dir / f"{name}.nc") for name in ("stationary", "dynamic")}
    for name, ds in data.items():
        missing = [v for v in (*REGRETS, "site_psi", "hit", "oracle_reward") if v not in ds]
        if missing:
            raise ValueError(
                f"{results_dir / (name + '.nc')} holds no {', '.join(missing)} (written by an older aif-cmab); run the experiment again"
            )
    return data


def _header(data: dict, instance_ds, recorded) -> list[str]:
    """Title, the instance section and what each policy knows."""
    names = list(dict.fromkeys(str(p) for ds in (data["dynamic"], data["stationary"]) for p in ds["policy"].values))
    return [
        "# Reproduction of Wakayama et al. (2024) on the default instance",
        "",
        f"Written by `aif-cmab report` on {time.strftime('%Y-%m-%d %H:%M')}. Every number below is computed from the "
        "results files next to this report; the rules behind the verdicts are in `evaluation/report.py`.",
        "",
        *_instance_section(instance_ds, data, recorded),
        "## What each policy knows",
        "",
        "Every policy sees the same pixel draws and outcomes (common random numbers).",
        "",
        markdown_table([[n, knowledge(n, _holding(data, n))] for n in names], ["policy", "what it decides from"]),
        "",
    ]


def _holding(data: dict, name: str) -> xr.Dataset:
    """The first results Dataset (dynamic, then stationary) that holds the policy ``name``."""
    return next(ds for ds in (data["dynamic"], data["stationary"]) if name in ds["policy"].values)


def _regret_section(data: dict) -> list[str]:
    """The final realised, site and pseudo-regret per scenario and policy."""
    runs = {scen: (ds.sizes["run"], ds.sizes["step"]) for scen, ds in data.items()}
    return [
        "## Final regret",
        "",
        "The headline is the paper's **realised regret**: the cumulative reward of best-fit selection (the oracle, "
        "on the same draws) minus the policy's; it can go negative. Beside it the **site regret** of the paper's "
        "eq. 2 (T psi* - sum_k N_T(k) psi_k over the site means) and the contextual **pseudo-regret** (psi at the "
        "pixel each site shows, which no policy sees before choosing; its floor is highest). Mean ± sd over runs.",
        "",
        markdown_table(_regret_rows(data), ["scenario", "policy", "realised (paper)", "median", "site (eq. 2)", "pseudo"]),
        "",
        "Runs x steps: " + ", ".join(f"{s} {r} x {t}" for s, (r, t) in runs.items()) + ".",
        "",
    ]


def _claims_section(data: dict) -> list[str]:
    """The paper's claims, each with its verdict here and the measured numbers."""
    found = claims(data["stationary"], data["dynamic"])
    lines = [
        "## The paper's claims",
        "",
        markdown_table([[c["claim"], c["verdict"], c["measured"]] for c in found], ["claim", "here", "measured"]),
        "",
    ]
    return lines + [f"- **{c['claim']}** ({c['verdict']}): {c['why']}" for c in found if c["why"]] + [""]


def _figures_section(data: dict, figs: Path, out: Path, instance_figures) -> list[str]:
    """Draw the figures into ``figs`` and link them (paths relative to the report at ``out``)."""
    rel = lambda p: Path(p).resolve().relative_to(out.parent.resolve()).as_posix()  # noqa: E731
    paths = _figures(data, figs)
    lines = ["## Figures", ""]
    for key, caption in CAPTIONS.items():
        lines += [f"![{key}]({rel(paths[key])})", "", caption, ""]
    if instance_figures:
        for name in ("explained_variance", "confusion_matrices", "bias_histograms"):
            p = Path(instance_figures) / f"{name}.png"
            if p.exists():
                lines += [f"![{name}]({rel(p)})", "", f"Instance: {name.replace('_', ' ')}.", ""]
    return lines
