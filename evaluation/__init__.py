"""Monte Carlo runner, regret metrics, results in xarray/netCDF, plots and the CLI."""

from evaluation.experiment import run_scenario
from evaluation.metrics import oracle_reward, pseudo_regret
from evaluation.results import final_regret_table, open_results, to_dataset, write_netcdf
from evaluation.runner import ExperimentConfig, PolicyResult, run_experiment, simulate_policy
from evaluation.scenarios import SCENARIOS, Scenario, get_scenario
from models import _config  # noqa: F401  (float64 by default)

__all__ = [
    "SCENARIOS",
    "ExperimentConfig",
    "PolicyResult",
    "Scenario",
    "final_regret_table",
    "get_scenario",
    "open_results",
    "oracle_reward",
    "pseudo_regret",
    "run_experiment",
    "run_scenario",
    "simulate_policy",
    "to_dataset",
    "write_netcdf",
]
