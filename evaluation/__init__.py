"""Monte Carlo runner, regret metrics, results in xarray/netCDF, plots and the CLI."""

from models._lazy import lazy_exports

#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`).
_EXPORTS = {
    "run_scenario": "evaluation.experiment",
    "resolve_experiment": "evaluation.experiment",
    "Experiment": "evaluation.experiment",
    "oracle_reward": "evaluation.metrics",
    "pseudo_regret": "evaluation.metrics",
    "final_regret_table": "evaluation.results",
    "open_results": "evaluation.results",
    "to_dataset": "evaluation.results",
    "write_netcdf": "evaluation.results",
    "ExperimentConfig": "evaluation.runner",
    "PolicyResult": "evaluation.runner",
    "run_experiment": "evaluation.runner",
    "simulate_policy": "evaluation.runner",
    "SCENARIOS": "evaluation.scenarios",
    "Scenario": "evaluation.scenarios",
    "get_scenario": "evaluation.scenarios",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
__all__ = sorted(_EXPORTS)
