"""Stage 6, regret: the experiment each pair drives (and the gamma grid), and the variables it adds to the analysis."""

import numpy as np
import xarray as xr

from bandits.policies import ActiveInference
from evaluation.approximation_study.exploration import CURVES, PER_RUN, results_exploration
from evaluation.efe_analysis.config import AnalysisConfig


def pair_record(scenario, instance, config: AnalysisConfig, backend: str, approximation: str, gamma: float, seed: int) -> dict:
    """One pair's regret experiment at ``gamma`` on the draws of ``seed``: its record.

    ``{"final_regret": (R,), "seconds": float}`` and the exploration measures
    (:func:`~evaluation.approximation_study.exploration.results_exploration`).
    """
    from evaluation.experiment import run_scenario

    ds = run_scenario(
        scenario,
        policies={"aif": ActiveInference(gamma, method=approximation, n_samples=config.n_samples)},
        n_runs=config.regret_runs,
        n_steps=config.regret_steps,
        seed=seed,
        backend=backend,
        backend_options=config.runner_options.get(backend, {}),
        instance=instance,
        progress=False,
        model=config.model,
        model_options=config.model_options,
    )
    return {
        "final_regret": ds["cumulative_regret"].isel(step=-1).sel(policy="aif").values,
        "seconds": float(ds["run_seconds"].sel(policy="aif") + ds["compile_seconds"].sel(policy="aif")),
        **results_exploration(ds),
    }


#: The fields of a pair's record besides its final regret (checked when a checkpoint is read back).
RECORD_FIELDS = ("seconds",) + PER_RUN + CURVES


def regret_stage(scenario, instance, config: AnalysisConfig, bar=None, checkpoint=None, precision: str = "float64") -> dict:
    """Stage 6, regret: an AIF experiment per (back-end, approximation), and the gamma grid when the config has one.

    Every pair runs ``scenario`` with the same seed, so all see the same draws.
    With a :class:`~evaluation.analysis_checkpoint.Checkpoint`, a pair stored
    under the same key is read back instead of run, and each pair run is
    stored as soon as it ends (the grid's runs too, one file per gamma and seed).

    Returns
    -------
    dict of arrays: ``final_regret`` (b, a, run), ``regret_seconds`` (b, a), ``explore_<m>``
    (b, a, run) for the per-run measures and (b, a, step) for the curves; with a grid
    (:func:`~evaluation.approximation_study.gamma_grid.run_gamma_grid`) also ``grid_regret``
    (b, a, gamma, tuning run: ``config.tuning_runs`` of them, or ``regret_runs`` when 0),
    ``best_gamma`` (b, a), ``best_gamma_regret`` (b, a, run).
    """
    from dataclasses import replace

    from evaluation.analysis_checkpoint import regret_key
    from evaluation.approximation_study.gamma_grid import run_gamma_grid

    n_b, n_a = len(config.backends), len(config.approximations)
    n_runs = max(config.regret_runs, 1)
    out = {"final_regret": np.full((n_b, n_a, n_runs), np.nan), "regret_seconds": np.full((n_b, n_a), np.nan)}
    for name in PER_RUN:
        out[f"explore_{name}"] = np.full((n_b, n_a, n_runs), np.nan)
    for name in CURVES:
        out[f"explore_{name}"] = np.full((n_b, n_a, config.regret_steps), np.nan)
    if config.regret_runs <= 0:
        return out

    def run_pair(backend, approx, gamma, seed):
        main = np.isclose(gamma, config.gamma) and seed == config.seed
        tag = "" if main else f"_gamma{gamma:g}_seed{seed}"
        # the grid's tuning runs (another seed) may be fewer than the evaluation's (the paper's initial trials)
        runs = config.tuning_runs if seed != config.seed and config.tuning_runs else config.regret_runs
        run_config = replace(config, gamma=gamma, seed=seed, regret_runs=runs)
        stored = key = None
        if checkpoint is not None:
            key = regret_key(run_config, instance, precision, backend, approx)
            stored = checkpoint.load_regret(backend, approx, key, runs, fields=RECORD_FIELDS, tag=tag)
        if stored is None:
            if bar is not None:
                bar.set_postfix_str(f"regret {backend}/{approx}" + ("" if main else f" gamma {gamma:g}"))
            stored = pair_record(scenario, instance, run_config, backend, approx, gamma, seed)
            if checkpoint is not None:
                checkpoint.save_regret(backend, approx, key, stored, tag=tag)
        return stored

    records = {}
    for i, name in enumerate(config.backends):
        for j, approx in enumerate(config.approximations):
            records[name, approx] = record = run_pair(name, approx, config.gamma, config.seed)
            out["final_regret"][i, j], out["regret_seconds"][i, j] = record["final_regret"], record["seconds"]
            for measure in PER_RUN + CURVES:
                out[f"explore_{measure}"][i, j] = record[measure]
            if bar is not None:
                bar.update(1)
    if config.gamma_grid:
        grid = run_gamma_grid(run_pair, config.backends, config.approximations, config.gamma_grid, config.seed, config.gamma, records, bar)
        out.update({k: v for k, v in grid.items() if k != "best_gamma_records"})
    return out


#: Variables of the regret stage (:func:`regret_stage`) and their dims.
REGRET_DIMS = {
    "final_regret": ("backend", "approximation", "regret_run"),
    "regret_seconds": ("backend", "approximation"),
    **{f"explore_{m}": ("backend", "approximation", "regret_run") for m in PER_RUN},
    **{f"explore_{m}": ("backend", "approximation", "regret_step") for m in CURVES},
    "grid_regret": ("backend", "approximation", "gamma", "tuning_run"),
    "best_gamma": ("backend", "approximation"),
    "best_gamma_regret": ("backend", "approximation", "regret_run"),
}


def with_regret(ds: xr.Dataset, regret: dict, config: AnalysisConfig | None = None) -> xr.Dataset:
    """``ds`` with the regret stage's variables (:data:`REGRET_DIMS`; :func:`regret_stage`'s dict).

    The old variables are dropped first, so a grid-only Dataset or a file with
    another regret stage takes the new one whole. ``config`` gives the grid's
    ``gamma`` coordinate.
    """
    ds = ds.drop_vars([v for v in (*REGRET_DIMS, "regret_run", "regret_step", "gamma", "tuning_run") if v in ds.variables])
    ds.attrs = {k: v for k, v in ds.attrs.items() if k != "checkpoint_key"}  # a new dict: the caller's stays as it was
    ds = ds.assign({name: (REGRET_DIMS[name], value) for name, value in regret.items()})
    coords = {"regret_run": np.arange(regret["final_regret"].shape[-1])}
    if "explore_best_rate" in regret:
        coords["regret_step"] = np.arange(regret["explore_best_rate"].shape[-1])
    if "grid_regret" in regret:
        coords["gamma"] = list(config.gamma_grid)
        coords["tuning_run"] = np.arange(regret["grid_regret"].shape[-1])
    return ds.assign_coords(coords)
