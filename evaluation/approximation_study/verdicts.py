"""The conditions a study holds under, and its verdicts on the three parts of the proposed mechanism."""

import json

import numpy as np
import xarray as xr

from evaluation.approximation_study.text import cell_mean, has_pair, mean_se

#: The paper's pair: online Laplace belief, Laplace EFE.
PAPER_PAIR = ("laplace", "laplace")

#: A difference counts as shown when it is this many standard errors from zero.
Z = 2.0


def prior_of(ds: xr.Dataset) -> tuple[float, float] | None:
    """The analysis' prior ``(mean, var)``: its ``prior_mean`` / ``prior_var`` attributes, else its scenario's (None
    when an older file names a scenario file that is not found from here)."""
    from evaluation.scenarios import get_scenario

    if "prior_mean" in ds.attrs and "prior_var" in ds.attrs:
        return float(ds.attrs["prior_mean"]), float(ds.attrs["prior_var"])
    try:
        scenario = get_scenario(json.loads(ds.attrs["config"])["scenario"])
    except ValueError:
        return None
    return float(scenario.prior_mean), float(scenario.prior_var)


def _instance_name(provenance: dict, n_arms: int) -> str:
    """A line naming the instance: its scene's source (a built instance) and its number of sites."""
    scene = provenance.get("scene")
    source = scene.get("source") if isinstance(scene, dict) else None
    source = source or provenance.get("name") or provenance.get("source")
    return f"{source}, {n_arms} sites" if source else f"{n_arms} sites (the file's instance_provenance has no source)"


def conditions(ds: xr.Dataset) -> dict:
    """The conditions the study holds under, from the file's attributes."""
    config = json.loads(ds.attrs["config"])
    prior = prior_of(ds)
    provenance = json.loads(ds.attrs.get("instance_provenance", "{}"))
    return {
        "scenario": config["scenario"],
        "model": config.get("model", "softmax_arm"),
        "prior": f"N({prior[0]:g}, {prior[1]:g} I)" if prior else f"unknown (scenario file {config['scenario']} not found)",
        "gamma": config["gamma"],
        "horizon": config["regret_steps"],
        "regret_runs": config["regret_runs"],
        "states": ds.sizes["state"],
        "arms": ds.sizes["arm"],
        "state_steps": config["state_steps"],
        "reference": f"{config['reference_chains']} x {config['reference_draws']} NUTS draws per (state, arm)",
        "n_samples": config["n_samples"],
        "gamma_grid": config.get("gamma_grid", []),
        "tuning_runs": config.get("tuning_runs") or config["regret_runs"],
        "instance": _instance_name(provenance, ds.sizes["arm"]),
    }


def judge(required, optional=(), *, too_few: str, within: str = "within 2 se") -> str:
    """The verdict on signed effects ``(mean, se)`` that the hypothesis predicts positive.

    Not judged (``too_few``) when a ``required`` se is undefined; an ``optional`` effect counts only when its se is
    defined. Supported when every counted effect is above ``Z`` se, contradicted when one is below ``-Z`` se.
    """
    if not all(np.isfinite(se) for _, se in required):
        return f"not judged ({too_few})"
    counted = list(required) + [(m, se) for m, se in optional if np.isfinite(se)]
    if all(m > Z * se for m, se in counted):
        return "supported"
    if any(m < -Z * se for m, se in counted):
        return "contradicted"
    return f"not shown ({within})"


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
    if has_pair(ds, reference) and has_pair(ds, PAPER_PAIR) and np.isfinite(ds["final_regret"].values).any():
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
            f"reference minus paper, paired over {int(n)} runs: new-site picks {mean_se(new_m, new_se, signed=True)}, "
            f"final regret {mean_se(reg_m, reg_se, signed=True)}; mean q(a) mass on never-chosen sites {mass:+.3f} "
            "(a curve averaged over runs, so without a standard error: not part of the verdict)"
        )
        verdict = judge([(new_m, new_se), (reg_m, reg_se)], too_few="fewer than two regret runs", within="differences within 2 se")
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
        m, se, n = cell_mean(amb, ~visited)
        gap = tables["unvisited_gap"]
        if has_pair(ds, PAPER_PAIR):
            g, g_se = (float(gap[v].sel(backend=PAPER_PAIR[0], approximation=PAPER_PAIR[1])) for v in ("gap", "gap_se"))
        else:
            g, g_se = np.nan, np.nan
        numbers = (
            f"ambiguity integral error of laplace at {n} unvisited arms {mean_se(m, se, 3, True)} nats; "
            f"unvisited-visited G gap of {'+'.join(PAPER_PAIR)} minus the reference's {mean_se(g, g_se, 3, True)} nats "
            f"over {int(gap['n_states'])} states"
        )
        verdict = judge([(m, se)], [(g, g_se)], too_few="too few unvisited arms")
    else:
        numbers, verdict = "", "not judged (no laplace approximation, or no unvisited arm among the states)"
    out.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    # (3) a Laplace belief's flatter predictive inflates Monte Carlo's information gain
    claim = (
        "a Laplace belief's flatter predictive inflates Monte Carlo's information gain at visited arms "
        "(belief error of the information gain of laplace + mc > 0)"
    )
    if has_pair(ds, ("laplace", "mc")) and visited.any():
        ig = parts["info_gain_belief"].sel(backend="laplace", approximation="mc")
        m, se, n = cell_mean(ig, visited)
        numbers = f"information-gain belief error of laplace + mc at {n} visited arms {mean_se(m, se, 3, True)} nats"
        verdict = judge([(m, se)], too_few="too few visited arms")
    else:
        numbers, verdict = "", "not judged (no laplace + mc pair, or no visited arm)"
    out.append({"claim": claim, "numbers": numbers, "verdict": verdict})
    return out
