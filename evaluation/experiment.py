"""One call from a scenario to a results Dataset: the path the CLI and notebooks take."""

from bandits.instance import BanditInstance
from bandits.policies import make_policy, parse_policies
from evaluation.results import to_dataset
from evaluation.runner import ExperimentConfig, run_experiment
from evaluation.scenarios import get_scenario

DEFAULT_POLICIES = "aif,ts,ucb,egreedy,softmax,oracle"


def run_scenario(
    scenario: str = "stationary",
    *,
    policies: str | dict = DEFAULT_POLICIES,
    n_runs: int = 100,
    n_steps: int | None = None,
    mode: str = "label",
    seed: int = 0,
    backend: str = "laplace",
    instance: BanditInstance | None = None,
    progress: bool = True,
):
    """Run a named scenario and return its results Dataset.

    Parameters
    ----------
    scenario : {"stationary", "dynamic"}
    policies : str or dict
        Comma-separated CLI names (paper hyperparameters) or ``name -> policy``.
    n_runs, n_steps : int
        Monte Carlo runs; steps (the scenario's horizon when ``None``).
    mode : {"label", "model"}
    seed : int
    backend : str
    instance : BanditInstance, optional
        Defaults to :func:`bandits.scene.default_instance`, the synthetic
        Cuprite-like scene through the pipeline (built once, then cached).
    """
    spec = get_scenario(scenario)
    if isinstance(policies, str):
        policies = {name: make_policy(name) for name in parse_policies(policies)}
    if not policies:
        raise ValueError("no policy given")
    config = ExperimentConfig(
        n_runs=n_runs, n_steps=spec.n_steps if n_steps is None else n_steps, mode=mode, seed=seed, backend=backend
    )
    if instance is None:
        from bandits.scene import default_instance

        instance = default_instance(progress=progress)
    preferences, targets = spec.schedule(instance, config.n_steps)
    draws, results = run_experiment(instance, policies, preferences, targets, config, progress=progress)
    return to_dataset(
        instance,
        draws,
        results,
        preferences,
        targets,
        config,
        extra_attrs={"scenario": scenario, "policy_params": {n: repr(p) for n, p in policies.items()}},
    )
