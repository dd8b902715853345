"""Experiment results as an xarray Dataset, written to and read from netCDF.

Dims (docs/design.md, section 2): ``policy, run, step, arm, outcome``. Variables:

- ``choice, observed, reward`` (policy, run, step): the decisions, the label
  observed at the chosen arm, and the reward (observed == target). The
  observed label is called ``observed`` because ``outcome`` is the dimension
  of the F labels (xarray cannot hold a variable and a dimension of one name);
- ``target`` (step), ``preference`` (step, outcome): the preference schedule;
- ``psi`` (run, step, arm): ``p(f_p | Theta*_k, x_{k,t})``, shared by all policies;
- three cumulative regrets (policy, run, step), :mod:`evaluation.metrics`:
  ``realized_regret`` (the paper's: oracle reward minus the policy's, the
  headline), ``site_regret`` (the paper's eq. 2, from ``site_psi``) and
  ``cumulative_regret`` (the contextual pseudo-regret, whose per-step terms
  are ``regret``);
- ``site_psi`` (arm, outcome): each site's mean probability of each label
  over its pixels under ``Theta*``; ``best_site`` (step): the site of highest
  ``site_psi`` for the step's target; ``hit`` (run, step, arm): whether
  each site's outcome at the step was the target (shared by all policies),
  ``oracle_reward`` (run, step): the best-fit oracle's reward;
- ``efe, risk, ambiguity, action_prob`` (policy, run, step, arm): NaN where a
  policy does not compute them;
- ``backend_<name>`` (policy, run, step): the back-end's diagnostics of each
  step's update (NUTS ``divergences``, ``accept_prob``, ``leapfrog_steps``;
  SVI ``elbo_loss``; batch Laplace ``grad_norm``, ``newton_iterations``),
  NaN for policies that keep no belief.

``attrs`` hold the config, seed, package versions and the instance provenance
as JSON strings, so the file stays netCDF-safe.

On disk (:func:`write_netcdf`) the Dataset is the root group, so
``xr.open_dataset``, ``open_mfdataset`` and ``aif-cmab combine`` read it as
before; the back-ends' diagnostics are also copied, without their
``backend_`` prefix, into a ``sample_stats`` group (with ``diverging``, true
where an update had a divergent transition), where ArviZ users look for them:
``arviz.from_netcdf(path)["sample_stats"]``.
"""

import json
from dataclasses import asdict, is_dataclass
from importlib import metadata
from pathlib import Path

import numpy as np
import xarray as xr

from bandits import netcdf
from bandits.policies import classic_kinds
from evaluation.metrics import best_sites, oracle_reward, pseudo_regret, site_regret

#: The regrets a results file holds, the paper's first (the headline); name -> what it is.
REGRETS = {
    "realized_regret": "realised regret: best-fit oracle reward minus the policy's (the paper's results)",
    "site_regret": "site regret: T psi* - sum_k N_T(k) psi_k over site means (the paper's eq. 2)",
    "cumulative_regret": "pseudo-regret: sum_t psi*_t - psi_{a_t,t} at the pixels shown (contextual)",
}

_PACKAGES = ("aif-cmab", "jax", "jaxlib", "numpyro", "numpy", "xarray", "arviz", "netCDF4")


def package_versions() -> dict:
    """Versions of the packages that produced a result."""
    out = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "not installed"
    return out


def policy_coordinates(policies: dict, backend: str) -> dict:
    """What each policy of a results file is, as coordinates along ``policy`` (so no reader parses a label).

    ``policy_kind`` the registry name (``"egreedy"`` for the label ``"egreedy (running)"``), ``policy_statistics``
    what a classic policy's mean rewards come from (``"target"`` or ``"running"``; ``""`` for the others),
    ``policy_backend`` the back-end of the beliefs it decides from (``""`` for a policy without beliefs),
    ``policy_approximation`` the EFE approximation of an active-inference policy (``""`` otherwise).
    A policy object of an unregistered class is named by its class.
    """
    from bandits.policies import POLICIES, policy_class

    named = {policy_class(name): name for name in POLICIES}
    objects = list(policies.values())
    kinds = [named.get(type(p), type(p).__name__) for p in objects]
    values = {
        "policy_kind": kinds,
        "policy_statistics": [str(getattr(p, "statistics", "")) for p in objects],
        "policy_backend": [backend if getattr(p, "uses_belief", False) else "" for p in objects],
        "policy_approximation": [str(p.method) if kind == "aif" else "" for p, kind in zip(objects, kinds)],
    }
    return {name: ("policy", np.asarray(v, dtype=str)) for name, v in values.items()}


#: The classic policies, whose mean rewards come from the current target's statistics or the running mean: the
#: entries of :data:`bandits.policies.POLICIES` with ``statistics`` (ucb, egreedy, softmax).
CLASSIC_KINDS = classic_kinds()


def policy_facts(ds: xr.Dataset, name) -> dict:
    """``{"kind", "statistics", "backend", "approximation"}`` of the policy labelled ``name`` in results ``ds``.

    Read from the file's :func:`policy_coordinates`. A results file written
    before them has none; its policy is then read from the label, the one
    place a label is parsed (``"egreedy (running)"``: kind ``egreedy`` on the
    running mean), and the back-end from its configuration (the
    approximation is then unknown, ``""``). ``ds=None`` reads the label alone.
    """
    if ds is not None and "policy_kind" in ds.coords:
        return {key: str(ds[f"policy_{key}"].sel(policy=name).item()) for key in ("kind", "statistics", "backend", "approximation")}
    base, _, variant = str(name).partition(" (")
    statistics = ("running" if variant.startswith("running") else "target") if base in CLASSIC_KINDS else ""
    from bandits.policies import POLICIES

    backend = ""
    if ds is not None and getattr(POLICIES.get(base), "uses_belief", False):
        try:
            backend = str(json.loads(ds.attrs.get("config", "{}")).get("backend", ""))
        except (json.JSONDecodeError, AttributeError):
            backend = ""
    return {"kind": base, "statistics": statistics, "backend": backend, "approximation": ""}


def to_dataset(instance, draws, results: dict, preferences, targets, config, extra_attrs=None, policies: dict | None = None) -> xr.Dataset:
    """Assemble the results of :func:`evaluation.runner.run_experiment` into a Dataset.

    ``policies`` (label -> policy object, as given to the runner) adds :func:`policy_coordinates`.
    """
    names = list(results)
    psi = np.asarray(draws.psi)
    outcomes_all = np.asarray(draws.outcomes)
    stack = lambda f: np.stack([f(results[n]) for n in names])  # noqa: E731
    choice = stack(lambda r: r.choice).astype(np.int32)
    reward = stack(lambda r: r.reward).astype(float)
    regret = pseudo_regret(psi[None], choice)
    best_reward = oracle_reward(psi, outcomes_all, np.asarray(targets)[None, :])
    site_psi = instance.site_psi()
    targets_np = np.asarray(targets)
    dims3 = ("policy", "run", "step")
    dims4 = dims3 + ("arm",)
    data = {
        "choice": (dims3, choice),
        "observed": (dims3, stack(lambda r: r.outcome).astype(np.int32)),
        "reward": (dims3, reward),
        "target": ("step", np.asarray(targets, dtype=np.int32)),
        "preference": (("step", "outcome"), np.asarray(preferences, dtype=float)),
        "psi": (("run", "step", "arm"), psi),
        "regret": (dims3, regret),
        "cumulative_regret": (dims3, np.cumsum(regret, axis=-1)),
        "realized_regret": (dims3, np.cumsum(best_reward[None] - reward, axis=-1)),
        "site_regret": (dims3, np.cumsum(site_regret(site_psi, targets_np, choice), axis=-1)),
        "site_psi": (("arm", "outcome"), site_psi),
        "hit": (("run", "step", "arm"), (outcomes_all == targets_np[None, :, None]).astype(np.int8)),
        "oracle_reward": (("run", "step"), best_reward.astype(np.int8)),
        "best_site": ("step", best_sites(site_psi, targets_np).astype(np.int32)),
        "efe": (dims4, stack(lambda r: r.info.efe)),
        "risk": (dims4, stack(lambda r: r.info.risk)),
        "ambiguity": (dims4, stack(lambda r: r.info.ambiguity)),
        "action_prob": (dims4, stack(lambda r: r.info.action_probs)),
        "compile_seconds": ("policy", np.array([results[n].compile_seconds for n in names])),
        "run_seconds": ("policy", np.array([results[n].run_seconds for n in names])),
    }
    for key in results[names[0]].diagnostics:
        data[f"backend_{key}"] = (dims3, stack(lambda r: r.diagnostics[key]).astype(float))
    ds = xr.Dataset(
        data,
        coords={
            "policy": names,
            "run": np.arange(choice.shape[1]),
            "step": np.arange(choice.shape[2]),
            "arm": list(instance.site_names),
            "outcome": list(instance.label_names),
        },
    )
    if policies is not None:
        ds = ds.assign_coords(policy_coordinates({n: policies[n] for n in names}, config.backend))
    ds["target_name"] = ("step", np.asarray(instance.label_names)[np.asarray(targets)])
    ds["regret"].attrs["long_name"] = "pseudo-regret psi*_t - psi_{a_t,t}"
    for name, text in REGRETS.items():
        ds[name].attrs["long_name"] = text
    ds.attrs.update(
        {
            "title": "aif-cmab Monte Carlo experiment",
            **netcdf.format_stamp("results"),
            "config": json.dumps(_jsonable(config)),
            "seed": int(config.seed),
            "versions": json.dumps(package_versions()),
            "instance_provenance": json.dumps(instance.provenance),
        }
    )
    if extra_attrs:
        ds.attrs.update({k: json.dumps(v) if not isinstance(v, (str, int, float)) else v for k, v in extra_attrs.items()})
    return ds


def results_tree(ds: xr.Dataset) -> xr.DataTree:
    """``ds`` as the root of a DataTree with a ``sample_stats`` group of the back-ends' diagnostics (if any)."""
    stats = {name.removeprefix("backend_"): ds[name] for name in ds.data_vars if name.startswith("backend_")}
    children = {}
    if stats:
        group = xr.Dataset(stats)
        if "divergences" in group:
            group["diverging"] = (group["divergences"] > 0).where(group["divergences"].notnull())
        group.attrs["description"] = (
            "the back-end's diagnostics of each step's update, per (policy, run, step); NaN for policies that keep no belief"
        )
        children["sample_stats"] = xr.DataTree(group)
    return xr.DataTree(ds, children=children)


def write_netcdf(ds: xr.Dataset, path) -> Path:
    """Write a results Dataset atomically (:func:`bandits.netcdf.write_netcdf`), diagnostics also in ``sample_stats``."""
    return netcdf.write_netcdf(results_tree(ds), path)


def _jsonable(config) -> dict:
    return asdict(config) if is_dataclass(config) else dict(config)


def open_results(path) -> xr.Dataset:
    """Open a results file written by :func:`write_netcdf` (loaded into memory).

    Raises
    ------
    ValueError
        If the file is not an aif-cmab results file.
    """
    path = Path(path)
    ds = netcdf.open_netcdf(path, "results file")
    if "cumulative_regret" not in ds or "policy" not in ds.dims:
        if ds.attrs.get("title") == "aif-cmab EFE approximation analysis":
            raise ValueError(
                f"{path} is an EFE analysis file (aif-cmab analyze-efe), not experiment results; "
                "open it with evaluation.efe_analysis.open_analysis"
            )
        raise ValueError(f"{path} is not an aif-cmab results file (no cumulative_regret by policy)")
    netcdf.check_format(ds.attrs, "results", path)
    return ds


def final_regret_table(ds: xr.Dataset, variable: str = "realized_regret") -> "xr.Dataset":
    """Final regret per policy (``variable``, the paper's realised regret by default): mean, sd and median over runs.

    Raises
    ------
    ValueError
        For a regret the file does not hold (one written before ``site_regret`` existed).
    """
    if variable not in ds:
        raise ValueError(f"the results hold no {variable} (written by an older aif-cmab); run the experiment again")
    final = ds[variable].isel(step=-1)
    return xr.Dataset(
        {
            "mean": final.mean("run"),
            "sd": final.std("run", ddof=1) if ds.sizes["run"] > 1 else final.std("run"),
            "median": final.median("run"),
        }
    )


def trouble_counts(ds: xr.Dataset) -> dict:
    """``policy -> {trouble: count}`` of the updates whose back-end reported trouble (empty when none did).

    Counted: updates with NUTS divergences (``backend_divergences > 0``),
    Newton solves of the batch Laplace that hit their iteration limit
    (``backend_newton_iterations >= max_iter``, 50 unless the back-end options
    say otherwise), and non-finite ELBO losses of the variational back-end.
    Policies that keep no belief (all diagnostics NaN) have none.
    """
    config = json.loads(ds.attrs.get("config", "{}"))
    max_iter = config.get("backend_options", {}).get("max_iter", 50)
    out = {}
    for name in ds["policy"].values:
        found = {}
        if "backend_divergences" in ds:
            found["updates with NUTS divergences"] = int((ds["backend_divergences"].sel(policy=name) > 0).sum())
        if "backend_newton_iterations" in ds:
            found["unconverged Newton solves"] = int((ds["backend_newton_iterations"].sel(policy=name) >= max_iter).sum())
        if "backend_elbo_loss" in ds:
            loss = ds["backend_elbo_loss"].sel(policy=name).values
            if np.isfinite(loss).any():
                found["non-finite ELBO losses"] = int((~np.isfinite(loss)).sum())
        found = {k: v for k, v in found.items() if v}
        if found:
            out[str(name)] = found
    return out


def trouble_lines(ds: xr.Dataset) -> list[str]:
    """One line per policy with trouble (:func:`trouble_counts`), out of its ``run x step`` updates."""
    updates = ds.sizes["run"] * ds.sizes["step"]
    return [
        f"{name}: " + ", ".join(f"{v} {k}" for k, v in found.items()) + f" (of {updates} updates)"
        for name, found in trouble_counts(ds).items()
    ]
