"""``results/REPORT.md``: the paper's figures, the final-regret table and the paper's claims beside ours.

Each claim has a stated rule, and the verdict follows from the numbers:

- "AIF and softmax do best with a stationary preference": holds when AIF and
  softmax have the two lowest mean final regrets among the learning policies.
- "AIF does best with a dynamic preference": holds when AIF has the lowest
  mean final regret and its paired difference to the runner-up (runs are
  paired by common random numbers) is more than two standard errors.
- "About 35 % of stationary runs get stuck or keep exploring": holds when
  AIF's share of stuck runs (:func:`evaluation.metrics.stuck_runs`) lies in
  25-45 %.

A claim that fails is reported as failing, with the numbers that explain it:
how likely the target is at the sites, and the regret of choosing sites at
random (what a policy that learns nothing would get).
"""

import json
import time
from pathlib import Path

import numpy as np
import xarray as xr

from evaluation.metrics import paired_difference
from evaluation.paper_figures import (
    plot_choice_traces,
    plot_preference_schedules,
    plot_regret_split,
    plot_stuck_share,
    stuck_share,
)
from evaluation.plots import plot_cumulative_regret
from evaluation.results import final_regret_table, open_results

PAPER_STUCK_SHARE = 0.35


def random_choice_regret(ds: xr.Dataset) -> tuple[float, float]:
    """Mean and sd over runs of the final pseudo-regret of choosing a site uniformly at random."""
    psi = ds["psi"].values  # (run, step, arm)
    per_run = (psi.max(-1) - psi.mean(-1)).sum(-1)
    return float(per_run.mean()), float(per_run.std(ddof=1)) if per_run.size > 1 else 0.0


def _final(ds, name):
    return ds["cumulative_regret"].sel(policy=name).isel(step=-1).values


def _ranking(ds):
    table = final_regret_table(ds)
    names = [str(p) for p in ds["policy"].values if str(p) != "oracle"]
    return sorted(names, key=lambda n: float(table["mean"].sel(policy=n))), table


def target_landscape(ds: xr.Dataset) -> str:
    """Per target, the sites with the highest mean psi: where the preferred label can be found at all."""
    parts = []
    names = ds["target_name"].values
    for target in dict.fromkeys(str(n) for n in names):
        steps = np.flatnonzero(names == target)
        mean_psi = ds["psi"].isel(step=steps).mean(("run", "step")).values
        order = np.argsort(-mean_psi)
        arms = [str(a) for a in ds["arm"].values]
        top = ", ".join(f"{arms[k]} {mean_psi[k]:.3f}" for k in order[:3])
        parts.append(f"{target}: {np.sum(mean_psi > 0.01)} of {len(arms)} sites above 0.01; best {top}")
    return "; ".join(parts)


def _stationary_why(ds, top2, rnd, table, rank) -> str:
    best = float(table["mean"].sel(policy=rank[0]))
    gain = (rnd[0] - best) / rnd[0] if rnd[0] > 0 else 0.0
    text = (f"The two lowest are {top2[0]} and {top2[1]}. Where the target can be found: {target_landscape(ds)}. "
            f"Choosing sites at random gives {rnd[0]:.2f} ± {rnd[1]:.2f}; the best learning policy is {gain:.0%} below it")
    if gain < 0.25:
        return text + (f", so within {ds.sizes['step']} steps no policy has learnt much about where this label is, and "
                       "their order is set by how they spend their exploration rather than by what they learnt.")
    return text + "."


def claims(stationary: xr.Dataset, dynamic: xr.Dataset) -> list[dict]:
    """The paper's three claims with our numbers and a verdict (rules in the module docstring)."""
    out = []
    rank, table = _ranking(stationary)
    top2 = rank[:2]
    holds = set(top2) == {"aif", "softmax"}
    measured = ", ".join(f"{n} {float(table['mean'].sel(policy=n)):.2f}" for n in rank)
    other = rank[0] if rank[0] != "aif" else rank[1]
    d, se = paired_difference(_final(stationary, "aif"), _final(stationary, other))
    rnd = random_choice_regret(stationary)
    out.append({
        "claim": "AIF and softmax do best with a stationary preference",
        "measured": f"mean final regret, lowest first: {measured}; AIF - {other} = {d:+.2f} ± {se:.2f} (paired, 1 se)",
        "verdict": "holds" if holds else "does not hold",
        "why": "" if holds else _stationary_why(stationary, top2, rnd, table, rank),
    })
    rank, table = _ranking(dynamic)
    measured = ", ".join(f"{n} {float(table['mean'].sel(policy=n)):.2f}" for n in rank)
    runner_up = rank[1] if rank[0] == "aif" else rank[0]
    d, se = paired_difference(_final(dynamic, runner_up), _final(dynamic, "aif"))
    if rank[0] == "aif" and d > 2 * se:
        verdict = "holds"
    elif rank[0] == "aif":
        verdict = "holds, but within two standard errors"
    else:
        verdict = "does not hold"
    rnd = random_choice_regret(dynamic)
    out.append({
        "claim": "AIF does best with a dynamic preference",
        "measured": f"mean final regret, lowest first: {measured}; {runner_up} - AIF = {d:+.2f} ± {se:.2f} (paired, 1 se)",
        "verdict": verdict,
        "why": "" if verdict == "holds" else (
            f"Where the targets can be found: {target_landscape(dynamic)}. Random choice gives {rnd[0]:.2f} ± {rnd[1]:.2f}."
        ),
    })
    share = stuck_share(stationary)
    aif_share = share.get("aif", float("nan"))
    holds = abs(aif_share - PAPER_STUCK_SHARE) <= 0.10
    out.append({
        "claim": "About 35 % of stationary runs get stuck in a local minimum or keep exploring",
        "measured": "share of stuck runs (late regret rate > half the early rate): "
        + ", ".join(f"{n} {v:.0%}" for n, v in share.items()),
        "verdict": "holds" if holds else "does not hold",
        "why": "" if holds else (
            f"AIF: {aif_share:.0%}. The paper's share comes from the bimodal regret curves of its instance; on ours the "
            "stationary target is rare at every site (see the first claim), so most runs have not cut their regret rate "
            "by half by the last quarter of the steps."
            if aif_share > PAPER_STUCK_SHARE else
            f"AIF: {aif_share:.0%}, fewer than the paper's: most runs settle on a good site within the horizon."
        ),
    })
    return out


def markdown_table(rows, header) -> str:
    """A Markdown table of ``rows`` (sequences of cells) under ``header``."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _instance_summary(instance_ds) -> list[str]:
    if instance_ds is None:
        return []
    acc = instance_ds["test_accuracy"].values
    n = instance_ds.sizes["feature"]
    evr = float(np.sum(instance_ds["explained_variance_ratio"].values[:n]))
    prov = json.loads(instance_ds.attrs.get("provenance", "{}"))
    source = prov.get("scene", {}).get("source", "unknown scene")
    return [
        "## The instance",
        "",
        f"{instance_ds.sizes['arm']} sites from a {source}; {n} PCA features (explained variance {evr:.4f}; paper 0.999); "
        f"Theta*_k test accuracy mean {acc.mean():.1%}, min {acc.min():.1%}, max {acc.max():.1%} "
        "(paper 76.7 %, 62.3-93.1 %).",
        "",
    ]


def write_report(results_dir, out=None, *, instance_ds=None, instance_figures: str | None = None) -> Path:
    """Write the figures into ``results_dir/figures`` and the report to ``out`` (default ``results_dir/REPORT.md``).

    Reads ``stationary.nc`` and ``dynamic.nc`` (required) and ``trials.nc`` (optional) from ``results_dir``.

    Raises
    ------
    ValueError
        If a required results file is missing.
    """
    results_dir = Path(results_dir)
    out = results_dir / "REPORT.md" if out is None else Path(out)
    figs = results_dir / "figures"
    data = {name: open_results(results_dir / f"{name}.nc") for name in ("stationary", "dynamic")}
    rel = lambda p: Path(p).resolve().relative_to(out.parent.resolve()).as_posix()  # noqa: E731
    lines = [
        "# Reproduction of Wakayama et al. (2024) on the default instance",
        "",
        f"Written by `aif-cmab report` on {time.strftime('%Y-%m-%d %H:%M')}. Every number below is computed from the "
        "results files next to this report; the rules behind the verdicts are in `evaluation/report.py`.",
        "",
        *_instance_summary(instance_ds),
        "## Final cumulative pseudo-regret",
        "",
    ]
    rows = []
    for scen, ds in data.items():
        table = final_regret_table(ds)
        rnd = random_choice_regret(ds)
        for name in ds["policy"].values:
            row = table.sel(policy=name)
            rows.append([scen, str(name), f"{float(row['mean']):.2f}", f"{float(row['sd']):.2f}", f"{float(row['median']):.2f}"])
        rows.append([scen, "(random sites)", f"{rnd[0]:.2f}", f"{rnd[1]:.2f}", ""])
    runs = {scen: (ds.sizes["run"], ds.sizes["step"]) for scen, ds in data.items()}
    lines += [markdown_table(rows, ["scenario", "policy", "mean", "sd", "median"]), "",
              "Runs x steps: " + ", ".join(f"{s} {r} x {t}" for s, (r, t) in runs.items()) + ".", ""]
    lines += ["## The paper's claims", ""]
    found = claims(data["stationary"], data["dynamic"])
    lines += [markdown_table([[c["claim"], c["verdict"], c["measured"]] for c in found], ["claim", "here", "measured"]), ""]
    for c in found:
        if c["why"]:
            lines += [f"- **{c['claim']}** ({c['verdict']}): {c['why']}"]
    lines += [""]

    paths = {}
    for scen, ds in data.items():
        paths[f"{scen}_regret"] = figs / f"{scen}_regret.png"
        plot_cumulative_regret(ds, paths[f"{scen}_regret"], title=f"{scen} preference: {ds.sizes['run']} runs, mean ± 1 sd")
        paths[f"{scen}_split"] = plot_regret_split(ds, figs / f"{scen}_split.png", title=f"{scen}: runs above and below the mean final regret")
    paths["stationary_choices"] = plot_choice_traces(data["stationary"], figs / "stationary_choices.png", ("aif", "softmax"))
    paths["dynamic_choices"] = plot_choice_traces(data["dynamic"], figs / "dynamic_choices.png", ("aif", "ts"))
    paths["schedules"] = plot_preference_schedules(data, figs / "preference_schedules.png")
    paths["stuck"] = plot_stuck_share(data, figs / "stuck_share.png", PAPER_STUCK_SHARE)
    captions = {
        "stationary_regret": "Cumulative regret, stationary preference (paper Fig. 10, top left).",
        "stationary_split": "Runs above (cyan) and below the mean final regret, per policy (paper Fig. 10).",
        "stationary_choices": "Chosen site per step in the best and worst AIF and softmax runs (paper Fig. 11).",
        "dynamic_regret": "Cumulative regret, dynamic preference (paper Fig. 13, top left).",
        "dynamic_split": "Runs above and below the mean final regret, dynamic preference.",
        "dynamic_choices": "Chosen site per step in the best and worst AIF and TS runs, preference switches dotted (paper Fig. 14).",
        "schedules": "The preference schedules (paper Fig. 12).",
        "stuck": "Share of runs stuck or still exploring; the rule is in the title.",
    }
    lines += ["## Figures", ""]
    for key, caption in captions.items():
        lines += [f"![{key}]({rel(paths[key])})", "", caption, ""]
    if instance_figures:
        for name in ("explained_variance", "confusion_matrices", "bias_histograms"):
            p = Path(instance_figures) / f"{name}.png"
            if p.exists():
                lines += [f"![{name}]({rel(p)})", "", f"Instance: {name.replace('_', ' ')}.", ""]

    trials_path = results_dir / "trials.nc"
    if trials_path.exists():
        with xr.open_dataset(trials_path) as trials:
            trials = trials.load()
        lines += [
            "## Initial trials",
            "",
            f"Each setting on each scenario, {trials.attrs['n_runs']} runs (mean final regret ± 1 se); "
            "**bold** marks the best setting of each policy, * the paper's choice.",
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
        lines += [markdown_table(rows, ["setting", *[str(s) for s in trials["scenario"].values]]), ""]
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out
