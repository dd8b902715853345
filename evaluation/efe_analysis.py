"""How the approximation choice changes EFE, decisions and regret: the analysis behind ``aif-cmab analyze-efe``.

Any registered arm model with one parameter per arm (``model``; the softmax
arm by default) goes through the same steps, its latent in the unconstrained
space of its sites.

1. **States.** The AIF agent (online Laplace, the paper's; batch Laplace for
   a model without an online update) runs real trajectories of a scenario; at chosen steps the state is each arm's history
   so far, the contexts the sites show and the preference.
2. **Beliefs.** Every back-end computes its belief from the same histories:
   the online Laplace replays its updates; the batch back-ends condition on the
   whole history from the prior in one update (their definition; NUTS and SVI
   get the analysis options, longer than the runner's warm-started ones).
3. **Reference.** A long NUTS run per (state, arm) from the prior
   (``reference_chains`` chains, checked by ArviZ ``rhat`` and ``ess``); the
   reference EFE is Monte Carlo over its draws, with its standard error.
4. **EFE.** Every (back-end, approximation) pair evaluates every arm of every
   state: a Dataset with dims ``(state, arm, backend, approximation)``. The
   states themselves are stored too (``history_context``,
   ``history_observed``, ``history_mask``, ``context``), so any other
   back-end or approximation can be evaluated on them later.
5. **Metrics** against the reference: relative EFE error, Spearman rank
   agreement of the arms, agreement of the chosen arm (argmin G),
   ``KL(q_ref(a) || q(a))`` between the action distributions
   ``q(a) = softmax(-gamma G)``, and the final regret when the pair drives
   the agent (a short experiment per pair on the same draws).

In memory the analysis is one Dataset (:func:`analyze_efe`). On disk
(:func:`write_analysis`) it is an ArviZ DataTree in netCDF groups:
``posterior`` (the reference NUTS draws, dims ``chain, draw, state, arm`` and
the parameter's dims, thinned to ``keep_draws`` per chain), ``sample_stats``
(their divergences, acceptance, tree depth and step size), ``efe`` (G, risk,
ambiguity, q per pair, and the reference's), ``efe_error``, ``metrics`` and
``states``; :func:`open_analysis` reads it (and the older one-group files)
back into the Dataset.
"""

import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any, NamedTuple

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jax import Array
from scipy.stats import spearmanr
from tqdm.auto import tqdm

from bandits.efe import METHODS, all_arms_efe
from bandits.netcdf import check_format, format_stamp
from bandits.policies import ActiveInference
from evaluation.approximation_study.calibration import COEFFICIENT_MEASURES, belief_calibration
from evaluation.approximation_study.decomposition import reference_belief_grid, reference_terms
from evaluation.approximation_study.exploration import CURVES, PER_RUN, results_exploration
from inference.arms import param_belief, starting_belief
from inference.backends import backend_spec, build_backend, check_backend, default_backend, is_sequential, keeps_history
from inference.backends.nuts import run_nuts
from inference.belief import GaussianBelief
from inference.history import History
from inference.outcome_integrals import get_integrals, sample_count
from inference.validation import check_count
from models import code_outcome, code_preference, get_model, with_precision

#: Draws of a Gaussian belief of a model other than the softmax arm (as :func:`inference.arms.arm_beliefs`).
BELIEF_DRAWS = 512

#: Reference draws kept per chain in the analysis file (thinned evenly; r_hat and ESS use all of them).
KEEP_DRAWS = 100

#: The (back-end, approximation) pair the others' regret is compared with: NUTS draws, Monte Carlo EFE.
REFERENCE_PAIR = ("nuts", "mc")

#: Title of an analysis file (``attrs["title"]``).
TITLE = "aif-cmab EFE approximation analysis"

#: The groups of an analysis file and the variables of the in-memory Dataset each holds.
GROUPS = {
    "efe": (
        "G",
        "risk",
        "ambiguity",
        "q",
        "G_ref",
        "G_ref_se",
        "q_ref",
        "risk_ref",
        "ambiguity_ref",
        "G_refbelief",
        "risk_refbelief",
        "ambiguity_refbelief",
        "q_refbelief",
    ),
    "calibration": tuple(f"calib_{name}" for name in COEFFICIENT_MEASURES),
    "exploration": tuple(f"explore_{name}" for name in PER_RUN + CURVES),
    "gamma_grid": ("grid_regret", "best_gamma", "best_gamma_regret"),
    "efe_error": ("relative_error",),
    "metrics": (
        "choice_agreement",
        "rank_agreement",
        "action_kl",
        "final_regret",
        "regret_seconds",
        "reference_rhat",
        "reference_ess_bulk",
    ),
    "states": ("n_obs", "history_context", "history_observed", "history_mask", "context", "preference"),
}

#: In-memory name -> ``sample_stats`` name of the reference NUTS run's statistics.
SAMPLE_STATS = {
    "ref_diverging": "diverging",
    "ref_accept_prob": "acceptance_rate",
    "ref_tree_depth": "tree_depth",
    "ref_step_size": "step_size",
}

#: Options of the batch back-ends when they refit a state from the prior.
ANALYSIS_OPTIONS = {"nuts": {"num_warmup": 200, "num_samples": 200}, "vi": {"num_steps": 1000}}


@dataclass(frozen=True)
class AnalysisConfig:
    """Sizes of the analysis (JSON-safe).

    Attributes
    ----------
    scenario : scenario of the trajectories and of the regret runs.
    n_runs : trajectories; each gives one state per step of ``state_steps``.
    state_steps : steps at which the states are taken (decisions made so far).
    backends, approximations : the pairs compared.
    gamma : precision of ``q(a) = softmax(-gamma G)``.
    n_samples : draws of the ``mc`` approximation.
    reference_chains, reference_warmup, reference_draws : the reference NUTS.
    regret_runs, regret_steps : the experiment each pair drives (0 runs: skip).
    seed : PRNG seed.
    backend_options : back-end -> options for the refits (default :data:`ANALYSIS_OPTIONS`).
    runner_options : back-end -> options in the regret runs (the runner's defaults when empty).
    model : a registered arm model with one parameter per arm.
    model_options : further hyperparameters of its program.
    keep_draws : reference draws kept per chain in the file (evenly thinned; 0 keeps none).
        r_hat and ESS are computed from all of them first.
    gamma_grid : precisions at which every pair is tuned and evaluated at its best
        (:mod:`evaluation.approximation_study.gamma_grid`; empty: no grid).
    """

    scenario: str = "dynamic"
    n_runs: int = 2
    state_steps: tuple = (5, 20, 50)
    backends: tuple = ("laplace", "laplace-batch", "nuts", "vi", "smc")
    approximations: tuple = METHODS
    gamma: float = 30.0
    n_samples: int = 1024
    reference_chains: int = 2
    reference_warmup: int = 300
    reference_draws: int = 500
    regret_runs: int = 10
    regret_steps: int = 40
    seed: int = 0
    backend_options: dict = field(default_factory=lambda: dict(ANALYSIS_OPTIONS))
    runner_options: dict = field(default_factory=dict)
    model: str = "softmax_arm"
    model_options: dict = field(default_factory=dict)
    keep_draws: int = KEEP_DRAWS
    gamma_grid: tuple = ()

    def __post_init__(self):
        from evaluation.approximation_study.gamma_grid import check_gamma_grid

        check_count(self.keep_draws, "keep_draws", minimum=0)
        if not np.isfinite(float(self.gamma)) or float(self.gamma) <= 0:
            raise ValueError(f"gamma must be finite and > 0, got {self.gamma}")
        object.__setattr__(self, "gamma_grid", check_gamma_grid(self.gamma_grid))
        for name in self.backends:
            check_backend(name)
        model = get_model(self.model)
        if model.pooled:
            raise ValueError(f"the analysis refits each arm on its own history; the pooled model {model.name!r} has one joint belief")
        if "laplace" in self.backends and not model.gaussian_prior:
            raise ValueError(f"model {model.name!r} has no online update: leave 'laplace' out of the back-ends")
        for name in self.approximations:
            get_integrals(name)
        if not self.backends or not self.approximations:
            raise ValueError("need at least one back-end and one approximation")
        if int(self.n_runs) < 1 or not self.state_steps or min(self.state_steps) < 1:
            raise ValueError("need n_runs >= 1 and state steps >= 1 (a state after at least one decision)")
        if min(self.reference_chains, self.reference_warmup, self.reference_draws) < 1:
            raise ValueError("the reference NUTS needs positive chains, warmup and draws")
        if self.reference_chains < 2:
            raise ValueError("the reference needs >= 2 chains for r_hat")
        if self.regret_runs < 0 or self.regret_steps < 1:
            raise ValueError("regret_runs must be >= 0 and regret_steps >= 1")
        from evaluation.scenarios import get_scenario

        horizon = get_scenario(self.scenario).n_steps
        if max(self.state_steps) >= horizon:
            raise ValueError(
                f"state steps {', '.join(map(str, self.state_steps))} reach past the horizon of scenario {self.scenario!r} "
                f"({horizon} steps: a state is taken after 1 .. {horizon - 1} decisions)"
            )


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
    from evaluation.runner import ExperimentConfig, run_experiment

    n_steps = max(config.state_steps) + 1
    preferences, targets = scenario.schedule(instance, n_steps)
    model = get_model(config.model)
    exp = ExperimentConfig(
        n_runs=config.n_runs,
        n_steps=n_steps,
        mode=scenario.mode,
        seed=config.seed,
        prior_mean=scenario.prior_mean,
        prior_var=scenario.prior_var,
        backend=default_backend(model),
        model=model.name,
        model_options=config.model_options,
    )
    draws, results = run_experiment(instance, {"aif": ActiveInference(config.gamma)}, preferences, targets, exp, progress=False)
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


def _map_states(fn, histories: History, key):
    """``fn(key, history_of_one_arm)`` vmapped over (state, arm)."""
    n_states, n_arms = histories.count.shape
    keys = jax.random.split(key, n_states * n_arms).reshape(n_states, n_arms, -1)
    return jax.jit(jax.vmap(jax.vmap(fn)))(keys, histories)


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

        return _map_states(fn, histories, key)

    def fn(k, hist):
        k_init, k_update = jax.random.split(k)
        start = backend.init(k_init, prior)
        last = jnp.maximum(hist.count - 1, 0)
        previous = History(hist.contexts, hist.outcomes, hist.mask & (jnp.arange(cap) < last), last)
        new, _ = backend.update(k_update, start._replace(history=previous), hist.contexts[last], hist.outcomes[last])
        state = jax.tree.map(lambda a, b: jnp.where(hist.count > 0, a, b), new, start)
        return to_belief(backend.belief(state))

    return _map_states(fn, histories, key)


class ReferenceRun(NamedTuple):
    """The reference NUTS run per (state, arm): draws ``(S, K, chains, draws, D)`` and per-draw statistics."""

    draws: np.ndarray
    diverging: np.ndarray  # (S, K, chains, draws) bool
    accept_prob: np.ndarray  # (S, K, chains, draws)
    num_steps: np.ndarray  # (S, K, chains, draws) leapfrog steps
    step_size: np.ndarray  # (S, K, chains) adapted


def reference_draws(
    histories: History, prior: GaussianBelief, key, config: AnalysisConfig, prior_mean=0.5, prior_var=5.0, n_outcomes: int | None = None
) -> ReferenceRun:
    """Long NUTS runs per (state, arm) of the (unconstrained) latent, with the sampler's statistics."""
    n_features = histories.contexts.shape[-1]
    if get_model(config.model).gaussian_prior:
        n_outcomes = prior.mean.shape[-1] // (n_features + 1)
    flat = analysis_spec(config, "nuts", n_features, n_outcomes, histories.contexts.shape[-2], prior_mean, prior_var, prior.mean.dtype).flat

    def chain(k, hist):
        k_init, k_run = jax.random.split(k)
        start = prior.mean + jnp.sqrt(jnp.diag(prior.cov)) * jax.random.normal(k_init, prior.mean.shape, prior.mean.dtype)
        draws, diverging, accept, steps, step_size, _ = run_nuts(
            lambda theta, *fields: flat.potential(theta, History(*fields)),
            k_run,
            tuple(hist),
            start,
            jnp.asarray(0.1, prior.mean.dtype),
            jnp.diag(prior.cov),
            num_warmup=config.reference_warmup,
            num_samples=config.reference_draws,
            max_tree_depth=6,
        )
        return draws, diverging, accept, steps, step_size

    def fn(k, hist):
        return jax.vmap(chain, in_axes=(0, None))(jax.random.split(k, config.reference_chains), hist)

    return ReferenceRun(*(np.asarray(a) for a in _map_states(fn, histories, key)))


def action_kl(g_ref: np.ndarray, g: np.ndarray, gamma: float) -> np.ndarray:
    """``KL(softmax(-gamma G_ref) || softmax(-gamma G))`` over the last axis (arms)."""
    lp = jax.nn.log_softmax(-gamma * jnp.asarray(g_ref), axis=-1)
    lq = jax.nn.log_softmax(-gamma * jnp.asarray(g), axis=-1)
    return np.asarray(jnp.sum(jnp.exp(lp) * (lp - lq), axis=-1))


class Reference(NamedTuple):
    """The reference stage: long NUTS runs per (state, arm), their convergence and the EFE they give."""

    run: ReferenceRun
    rhat: np.ndarray  # (S, K) worst coordinate
    ess: np.ndarray  # (S, K) least bulk ESS
    G: np.ndarray  # (S, K) Monte Carlo EFE over the reference draws
    G_se: np.ndarray
    q: np.ndarray  # (S, K, F)
    risk: np.ndarray  # (S, K)
    ambiguity: np.ndarray  # (S, K)
    on_reference: dict  # every approximation's rule on the reference draws (reference_belief_grid): (S, K, A)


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


def reference_stage(inputs: Inputs, instance, config: AnalysisConfig, key) -> Reference:
    """Stage 2, reference: long NUTS runs per (state, arm), ArviZ's r_hat and bulk ESS, the reference EFE and its terms,
    and every approximation's rule applied to the reference draws (the integral part of the study's split)."""
    scenario = inputs.scenario
    run = reference_draws(inputs.states.histories, inputs.prior, key, config, scenario.prior_mean, scenario.prior_var, instance.n_outcomes)
    posterior = xr.Dataset({"latent": (("chain", "draw", "state", "arm", "latent_dim"), np.moveaxis(run.draws, (2, 3), (0, 1)))})
    rhat = az.rhat(posterior)["latent"].max("latent_dim").values
    ess = az.ess(posterior, method="bulk")["latent"].min("latent_dim").values
    draws = jnp.asarray(run.draws)
    terms = reference_terms(draws, inputs.contexts, inputs.log_pref, inputs.to_belief)
    on_reference = reference_belief_grid(
        draws, inputs.contexts, inputs.log_pref, config.approximations, config.n_samples, jax.random.fold_in(key, 1), inputs.to_belief
    )
    return Reference(run, rhat, ess, terms["G"], terms["G_se"], terms["q"], terms["risk"], terms["ambiguity"], on_reference)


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


def agreement_metrics(G: np.ndarray, G_ref: np.ndarray, gamma: float) -> dict:
    """Stage 5, metrics: relative EFE error, choice and rank agreement and the action KL against the reference.

    ``G`` is (S, K, backend, approximation), ``G_ref`` (S, K). Returns the four
    arrays: ``relative_error`` (S, K, b, a) and the others (S, b, a).
    """
    n_states, _, n_b, n_a = G.shape
    rel = (G - G_ref[..., None, None]) / np.abs(G_ref)[..., None, None]
    agree = np.argmin(G, axis=1) == np.argmin(G_ref, axis=1)[:, None, None]
    rank = np.full((n_states, n_b, n_a), np.nan)
    for s in range(n_states):
        for i in range(n_b):
            for j in range(n_a):
                rank[s, i, j] = spearmanr(G[s, :, i, j], G_ref[s]).statistic
    kl = action_kl(np.moveaxis(G_ref[..., None, None] * np.ones(G.shape), 1, -1), np.moveaxis(G, 1, -1), gamma)
    return {"relative_error": rel, "choice_agreement": agree.astype(float), "rank_agreement": rank, "action_kl": kl}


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
    (b, a, gamma, run), ``best_gamma`` (b, a), ``best_gamma_regret`` (b, a, run).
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
        stored = key = None
        if checkpoint is not None:
            key = regret_key(replace(config, gamma=gamma, seed=seed), instance, precision, backend, approx)
            stored = checkpoint.load_regret(backend, approx, key, config.regret_runs, fields=RECORD_FIELDS, tag=tag)
        if stored is None:
            if bar is not None:
                bar.set_postfix_str(f"regret {backend}/{approx}" + ("" if main else f" gamma {gamma:g}"))
            stored = pair_record(scenario, instance, config, backend, approx, gamma, seed)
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


@with_precision
def analyze_efe(
    instance, config: AnalysisConfig = AnalysisConfig(), *, progress: bool = True, precision: str = "float64", checkpoint=None
) -> xr.Dataset:
    """Run the whole analysis (see module docstring) and return its Dataset, computed at ``precision`` (:func:`models.computing_in`).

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


#: Variables of the regret stage (:func:`regret_stage`) and their dims.
REGRET_DIMS = {
    "final_regret": ("backend", "approximation", "regret_run"),
    "regret_seconds": ("backend", "approximation"),
    **{f"explore_{m}": ("backend", "approximation", "regret_run") for m in PER_RUN},
    **{f"explore_{m}": ("backend", "approximation", "regret_step") for m in CURVES},
    "grid_regret": ("backend", "approximation", "gamma", "regret_run"),
    "best_gamma": ("backend", "approximation"),
    "best_gamma_regret": ("backend", "approximation", "regret_run"),
}


def with_regret(ds: xr.Dataset, regret: dict, config: AnalysisConfig | None = None) -> xr.Dataset:
    """``ds`` with the regret stage's variables (:data:`REGRET_DIMS`; :func:`regret_stage`'s dict).

    The old variables are dropped first, so a grid-only Dataset or a file with
    another regret stage takes the new one whole. ``config`` gives the grid's
    ``gamma`` coordinate.
    """
    ds = ds.drop_vars([v for v in (*REGRET_DIMS, "regret_run", "regret_step", "gamma") if v in ds.variables])
    ds.attrs = {k: v for k, v in ds.attrs.items() if k != "checkpoint_key"}  # a new dict: the caller's stays as it was
    ds = ds.assign({name: (REGRET_DIMS[name], value) for name, value in regret.items()})
    coords = {"regret_run": np.arange(regret["final_regret"].shape[-1])}
    if "explore_best_rate" in regret:
        coords["regret_step"] = np.arange(regret["explore_best_rate"].shape[-1])
    if "grid_regret" in regret:
        coords["gamma"] = list(config.gamma_grid)
    return ds.assign_coords(coords)


def analysis_dataset(
    inputs: Inputs, reference: Reference, out: dict, metrics: dict, regret, instance, config: AnalysisConfig, timings: dict
):
    """The analysis Dataset (analysis format, :data:`bandits.netcdf.FORMAT_VERSIONS`) from the stages' outputs.

    ``regret`` is :func:`regret_stage`'s dict, or None for the grid alone (the regret variables NaN, run 0 and no steps).
    """
    from evaluation.results import package_versions

    states, model, n_out = inputs.states, inputs.spec.model, inputs.spec.n_outcomes
    run, ref = reference.run, reference.run.draws
    n_states = states.contexts.shape[0]
    outcome_names = ["miss", "hit"] if model.binary else list(instance.label_names)
    dims4 = ("state", "arm", "backend", "approximation")
    keep = np.unique(np.linspace(0, ref.shape[3] - 1, min(config.keep_draws, ref.shape[3])).round().astype(int))
    kept = {}
    if keep.size:
        draws = np.moveaxis(ref[:, :, :, keep], (2, 3), (0, 1))  # (chain, draw, state, arm, D)
        if model.softmax_layout and not model.binary and draws.shape[-1] == (instance.n_features + 1) * n_out:
            name, dims = "theta", ("coef", "outcome")
            draws = draws.reshape(draws.shape[:-1] + (instance.n_features + 1, n_out))
        else:
            name, dims = "latent", ("latent_dim",)
        kept[f"ref_{name}"] = (("chain", "draw", "state", "arm") + dims, draws)
        stat_dims = ("chain", "draw", "state", "arm")
        kept["ref_diverging"] = (stat_dims, np.moveaxis(run.diverging[:, :, :, keep], (2, 3), (0, 1)).astype(np.int8))
        kept["ref_accept_prob"] = (stat_dims, np.moveaxis(run.accept_prob[:, :, :, keep], (2, 3), (0, 1)))
        depth = np.ceil(np.log2(np.asarray(run.num_steps[:, :, :, keep], float) + 1.0)).astype(np.int16)
        kept["ref_tree_depth"] = (stat_dims, np.moveaxis(depth, (2, 3), (0, 1)))
        step = np.broadcast_to(run.step_size[:, :, :, None], run.accept_prob[:, :, :, keep].shape)
        kept["ref_step_size"] = (stat_dims, np.moveaxis(step, (2, 3), (0, 1)))
    ds = xr.Dataset(
        {
            "G": (dims4, out["G"]),
            "risk": (dims4, out["risk"]),
            "ambiguity": (dims4, out["ambiguity"]),
            "q": (dims4 + ("outcome",), out["q"]),
            "relative_error": (dims4, metrics["relative_error"]),
            "G_ref": (("state", "arm"), reference.G),
            "G_ref_se": (("state", "arm"), reference.G_se),
            "q_ref": (("state", "arm", "outcome"), reference.q),
            "reference_rhat": (("state", "arm"), reference.rhat),
            "reference_ess_bulk": (("state", "arm"), reference.ess),
            "n_obs": (("state", "arm"), np.asarray(states.histories.count)),
            "history_context": (("state", "arm", "row", "feature"), np.asarray(states.histories.contexts)),
            "history_observed": (("state", "arm", "row"), np.asarray(states.histories.outcomes)),
            "history_mask": (("state", "arm", "row"), np.asarray(states.histories.mask).astype(np.int8)),
            "context": (("state", "arm", "feature"), np.asarray(states.contexts)),
            "preference": (("state", "outcome"), states.preference),
            "choice_agreement": (("state", "backend", "approximation"), metrics["choice_agreement"]),
            "rank_agreement": (("state", "backend", "approximation"), metrics["rank_agreement"]),
            "action_kl": (("state", "backend", "approximation"), metrics["action_kl"]),
            "risk_ref": (("state", "arm"), reference.risk),
            "ambiguity_ref": (("state", "arm"), reference.ambiguity),
            **{f"{v}_refbelief": (("state", "arm", "approximation"), reference.on_reference[v]) for v in ("G", "risk", "ambiguity")},
            "q_refbelief": (("state", "arm", "approximation", "outcome"), reference.on_reference["q"]),
            **{f"calib_{m}": (("state", "arm", "backend"), out[f"calib_{m}"]) for m in COEFFICIENT_MEASURES if f"calib_{m}" in out},
            **kept,
        },
        coords={
            "state": np.arange(n_states),
            "run": ("state", states.run),
            "step": ("state", states.step),
            "arm": list(instance.site_names),
            "backend": list(config.backends),
            "approximation": list(config.approximations),
            "outcome": outcome_names,
            **(
                {
                    "chain": np.arange(ref.shape[2]),
                    "draw": np.arange(keep.size),
                    "kept_draw": ("draw", keep),
                    "coef": [f"pc{i + 1}" for i in range(instance.n_features)] + ["bias"],
                }
                if keep.size
                else {}
            ),
        },
    )
    if "ref_latent" in ds:
        ds = ds.drop_vars("coef")
    if regret is None:
        pairs = (len(config.backends), len(config.approximations))
        regret = {"final_regret": np.full(pairs + (1,), np.nan), "regret_seconds": np.full(pairs, np.nan)}
    ds = with_regret(ds, regret, config)
    ds["history_observed"].attrs["long_name"] = "labels seen at the arm before the state (rows with history_mask 1)"
    ds["relative_error"].attrs["long_name"] = "(G - G_ref) / |G_ref|, G_ref: MC over long NUTS draws"
    ds["action_kl"].attrs["long_name"] = "KL(softmax(-gamma G_ref) || softmax(-gamma G)) over arms"
    ds["G_refbelief"].attrs["long_name"] = (
        "each approximation's rule applied to the reference draws (G_refbelief - G_ref: the integral error)"
    )
    ds.attrs.update(
        {
            "title": TITLE,
            **format_stamp("analysis"),
            "config": json.dumps(asdict(config)),
            "timings": json.dumps(timings),
            "versions": json.dumps(package_versions()),
            "instance_provenance": json.dumps(instance.provenance),
        }
    )
    return ds


def paired_regret_difference(ds: xr.Dataset, reference: tuple = REFERENCE_PAIR) -> xr.Dataset:
    r"""Final regret of every pair minus the reference pair's, run by run, with its standard error.

    Every pair's experiment sees the same draws (run ``r`` of one pair faces
    the contexts and outcomes of run ``r`` of any other), so the difference is
    paired: :math:`d_r = R_r(b, a) - R_r(b_0, a_0)`, its mean
    :math:`\bar d` and standard error :math:`s_d / \sqrt{n}` with
    :math:`s_d` the sample standard deviation (ddof 1) of the :math:`n` runs.
    The shared draws cancel from :math:`s_d` only as far as the two pairs'
    regrets stay correlated: once their decisions part, the runs face the
    same draws at different sites. At 100 runs x 150 steps on the default
    instance :math:`s_d / \sqrt{n}` came out about as large as either
    regret's own standard error (0.56-1.1 against 0.55-1.05).

    Returns a Dataset with ``regret_difference`` and ``regret_difference_se``
    over (backend, approximation), NaN where the reference pair was not run.
    """
    regret = ds["final_regret"]
    b0, a0 = reference
    if b0 not in ds["backend"].values or a0 not in ds["approximation"].values:
        nan = xr.full_like(regret.isel(regret_run=0), np.nan).drop_vars("regret_run", errors="ignore")
        return xr.Dataset({"regret_difference": nan, "regret_difference_se": nan})
    d = regret - regret.sel(backend=b0, approximation=a0)
    n = d.count("regret_run")
    return xr.Dataset(
        {
            "regret_difference": d.mean("regret_run"),
            "regret_difference_se": d.std("regret_run", ddof=1) / np.sqrt(n.where(n > 1)),
        }
    )


def summary_table(ds: xr.Dataset) -> xr.Dataset:
    """Per (backend, approximation): mean absolute relative EFE error, rank and choice agreement, mean action KL, regret.

    The regret is given as its mean with standard error, and as the paired
    difference against :data:`REFERENCE_PAIR` (:func:`paired_regret_difference`).
    """
    regret = ds["final_regret"]
    n = regret.count("regret_run")
    return xr.Dataset(
        {
            "abs_relative_error": np.abs(ds["relative_error"]).mean(("state", "arm")),
            "rank_agreement": ds["rank_agreement"].mean("state"),
            "choice_agreement": ds["choice_agreement"].mean("state"),
            "action_kl": ds["action_kl"].mean("state"),
            "final_regret": regret.mean("regret_run"),
            "final_regret_se": regret.std("regret_run", ddof=1) / np.sqrt(n.where(n > 1)),
            **paired_regret_difference(ds).data_vars,
            "regret_seconds": ds["regret_seconds"],
        }
    )


def summary_markdown(ds: xr.Dataset) -> str:
    """The summary table as Markdown, with the reference's convergence and the sizes."""
    from evaluation.report import markdown_table

    table = summary_table(ds)
    rows = []
    for b in ds["backend"].values:
        for a in ds["approximation"].values:
            r = table.sel(backend=b, approximation=a)
            rows.append(
                [b, a]
                + [f"{float(r[v]):.3f}" for v in ("abs_relative_error", "rank_agreement", "choice_agreement", "action_kl")]
                + [
                    f"{float(r['final_regret']):.2f} ± {float(r['final_regret_se']):.2f}",
                    f"{float(r['regret_difference']):+.2f} ± {float(r['regret_difference_se']):.2f}",
                    f"{float(r['regret_seconds']):.1f}",
                ]
            )
    config = json.loads(ds.attrs["config"])
    b0, a0 = REFERENCE_PAIR
    has_ref = b0 in ds["backend"].values and a0 in ds["approximation"].values
    return "\n".join(
        [
            f"# EFE approximation analysis: {ds.sizes['state']} states x {ds.sizes['arm']} arms, scenario {config['scenario']}, "
            f"model {config.get('model', 'softmax_arm')}",
            "",
            f"Reference: Monte Carlo over {config['reference_chains']} x {config['reference_draws']} NUTS draws per (state, arm); "
            f"max r_hat {float(ds['reference_rhat'].max()):.3f}, min bulk ESS {float(ds['reference_ess_bulk'].min()):.0f}, "
            f"median standard error of G_ref {float(ds['G_ref_se'].median()):.4f}.",
            f"Regret: final cumulative (pseudo-)regret of the AIF agent, {config['regret_runs']} runs x {config['regret_steps']} "
            "steps per pair, the same draws for every pair; mean ± standard error over runs. "
            + (
                f"Δ regret: the paired difference against {b0} + {a0}, run by run, mean ± its standard error "
                "(negative: less regret than the reference pair)."
                if has_ref
                else f"Δ regret: not computed, the reference pair {b0} + {a0} was not run."
            ),
            "",
            markdown_table(
                rows,
                [
                    "back-end",
                    "approximation",
                    "mean abs rel. EFE error",
                    "rank agreement",
                    "choice agreement",
                    "KL q(a)",
                    "final regret",
                    f"Δ regret vs {b0}+{a0}",
                    "regret run s",
                ],
            ),
            "",
        ]
    )


def analysis_tree(ds: xr.Dataset) -> xr.DataTree:
    """The analysis Dataset as an ArviZ DataTree: the groups of :data:`GROUPS`, ``posterior`` and ``sample_stats``.

    The root holds the attributes (config, timings, versions, provenance).
    ``posterior`` holds the kept reference draws as ``theta`` (softmax arm:
    dims ``chain, draw, state, arm, coef, outcome``) or ``latent`` (another
    model's unconstrained latent), absent when none were kept.
    """
    children = {group: xr.DataTree(ds[[v for v in names if v in ds]]) for group, names in GROUPS.items()}
    draws = [v for v in ("ref_theta", "ref_latent") if v in ds]
    if draws:
        posterior = ds[draws].rename({v: v.removeprefix("ref_") for v in draws})
        posterior.attrs["description"] = "reference NUTS draws per (state, arm), thinned evenly (kept_draw: each draw's index in its chain)"
        children["posterior"] = xr.DataTree(posterior)
        stats = ds[[v for v in SAMPLE_STATS if v in ds]].rename({k: v for k, v in SAMPLE_STATS.items() if k in ds})
        children["sample_stats"] = xr.DataTree(stats)
    root = xr.Dataset(attrs=ds.attrs)
    return xr.DataTree(root, children=children)


def write_analysis(ds: xr.Dataset, path):
    """Write the analysis atomically as netCDF groups (:func:`analysis_tree`); returns the path."""
    from bandits.netcdf import write_netcdf

    return write_netcdf(analysis_tree(ds), path)


def open_analysis(path) -> xr.Dataset:
    """Read an analysis file (grouped, or an older one-group file) back into the in-memory Dataset.

    Raises
    ------
    ValueError
        For a missing file, or a file that is not an analysis (an experiment's
        results are named as such).
    """
    from pathlib import Path

    path = Path(path)
    if not path.exists():
        raise ValueError(f"no such analysis file: {path}")
    try:
        tree = xr.open_datatree(path, engine="netcdf4").load()
    except (OSError, ValueError, RuntimeError, KeyError) as err:
        raise ValueError(
            f"{path} is not a readable analysis file ({str(err).splitlines()[0] if str(err) else type(err).__name__})"
        ) from None
    attrs = dict(tree.attrs)
    if attrs.get("title") != TITLE:
        if "cumulative_regret" in tree.to_dataset():
            raise ValueError(
                f"{path} is an experiment results file (aif-cmab run), not an EFE analysis; open it with evaluation.open_results"
            )
        raise ValueError(f"{path} is not an aif-cmab EFE analysis file (no attribute title = {TITLE!r})")
    check_format(attrs, "analysis", path)
    if not tree.children:  # an older file: every variable in the root group
        return tree.to_dataset()
    parts = [tree[g].to_dataset() for g in GROUPS if g in tree.children]
    if "posterior" in tree.children:
        post = tree["posterior"].to_dataset()
        parts.append(post.rename({v: f"ref_{v}" for v in post.data_vars}))
        stats = tree["sample_stats"].to_dataset()
        parts.append(stats.rename({v: k for k, v in SAMPLE_STATS.items() if v in stats}))
    ds = xr.merge(parts, combine_attrs="drop_conflicts", compat="override", join="outer")
    for part in parts:  # merge drops per-variable attributes that differ: keep each variable's own
        for name in part.data_vars:
            ds[name].attrs = part[name].attrs
    ds.attrs = attrs
    return ds


def require_groups(path, groups) -> xr.DataTree:
    """Open an analysis file as a DataTree and check it has ``groups``; a missing one is a clear error."""
    tree = xr.open_datatree(path, engine="netcdf4")
    missing = [g for g in groups if g not in tree.children]
    if missing:
        raise ValueError(
            f"{path} has no group {', '.join(missing)}: it was written by an older aif-cmab "
            "(one group) or with keep_draws = 0; run aif-cmab analyze-efe again"
        )
    return tree
