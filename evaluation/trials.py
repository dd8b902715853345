"""The paper's "initial trials": a small hyperparameter grid and the regret of each setting.

The grid is data (``evaluation/scenario_files/initial_trials.toml``): per
policy, a list of values per hyperparameter (several hyperparameters of one
policy combine as a Cartesian product). Every setting of every policy runs in
one experiment per scenario (common random numbers: all settings see the same
pixel draws), with ``n_runs`` runs. Until the Dask sweep runner exists this is
a loop over scenarios here.
"""

import itertools
from importlib import resources
from pathlib import Path

import numpy as np
import xarray as xr

from bandits.policies import make_policy

#: The regret each setting is judged by: the paper's realised regret (:mod:`evaluation.metrics`).
REGRET = "realized_regret"


def load_trials(path=None) -> dict:
    """Read a trials file: ``{"n_runs": int, "scenarios": [...], "grid": {policy: {param: [values]}}}``.

    Raises
    ------
    ValueError
        For a missing grid, an empty value list or an unknown policy or hyperparameter.
    """
    from evaluation.scenarios import read_toml

    path = Path(str(resources.files("evaluation") / "scenario_files" / "initial_trials.toml")) if path is None else Path(path)
    raw = read_toml(path, "trials file")
    grid = raw.get("grid")
    if not grid:
        raise ValueError(f"{path}: no [grid.<policy>] table")
    for policy, params in grid.items():
        for name, values in params.items():
            if not isinstance(values, list) or not values:
                raise ValueError(f"{path}: grid.{policy}.{name} must be a non-empty list")
            try:
                make_policy(policy, **{name: values[0]})
            except TypeError as err:
                raise ValueError(f"{path}: grid.{policy}: {err}") from None
    return {"n_runs": int(raw.get("n_runs", 20)), "scenarios": list(raw.get("scenarios", ["stationary"])), "grid": grid}


def grid_settings(grid: dict) -> list[tuple[str, str, dict]]:
    """``(label, policy, hyperparameters)`` for every setting, e.g. ``("egreedy epsilon=0.1", "egreedy", {...})``."""
    settings = []
    for policy, params in grid.items():
        names = list(params)
        for values in itertools.product(*(params[n] for n in names)):
            hyper = dict(zip(names, values))
            label = f"{policy} " + " ".join(f"{n}={v:g}" for n, v in hyper.items())
            settings.append((label, policy, hyper))
    return settings


def run_trials(trials: dict, *, instance=None, n_runs: int | None = None, progress: bool = True, precision: str = "float64") -> xr.Dataset:
    """Run every setting on every scenario; final regret per (scenario, setting, run), computed at ``precision``.

    Returns
    -------
    xarray.Dataset
        ``final_regret (scenario, setting, run)`` (the final :data:`REGRET`), its ``mean``, ``sd``,
        ``median`` and standard error ``se`` over runs, and per setting the
        coordinates ``policy``, ``parameters`` (JSON) and ``is_paper`` (the
        scenario file's own value).
    """
    import json

    from evaluation.experiment import run_scenario
    from evaluation.scenarios import get_scenario

    settings = grid_settings(trials["grid"])
    n_runs = trials["n_runs"] if n_runs is None else n_runs
    finals, paper = [], []
    for scenario in trials["scenarios"]:
        spec = get_scenario(scenario)
        policies = {label: make_policy(policy, **hyper) for label, policy, hyper in settings}
        ds = run_scenario(spec, policies=policies, n_runs=n_runs, instance=instance, progress=progress, precision=precision)
        finals.append(ds[REGRET].isel(step=-1).values)
        paper.append([all(spec.policies.get(p, {}).get(k) == v for k, v in h.items()) for _, p, h in settings])
    final = np.stack(finals)  # (scenario, setting, run)
    dims = ("scenario", "setting")
    return xr.Dataset(
        {
            "final_regret": (("scenario", "setting", "run"), final),
            "mean": (dims, final.mean(-1)),
            "sd": (dims, final.std(-1, ddof=1)),
            "se": (dims, final.std(-1, ddof=1) / np.sqrt(final.shape[-1])),
            "median": (dims, np.median(final, -1)),
            "is_paper": (dims, np.array(paper)),
        },
        coords={
            "scenario": trials["scenarios"],
            "setting": [s[0] for s in settings],
            "policy": ("setting", [s[1] for s in settings]),
            "parameters": ("setting", [json.dumps(s[2]) for s in settings]),
        },
        attrs={"n_runs": n_runs, "grid": json.dumps(trials["grid"]), "regret": REGRET},
    )
