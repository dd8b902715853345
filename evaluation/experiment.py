"""From a scenario to a results Dataset: :func:`resolve_experiment` turns names into objects, :func:`run_scenario` runs them."""

import dataclasses
from typing import NamedTuple

from bandits.instance import BanditInstance
from bandits.policies import parse_policies
from evaluation.results import to_dataset
from evaluation.runner import ExperimentConfig, run_experiment
from evaluation.scenarios import Scenario, get_scenario
from models import with_precision


class Experiment(NamedTuple):
    """An experiment with every name resolved (:func:`resolve_experiment`).

    Attributes
    ----------
    scenario : Scenario
        Its preference schedule.
    policies : dict
        Label -> policy object.
    config : ExperimentConfig
        Sizes, seed, model and back-end (checked).
    instance : BanditInstance
    """

    scenario: Scenario
    policies: dict
    config: ExperimentConfig
    instance: BanditInstance


def resolve_experiment(
    scenario: str | Scenario = "stationary",
    *,
    policies: str | list | dict | None = None,
    n_runs: int | None = None,
    n_steps: int | None = None,
    mode: str | None = None,
    seed: int | None = None,
    backend: str | None = None,
    backend_options: dict | None = None,
    efe: str | None = None,
    instance: BanditInstance | None = None,
    progress: bool = True,
    model: str | None = None,
    model_options: dict | None = None,
) -> Experiment:
    """Turn the names of an experiment into the objects that run it: the one place where that happens.

    Every argument left ``None`` takes the scenario file's value. The CLI, the
    sweeps, the trials grid and the EFE analysis all reach the runner through
    here (by :func:`run_scenario`); later layers receive objects.

    Parameters
    ----------
    scenario : str or Scenario
        A name (``"stationary"``, ``"dynamic"``, or one in ``$AIF_CMAB_SCENARIOS``),
        a path to a TOML file, or a :class:`~evaluation.scenarios.Scenario`.
    policies : str, list of str or dict, optional
        Comma-separated names or a list of them (the scenario's labels, such as ``egreedy (running)``,
        with its hyperparameters, or any registered policy) or ``name -> policy``.
        Default: the scenario's policies.
    n_runs, n_steps : int, optional
    mode : {"label", "model"}, optional
    seed : int, optional
    backend : str, optional
        ``laplace``, ``laplace-batch``, ``nuts`` or ``vi``. When it is left to
        the scenario (``laplace``) and the model has no online update, the run
        falls back to ``laplace-batch`` with a warning.
    backend_options : dict, optional
        Options of the back-end (:func:`inference.get_backend`); default: the scenario's ``[backend_options]``.
    efe : str, optional
        The EFE approximation of the ``aif`` policy (:data:`bandits.efe.METHODS`).
    instance : BanditInstance, str or path, optional
        An instance, or a name (``"cuprite"``, ``"gaussian"``) or instance file as the CLI takes it.
        Defaults to :func:`bandits.scene.default_instance`, the synthetic
        Cuprite-like scene through the pipeline (built once, then cached).
    model : str, optional
        A registered arm model (:func:`models.available_models`); default: the scenario's (the softmax arm).
    model_options : dict, optional
        Hyperparameters of the model's program (``concentration``, ``pool_scale``), over the scenario's.

    Returns
    -------
    Experiment

    Raises
    ------
    ValueError
        For an unknown scenario, policy, model, back-end or approximation, ``efe``
        without an ``aif`` policy, or a bad count (:class:`~evaluation.runner.ExperimentConfig`).
    """
    from inference.backends import fallback_backend, keeps_history
    from models import get_model

    spec = scenario if isinstance(scenario, Scenario) else get_scenario(scenario)
    arm_model = get_model(spec.model if model is None else model)
    if model is not None and arm_model.name != spec.model:
        model_options = dict(model_options or {})  # the scenario's model options are for its own model
    else:
        model_options = {**spec.model_options, **(model_options or {})}
    if isinstance(policies, list | tuple) and all(isinstance(p, str) for p in policies):
        policies = ",".join(policies)  # ["aif", "ts"] means what "aif,ts" does (it was "'list' object has no attribute 'items'")
    if policies is None:
        policies = spec.make_policies()
    elif isinstance(policies, str):
        policies = spec.make_policies(parse_policies(policies, extra=spec.policies))
    elif not isinstance(policies, dict):
        raise ValueError(f"policies must be names (a comma-separated string or a list of them) or a dict name -> policy, got {policies!r}")
    if not policies:
        raise ValueError("no policy given")
    if efe is not None:
        from bandits.policies import ActiveInference

        if not any(isinstance(p, ActiveInference) for p in policies.values()):
            raise ValueError("efe sets the approximation of the aif policy, and no aif policy is run")
        policies = {n: dataclasses.replace(p, method=efe) if isinstance(p, ActiveInference) else p for n, p in policies.items()}
    if backend is None and not keeps_history(spec.backend):  # the scenario's online default may not fit the model
        backend = fallback_backend(arm_model)
    # The scenario's back-end options are for its own back-end.
    scenario_options = spec.backend_options if backend in (None, spec.backend) else {}
    config = ExperimentConfig(
        n_runs=spec.n_runs if n_runs is None else n_runs,
        n_steps=spec.n_steps if n_steps is None else n_steps,
        mode=spec.mode if mode is None else mode,
        seed=spec.seed if seed is None else seed,
        backend=spec.backend if backend is None else backend,
        prior_mean=spec.prior_mean,
        prior_var=spec.prior_var,
        backend_options=dict(scenario_options if backend_options is None else backend_options),
        model=arm_model.name,
        model_options=model_options,
    )
    if instance is None:
        from bandits.scene import default_instance

        instance = default_instance(progress=progress)
    elif not isinstance(instance, BanditInstance):  # a name or a path, as the CLI takes it
        from bandits.scene.default import resolve_instance

        instance = resolve_instance(instance, progress=progress)
    return Experiment(spec, policies, config, instance)


class Simulation(NamedTuple):
    """What :func:`simulate_scenario` returns: the resolved experiment, its schedule, the shared draws and each policy's records."""

    experiment: Experiment
    preferences: object  # (T, F)
    targets: object  # (T,)
    draws: object  # StepDraw, leading axes (run, step)
    results: dict  # label -> PolicyResult


@with_precision
def simulate_scenario(scenario: str | Scenario = "stationary", *, precision: str = "float64", **names) -> Simulation:
    """Resolve and run a scenario (:func:`resolve_experiment`, then the runner); the raw records, before any Dataset.

    ``names`` are those of :func:`run_scenario`. Decision logs
    (:func:`evaluation.logs.logs_from_experiment`) are made from this.
    """
    experiment = resolve_experiment(scenario, **names)
    spec, policies, config, instance = experiment
    preferences, targets = spec.schedule(instance, config.n_steps)
    progress = names.get("progress", True)
    draws, results = run_experiment(instance, policies, preferences, targets, config, progress=progress, precision=precision)
    return Simulation(experiment, preferences, targets, draws, results)


def results_dataset(simulation: Simulation):
    """The results Dataset (:func:`evaluation.results.to_dataset`) of a :class:`Simulation`."""
    spec, policies, config, instance = simulation.experiment
    return to_dataset(
        instance,
        simulation.draws,
        simulation.results,
        simulation.preferences,
        simulation.targets,
        config,
        extra_attrs={"scenario": spec.name, "policy_params": {n: repr(p) for n, p in policies.items()}},
        policies=policies,
    )


@with_precision
def run_scenario(scenario: str | Scenario = "stationary", *, precision: str = "float64", **names):
    """Run a scenario and return its results Dataset: :func:`resolve_experiment`, then the runner.

    ``names`` are the keywords of :func:`resolve_experiment` (``policies``,
    ``n_runs``, ``n_steps``, ``mode``, ``seed``, ``backend``, ``backend_options``,
    ``efe``, ``instance``, ``progress``, ``model``, ``model_options``); every one
    left out or ``None`` takes the scenario file's value. ``precision``
    (``"float64"`` or ``"float32"``) is the floating type of the run
    (:func:`models.computing_in`; no global JAX switch).
    """
    return results_dataset(simulate_scenario(scenario, precision=precision, **names))
