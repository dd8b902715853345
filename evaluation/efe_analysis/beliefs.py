"""Stages 3 and 4: every back-end's belief on the states, and the EFE grid under every approximation."""

import time

import jax
import jax.numpy as jnp
import numpy as np

from bandits.efe import all_arms_efe
from evaluation.approximation_study.calibration import COEFFICIENT_MEASURES, belief_calibration
from evaluation.efe_analysis.config import AnalysisConfig
from evaluation.efe_analysis.trajectories import Inputs, analysis_spec, latent_belief, map_states
from inference.backends import build_backend, is_sequential, keeps_history
from inference.backends.base import with_history
from inference.belief import GaussianBelief
from inference.history import History
from inference.outcome_integrals import get_integrals, sample_count
from models import get_model


def fit_beliefs(
    name: str,
    histories: History,
    prior: GaussianBelief,
    key,
    options: dict | None = None,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    config: AnalysisConfig | None = None,
    n_outcomes: int | None = None,
):
    """Belief of back-end ``name`` on every (state, arm) history (stacked over state, arm).

    ``prior`` starts the online Laplace and the batch back-ends;
    ``prior_mean, prior_var`` are the NumPyro program's. With a ``config``
    whose model is not the softmax arm, ``n_outcomes`` is the number of labels, and the beliefs are over each arm's parameter
    (:func:`inference.arms.param_belief`). An online back-end chains its update over the rows; a back-end that
    keeps a history conditions on all rows but the last, then updates with the last (its warm start); a sequential
    one that keeps a history (SMC) replays its updates like the online back-end.
    """
    cap, n_features = histories.contexts.shape[-2:]
    config = config or AnalysisConfig(backends=(name,))
    if get_model(config.model).gaussian_prior:
        n_outcomes = prior.mean.shape[-1] // (n_features + 1)
    dtype = prior.mean.dtype
    spec = analysis_spec(config, name, n_features, n_outcomes, cap, prior_mean, prior_var, dtype)
    backend = build_backend(name, spec, **(options or {}))
    key_eps, key = jax.random.split(key)
    to_belief = latent_belief(spec, key_eps, dtype) if keeps_history(name) else (lambda belief: belief)
    if is_sequential(name):

        def fn(k, hist):
            k_init, k_rows = jax.random.split(k)

            def step(state, row):
                k_row, x, o, m = row
                new, _ = backend.update(k_row, state, x, o)
                return jax.tree.map(lambda a, b: jnp.where(m, a, b), new, state), None

            rows = (jax.random.split(k_rows, cap), hist.contexts, hist.outcomes, hist.mask)
            state, _ = jax.lax.scan(step, backend.init(k_init, prior), rows)
            return to_belief(backend.belief(state))

        return map_states(fn, histories, key)

    def fn(k, hist):
        k_init, k_update = jax.random.split(k)
        start = backend.init(k_init, prior)
        last = jnp.maximum(hist.count - 1, 0)
        previous = History(hist.contexts, hist.outcomes, hist.mask & (jnp.arange(cap) < last), last)
        new, _ = backend.update(k_update, with_history(start, previous), hist.contexts[last], hist.outcomes[last])
        state = jax.tree.map(lambda a, b: jnp.where(hist.count > 0, a, b), new, start)
        return to_belief(backend.belief(state))

    return map_states(fn, histories, key)


def efe_grid(inputs: Inputs, instance, config: AnalysisConfig, key_fit, key_efe, bar=None, timings=None, reference=None) -> dict:
    """Stages 3 and 4, beliefs and EFE grid: each back-end's belief on every state, and the EFE under each approximation.

    Returns ``{"G", "risk", "ambiguity": (S, K, backend, approximation), "q": (..., F)}``, and with a
    ``reference`` whose model's belief lives in the reference's coordinates (a Gaussian prior) each
    back-end's calibration (:func:`~evaluation.approximation_study.calibration.belief_calibration`) as
    ``calib_<measure>`` (S, K, backend); NaN otherwise.
    """
    n_states, n_arms = inputs.states.contexts.shape[:2]
    shape = (n_states, n_arms, len(config.backends), len(config.approximations))
    out = {k: np.full(shape, np.nan) for k in ("G", "risk", "ambiguity")}
    out["q"] = np.full(shape + (inputs.spec.n_outcomes,), np.nan)
    calibrate = reference is not None and inputs.spec.model.gaussian_prior
    for measure in COEFFICIENT_MEASURES:
        out[f"calib_{measure}"] = np.full(shape[:3], np.nan)
    for i, name in enumerate(config.backends):
        if bar is not None:
            bar.set_postfix_str(f"beliefs {name}")
        t0 = time.perf_counter()
        beliefs = fit_beliefs(
            name,
            inputs.states.histories,
            inputs.prior,
            jax.random.fold_in(key_fit, i),
            config.backend_options.get(name, {}) if keeps_history(name) else None,
            prior_mean=inputs.scenario.prior_mean,
            prior_var=inputs.scenario.prior_var,
            config=config,
            n_outcomes=instance.n_outcomes,
        )
        for j, approx in enumerate(config.approximations):
            integrals = get_integrals(approx, **sample_count(approx, config.n_samples))
            fn = jax.jit(jax.vmap(lambda k, b, x, lp: all_arms_efe(integrals, k, b, x, lp)))
            keys = jax.random.split(jax.random.fold_in(key_efe, j), n_states)
            efe = fn(keys, beliefs, inputs.contexts, inputs.log_pref)
            for var in ("G", "risk", "ambiguity", "q"):
                out[var][:, :, i, j] = np.asarray(getattr(efe, var))
        if calibrate:
            for measure, value in belief_calibration(beliefs, jnp.asarray(reference.run.draws), inputs.contexts).items():
                out[f"calib_{measure}"][:, :, i] = value
        if timings is not None:
            timings[f"beliefs_{name}"] = time.perf_counter() - t0
        if bar is not None:
            bar.update(1)
    return out
