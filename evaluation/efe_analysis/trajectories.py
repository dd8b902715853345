"""Stage 1, trajectories: the decision states cut from real AIF runs, and what every later stage reads."""

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from bandits.policies import ActiveInference
from evaluation.efe_analysis.config import BELIEF_DRAWS, AnalysisConfig
from inference.arms import param_belief, starting_belief
from inference.backends import backend_spec, default_backend
from inference.belief import GaussianBelief
from inference.history import History
from models import code_outcome, code_preference, get_model


class States(NamedTuple):
    """Decision states taken along trajectories (leading axis: state)."""

    histories: History  # fields (S, K, N, ...)
    contexts: np.ndarray  # (S, K, C)
    preference: np.ndarray  # (S, F)
    run: np.ndarray  # (S,)
    step: np.ndarray  # (S,)


def collect_states(instance, scenario, config: AnalysisConfig) -> States:
    """Run AIF (the model's default back-end) on ``scenario`` and cut the trajectories at ``config.state_steps``.

    The histories hold the outcomes as the program sees them (hits and misses
    of the target of their step for a binary model), and the preference is
    over those outcomes.
    """
    from evaluation.experiment import simulate_scenario

    n_steps = max(config.state_steps) + 1
    model = get_model(config.model)
    simulation = simulate_scenario(  # resolved as every experiment is (evaluation.experiment.resolve_experiment)
        scenario,
        policies={"aif": ActiveInference(config.gamma)},
        n_runs=config.n_runs,
        n_steps=n_steps,
        seed=config.seed,
        backend=default_backend(model),
        instance=instance,
        progress=False,
        model=model.name,
        model_options=config.model_options,
    )
    draws, results, preferences, targets = simulation.draws, simulation.results, simulation.preferences, simulation.targets
    choice = results["aif"].choice
    observed = np.asarray(code_outcome(model, jnp.asarray(results["aif"].outcome), jnp.asarray(targets)[None]))
    contexts_all = np.asarray(draws.contexts)  # (R, T, K, C)
    n_arms, n_features = contexts_all.shape[2:]
    cap = max(config.state_steps)
    rows = [(r, t) for r in range(config.n_runs) for t in config.state_steps]
    ctx = np.zeros((len(rows), n_arms, cap, n_features))
    out = np.zeros((len(rows), n_arms, cap), np.int32)
    mask = np.zeros((len(rows), n_arms, cap), bool)
    for i, (r, t) in enumerate(rows):
        for k in range(n_arms):
            past = np.flatnonzero(choice[r, :t] == k)
            ctx[i, k, : len(past)] = contexts_all[r, past, k]
            out[i, k, : len(past)] = observed[r, past]
            mask[i, k, : len(past)] = True
    history = History(jnp.asarray(ctx), jnp.asarray(out), jnp.asarray(mask), jnp.asarray(mask.sum(-1), jnp.int32))
    return States(
        history,
        np.stack([contexts_all[r, t] for r, t in rows]),
        np.stack([np.asarray(code_preference(model, jnp.asarray(preferences[t]), int(targets[t]))) for _, t in rows]),
        np.array([r for r, _ in rows]),
        np.array([t for _, t in rows]),
    )


def map_states(fn, histories: History, key, repeats: int = 1):
    """``fn(key, history_of_one_arm)`` over every (state, arm): outputs with leading axes ``(S, K)``.

    The (state, arm) pairs are flattened into one ``vmap``: JAX batches a ``while_loop`` (NUTS' tree building,
    an optimiser's loop) anew at every ``vmap`` level, re-tracing its body, and a level costs more the more
    loops it batches. Pair ``i`` (row-major) gets the ``i``-th key of ``split(key, S K)``, as the two nested
    ``vmap`` of the first version did, and gets the same numbers (the NUTS beliefs of ``analyze-efe --quick``
    are equal to the last bit; their program traced in 1.6-2.4 s instead of 3.7).

    With ``repeats = R > 1`` (a sampler's chains), ``fn`` runs ``R`` times per pair, on the keys
    ``split(k_i, R)``, with the pair's history copied into each lane, in the same flattened ``vmap``; the
    outputs have leading axes ``(S, K, R)``. The reference NUTS' program so traced in 1.8-2.3 s instead of
    about 6 (three levels: states, arms, chains sharing the history). A chain then reads its own copy of the
    history, which rounds the potential's sums otherwise, so its draws differ from the three-level
    version's (the same sampler and law; NUTS amplifies the last bit).
    """
    n_states, n_arms = histories.count.shape
    pairs = n_states * n_arms

    def mapped(key, histories):
        keys = jax.random.split(key, pairs)
        if repeats > 1:
            keys = jax.vmap(lambda k: jax.random.split(k, repeats))(keys).reshape(pairs * repeats, *keys.shape[1:])
        flat = jax.tree.map(lambda a: jnp.repeat(a.reshape(pairs, *a.shape[2:]), repeats, axis=0), histories)
        lead = (n_states, n_arms) if repeats == 1 else (n_states, n_arms, repeats)
        return jax.tree.map(lambda a: a.reshape(*lead, *a.shape[1:]), jax.vmap(fn)(keys, flat))

    return jax.jit(mapped)(key, histories)


def analysis_spec(
    config: AnalysisConfig, backend: str, n_features: int, n_labels: int, capacity: int, prior_mean: float, prior_var: float, dtype=None
):
    """The :class:`~inference.backends.BackendSpec` of ``backend`` for the analysis' model (:func:`inference.backends.backend_spec`)."""
    model = get_model(config.model)
    return backend_spec(
        backend,
        model=model,
        n_features=n_features,
        n_outcomes=model.n_model_outcomes(n_labels),
        capacity=capacity,
        prior_mean=prior_mean,
        prior_var=prior_var,
        model_options=config.model_options,
        dtype=dtype,
    )


def latent_belief(spec, key, dtype):
    """``belief -> what the policies see`` for the analysis' model: the belief itself, or each arm's parameter
    from ``BELIEF_DRAWS`` draws ``eps`` of ``key`` (:func:`inference.arms.param_belief`)."""
    if spec.model.gaussian_prior:
        return lambda belief: belief
    to_belief = param_belief(spec.flat, spec.model)
    eps = jax.random.normal(key, (BELIEF_DRAWS, spec.flat.dim), dtype)
    return lambda belief: to_belief(belief, eps)


class Inputs(NamedTuple):
    """What every stage after the trajectories reads: the scenario, the states, the prior and the model's parts."""

    scenario: Any
    states: States
    prior: GaussianBelief
    spec: Any  # the BackendSpec of the reference (inference.backends.backend_spec)
    to_belief: Callable
    contexts: Array  # (S, K, C)
    log_pref: Array  # (S, F)


def analysis_inputs(instance, config: AnalysisConfig, key) -> Inputs:
    """Stage 1, trajectories: the AIF runs whose states are analysed (:func:`collect_states`), and the model's prior."""
    from evaluation.scenarios import get_scenario

    scenario = get_scenario(config.scenario)
    states = collect_states(instance, scenario, config)
    dtype = states.histories.contexts.dtype
    spec = analysis_spec(
        config, "nuts", instance.n_features, instance.n_outcomes, max(config.state_steps), scenario.prior_mean, scenario.prior_var, dtype
    )
    prior, _ = starting_belief(spec.flat, spec.model, instance.n_features, spec.hyperparameters, dtype)
    log_pref = jnp.log(jnp.asarray(states.preference, dtype))
    return Inputs(scenario, states, prior, spec, latent_belief(spec, key, dtype), jnp.asarray(states.contexts, dtype), log_pref)
