"""The paper's claims judged on our results: each with a stated rule, and the verdict follows from the numbers.

The headline regret is the paper's: the **realised regret**, the best-fit
oracle's reward minus the policy's on the same draws (:mod:`evaluation.metrics`).
The claims are about the paper's five learning policies (aif, ts, ucb,
egreedy, softmax); ``ids`` and ``bayes-ucb``, the information-theoretic
rivals on the same beliefs, are ranked beside them.


- "AIF and softmax do best with a stationary preference": holds when AIF and
  softmax have the two lowest mean final realised regrets among the paper's
  learning policies.
- "AIF does best with a dynamic preference": judged twice, once with the
  classic baselines on the current target's statistics (``statistics =
  "target"``) and once on the running mean of rewards (``"running"``, the
  paper's form, stale after a switch). Holds when AIF has the lowest mean
  final realised regret and its paired difference to the runner-up (runs are
  paired by common random numbers) is more than two standard errors.
- "About 35 % of stationary runs get stuck or keep exploring": holds when
  AIF's share of stuck runs lies in 25-45 %. A run is stuck (or still
  exploring) when it chose the best site at fewer than half of the last
  quarter's steps (:func:`evaluation.metrics.stuck_by_site`); the older rule
  on the pseudo-regret rate (:func:`evaluation.metrics.stuck_runs`) is shown
  beside it.

A claim that fails is reported as failing, with the numbers that explain it:
how likely the target is at the sites, and the regret of choosing sites at
random (what a policy that learns nothing would get).

A claim is judged only on evidence that can support a verdict
(:func:`evidence_problem`): at least :data:`MIN_RUNS` runs and
:data:`MIN_STEPS` steps, the policies it compares present, one target
throughout for the stationary claims and at least one switch of target for
the dynamic one (so a copy of the stationary results given as the dynamic
ones is not judged). Otherwise the verdict is "not judged", with the reason.
"""

import numpy as np
import xarray as xr

from evaluation.metrics import paired_difference
from evaluation.paper_figures import (
    STUCK_RULES,
    stuck_share,
)
from evaluation.results import CLASSIC_KINDS, final_regret_table, policy_facts

#: The share of stationary runs the paper reports stuck or still exploring (about 35 %).
PAPER_STUCK_SHARE = 0.35
#: The fewest runs on which a claim is judged (a paired standard error over fewer is not worth a verdict).
MIN_RUNS = 10
#: The fewest steps on which a claim is judged.
MIN_STEPS = 10
#: The headline regret (the paper's).
HEADLINE = "realized_regret"
#: The learning policies the paper compares; its claims are judged among these.
PAPER_POLICIES = ("aif", "ts", "ucb", "egreedy", "softmax")
#: The classic policies, whose statistics come in two variants.
CLASSIC = CLASSIC_KINDS

#: What a classic policy on the running mean of its rewards knows (the other variants: each entry's ``knows``).
RUNNING_KNOWS = "the running mean of its rewards per site as collected (blind to a change of target); no context"


def knowledge(name, ds: xr.Dataset | None = None) -> str:
    """What the policy labelled ``name`` (in results ``ds``) knows: its kind's ``knows`` (:data:`bandits.policies.POLICIES`),
    :data:`RUNNING_KNOWS` for a classic policy on the running mean, with the back-end and EFE approximation it ran with
    (:func:`policy_facts`)."""
    from bandits.policies import POLICIES

    facts = policy_facts(ds, name)
    if facts["statistics"] == "running":
        return RUNNING_KNOWS
    ran = [f"{what} `{facts[key]}`" for what, key in (("back-end", "backend"), ("EFE", "approximation")) if facts[key]]
    entry = POLICIES.get(facts["kind"])
    known = entry.knows if entry is not None and entry.knows else "see its docstring"
    return known + (f" ({', '.join(ran)})" if ran else "")


def _labels(ds: xr.Dataset, kinds, statistics: str | None = None) -> list[str]:
    """The labels of ``ds``'s policies of ``kinds``, in that order; a classic one only with ``statistics`` when given."""
    facts = {str(p): policy_facts(ds, p) for p in ds["policy"].values}
    return [
        label
        for kind in kinds
        for label, f in facts.items()
        if f["kind"] == kind and (statistics is None or kind not in CLASSIC or f["statistics"] == statistics)
    ]


def random_choice_regret(ds: xr.Dataset, variable: str = "cumulative_regret") -> tuple[float, float]:
    """Mean and sd over runs of the final ``variable`` of choosing a site uniformly at random.

    The pseudo-regret from the per-pixel ``psi``; the site regret from
    ``site_psi``; the realised regret in expectation over the random choice,
    from the oracle's reward and every site's hit at each step (``hit``).
    """
    if variable == "cumulative_regret":
        psi = ds["psi"].values  # (run, step, arm)
        per_run = (psi.max(-1) - psi.mean(-1)).sum(-1)
    elif variable == "site_regret":
        per_step = ds["site_psi"].values[:, ds["target"].values].T  # (step, arm)
        per_run = np.full(ds.sizes["run"], (per_step.max(-1) - per_step.mean(-1)).sum())
    elif variable == "realized_regret":
        per_run = (ds["oracle_reward"].values - ds["hit"].values.mean(-1)).sum(-1)
    else:
        raise ValueError(f"no random-choice reference for {variable!r}")
    return float(per_run.mean()), float(per_run.std(ddof=1)) if per_run.size > 1 else 0.0


def _final(ds, name, variable=HEADLINE):
    return ds[variable].sel(policy=name).isel(step=-1).values


def _ranking(ds, names, variable=HEADLINE):
    table = final_regret_table(ds, variable)
    names = [n for n in names if n in ds["policy"].values]
    return sorted(names, key=lambda n: float(table["mean"].sel(policy=n))), table


def _measured(rank, table) -> str:
    return ", ".join(f"{n} {float(table['mean'].sel(policy=n)):.2f}" for n in rank)


def _others(ds) -> list[str]:
    """Learning policies beyond the paper's (ids, bayes-ucb) present in ``ds``."""
    return [str(p) for p in ds["policy"].values if policy_facts(ds, p)["kind"] not in (*PAPER_POLICIES, "oracle")]


def target_landscape(ds: xr.Dataset) -> str:
    """Per target, the sites of highest ``site_psi``: where the preferred label can be found at all."""
    parts = []
    arms = [str(a) for a in ds["arm"].values]
    for target in dict.fromkeys(str(n) for n in ds["target_name"].values):
        psi = ds["site_psi"].sel(outcome=target).values
        order = np.argsort(-psi)
        top = ", ".join(f"{arms[k]} {psi[k]:.3f}" for k in order[:3])
        parts.append(f"{target}: best {top}")
    return "; ".join(parts)


def _beside(ds, rank_names) -> str:
    """Where ids and bayes-ucb rank beside the paper's policies."""
    others = _others(ds)
    if not others:
        return ""
    rank, table = _ranking(ds, list(rank_names) + others)
    return f" With ids and bayes-ucb beside them: {_measured(rank, table)}."


def _stationary_claim(ds) -> dict:
    rank, table = _ranking(ds, PAPER_POLICIES)
    top2 = rank[:2]
    holds = set(top2) == {"aif", "softmax"}
    other = rank[0] if rank[0] != "aif" else rank[1]
    d, se = paired_difference(_final(ds, "aif"), _final(ds, other))
    rnd = random_choice_regret(ds, HEADLINE)
    best = float(table["mean"].sel(policy=rank[0]))
    why = ""
    if not holds:
        why = (
            f"The two lowest are {top2[0]} and {top2[1]}. Where the target can be found: {target_landscape(ds)}. "
            f"Choosing sites at random gives {rnd[0]:.2f} ± {rnd[1]:.2f}; the best learning policy has {best:.2f}."
        )
    return {
        "claim": "AIF and softmax do best with a stationary preference",
        "measured": f"mean final realised regret, lowest first: {_measured(rank, table)}; "
        f"AIF - {other} = {d:+.2f} ± {se:.2f} (paired, 1 se).{_beside(ds, PAPER_POLICIES)}",
        "verdict": "holds" if holds else "does not hold",
        "why": why,
    }


def _dynamic_claim(ds, statistics: str) -> dict:
    names = _labels(ds, PAPER_POLICIES, statistics)
    label = "classic baselines on the " + ("running mean of rewards" if statistics == "running" else "current target's statistics")
    rank, table = _ranking(ds, names)
    runner_up = rank[1] if rank[0] == "aif" else rank[0]
    d, se = paired_difference(_final(ds, runner_up), _final(ds, "aif"))
    if rank[0] == "aif" and d > 2 * se:
        verdict = "holds"
    elif rank[0] == "aif":
        verdict = "holds, but within two standard errors"
    else:
        verdict = "does not hold"
    rnd = random_choice_regret(ds, HEADLINE)
    return {
        "claim": f"AIF does best with a dynamic preference ({label})",
        "measured": f"mean final realised regret, lowest first: {_measured(rank, table)}; "
        f"{runner_up} - AIF = {d:+.2f} ± {se:.2f} (paired, 1 se).{_beside(ds, names)}",
        "verdict": verdict,
        "why": ""
        if verdict == "holds"
        else (f"Where the targets can be found: {target_landscape(ds)}. Random choice gives {rnd[0]:.2f} ± {rnd[1]:.2f}."),
    }


def _stuck_claim(ds) -> dict:
    share = stuck_share(ds, "best-site")
    old = stuck_share(ds, "regret-rate")
    aif_share = share.get("aif", float("nan"))
    holds = abs(aif_share - PAPER_STUCK_SHARE) <= 0.10
    if holds:
        why = ""
    elif aif_share > PAPER_STUCK_SHARE:
        why = (
            f"AIF: {aif_share:.0%} of runs are not at the best site for at least half of the last quarter. "
            f"Where the target can be found: {target_landscape(ds)}."
        )
    else:
        why = f"AIF: {aif_share:.0%}, fewer than the paper's: most runs settle on the best site within the horizon."
    return {
        "claim": "About 35 % of stationary runs get stuck in a local minimum or keep exploring",
        "measured": f"share of runs stuck ({STUCK_RULES['best-site']}): "
        + ", ".join(f"{n} {v:.0%}" for n, v in share.items())
        + f"; by the pseudo-regret rate rule ({STUCK_RULES['regret-rate']}): "
        + ", ".join(f"{n} {v:.0%}" for n, v in old.items()),
        "verdict": "holds" if holds else "does not hold",
        "why": why,
    }


def evidence_problem(ds: xr.Dataset, kind: str, policies=PAPER_POLICIES) -> str | None:
    """Why ``ds`` cannot support a verdict on a ``kind`` ("stationary" or "dynamic") claim, or None when it can."""
    n_runs, n_steps = ds.sizes["run"], ds.sizes["step"]
    if n_runs < MIN_RUNS:
        return f"{n_runs} runs, fewer than the {MIN_RUNS} a paired comparison needs"
    if n_steps < MIN_STEPS:
        return f"{n_steps} steps, fewer than {MIN_STEPS}"
    missing = [p for p in policies if p not in ds["policy"].values]
    if missing:
        return f"the results have no {', '.join(missing)}"
    switches = int(np.sum(ds["target"].values[1:] != ds["target"].values[:-1]))
    if kind == "stationary" and switches:
        return f"the target changes {switches} times in these results: they are not a stationary experiment"
    if kind == "dynamic" and not switches:
        return "the target never changes in these results (a run shorter than one period, or stationary results)"
    return None


def _not_judged(claim: str, reason: str) -> dict:
    return {"claim": claim, "measured": "-", "verdict": "not judged", "why": f"Not judged: {reason}."}


def claims(stationary: xr.Dataset, dynamic: xr.Dataset) -> list[dict]:
    """The paper's three claims with our numbers and a verdict (rules in the module docstring).

    The dynamic claim is judged against each variant of the classic
    baselines present in ``dynamic`` (target statistics always; running
    statistics when the ``(running)`` variants were run). A claim whose
    results cannot support a verdict (:func:`evidence_problem`) is "not judged".
    """
    stationary_problem = evidence_problem(stationary, "stationary")
    dynamic_problem = evidence_problem(dynamic, "dynamic", ("aif",))
    out = [
        _not_judged("AIF and softmax do best with a stationary preference", stationary_problem)
        if stationary_problem
        else _stationary_claim(stationary)
    ]
    variants = ["target"] + (["running"] if _labels(dynamic, CLASSIC, "running") else [])
    for statistics in variants:
        label = (
            "classic baselines on the running mean of rewards"
            if statistics == "running"
            else "classic baselines on the current target's statistics"
        )
        if dynamic_problem:
            out.append(_not_judged(f"AIF does best with a dynamic preference ({label})", dynamic_problem))
        else:
            out.append(_dynamic_claim(dynamic, statistics))
    stuck = "About 35 % of stationary runs get stuck in a local minimum or keep exploring"
    out.append(_not_judged(stuck, stationary_problem) if stationary_problem else _stuck_claim(stationary))
    return out
