"""The whole analysis, stage by stage, with checkpoints (:func:`analyze_efe`)."""

import json
import time
from dataclasses import asdict

import jax
import xarray as xr
from tqdm.auto import tqdm

from evaluation.efe_analysis.agreement import agreement_metrics
from evaluation.efe_analysis.beliefs import efe_grid
from evaluation.efe_analysis.config import AnalysisConfig
from evaluation.efe_analysis.dataset import analysis_dataset
from evaluation.efe_analysis.file_format import open_analysis, write_analysis
from evaluation.efe_analysis.reference import reference_stage
from evaluation.efe_analysis.regret import regret_stage, with_regret
from evaluation.efe_analysis.trajectories import analysis_inputs
from models import with_precision


@with_precision
def analyze_efe(
    instance, config: AnalysisConfig | None = None, *, progress: bool = True, precision: str = "float64", checkpoint=None
) -> xr.Dataset:
    """Run the whole analysis (:mod:`evaluation.efe_analysis`) and return its Dataset at ``precision`` (:func:`models.computing_in`).

    Six named stages: :func:`analysis_inputs` (trajectories), :func:`reference_stage`,
    :func:`efe_grid` (beliefs and the EFE grid), :func:`agreement_metrics`,
    :func:`regret_stage`, then :func:`analysis_dataset`.

    ``checkpoint`` (a folder, or None for none) keeps the Dataset of stages
    1-5 and each pair's regret as they are computed, and reuses those whose
    options, instance, precision, package versions and source match
    (:mod:`evaluation.analysis_checkpoint`): an interrupted analysis resumes
    where it stopped.
    """
    from evaluation.analysis_checkpoint import Checkpoint, grid_key

    config = AnalysisConfig() if config is None else config
    from evaluation.scenarios import get_scenario

    store = Checkpoint(checkpoint, open_analysis, write_analysis) if checkpoint is not None else None
    key_fit, key_ref, key_efe = jax.random.split(jax.random.PRNGKey(config.seed), 3)
    key = grid_key(config, instance, precision) if store is not None else None
    grid = store.load_grid(key) if store is not None else None
    n_pairs = len(config.backends) * len(config.approximations)
    total = (grid is None) * (1 + len(config.backends)) + (config.regret_runs > 0) * n_pairs * (
        1 + (len(config.gamma_grid) + 1) * bool(config.gamma_grid)
    )
    with tqdm(total=total, desc="analyze-efe", disable=not progress) as bar:
        if grid is None:
            timings = {}
            t0 = time.perf_counter()
            inputs = analysis_inputs(instance, config, key_ref)
            timings["trajectories"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            bar.set_postfix_str("reference NUTS")
            reference = reference_stage(inputs, instance, config, key_ref)
            timings["reference"] = time.perf_counter() - t0
            bar.update(1)
            out = efe_grid(inputs, instance, config, key_fit, key_efe, bar, timings, reference)
            metrics = agreement_metrics(out["G"], reference.G, config.gamma)
            grid = analysis_dataset(inputs, reference, out, metrics, None, instance, config, timings)
            if store is not None:
                store.save_grid(grid, key)
        t0 = time.perf_counter()
        regret = regret_stage(get_scenario(config.scenario), instance, config, bar, store, precision)
    timings = {**json.loads(grid.attrs["timings"]), "regret": time.perf_counter() - t0}
    reused = store.reused if store is not None else []
    return with_regret(grid, regret, config).assign_attrs(
        config=json.dumps(asdict(config)), timings=json.dumps(timings), reused_checkpoints=json.dumps(reused)
    )
