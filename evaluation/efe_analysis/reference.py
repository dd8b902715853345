"""Stage 2, reference: long NUTS runs per (state, arm), their convergence, the reference EFE and its terms."""

import warnings
from typing import NamedTuple

import arviz as az
import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr

from evaluation.approximation_study.decomposition import reference_belief_grid, reference_terms
from evaluation.efe_analysis.config import AnalysisConfig
from evaluation.efe_analysis.trajectories import Inputs, analysis_spec, map_states
from inference.backends.nuts import run_nuts
from inference.belief import GaussianBelief
from inference.history import History
from models import get_model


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

    return ReferenceRun(*(np.asarray(a) for a in map_states(chain, histories, key, repeats=config.reference_chains)))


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


#: The largest r_hat of the reference that passes without a warning (Vehtari et al. 2021 recommend 1.01 for a final
#: result; the analysis' default run of 2 x 500 draws reaches about 1.01-1.03, so the warning is for a failed chain).
RHAT_WARNING = 1.05


def convergence_warning(rhat: np.ndarray) -> str | None:
    """The warning a reference's worst-coordinate r_hat per (state, arm) calls for, or None.

    A non-finite r_hat is a chain that never moved (zero variance within it: every proposal rejected, or too
    few warmup steps to adapt the step size); ``np.max`` would hide it, so it is counted apart.
    """
    finite = np.isfinite(rhat)
    high = finite & (rhat > RHAT_WARNING)
    parts = []
    if not finite.all():
        parts.append(f"{int((~finite).sum())} of {rhat.size} (state, arm) pairs have a chain that never moved (r_hat not finite)")
    if high.any():
        parts.append(f"{int(high.sum())} have r_hat above {RHAT_WARNING} (largest {float(rhat[finite].max()):.3f})")
    return "the reference NUTS may not have converged: " + "; ".join(parts) + "; give it more warmup and draws" if parts else None


def reference_stage(inputs: Inputs, instance, config: AnalysisConfig, key) -> Reference:
    """Stage 2, reference: long NUTS runs per (state, arm), ArviZ's r_hat and bulk ESS, the reference EFE and its terms,
    and every approximation's rule applied to the reference draws (the integral part of the study's split)."""
    scenario = inputs.scenario
    run = reference_draws(inputs.states.histories, inputs.prior, key, config, scenario.prior_mean, scenario.prior_var, instance.n_outcomes)
    posterior = xr.Dataset({"latent": (("chain", "draw", "state", "arm", "latent_dim"), np.moveaxis(run.draws, (2, 3), (0, 1)))})
    rhat = az.rhat(posterior)["latent"].max("latent_dim", skipna=False).values
    message = convergence_warning(rhat)
    if message is not None:
        warnings.warn(message, RuntimeWarning, stacklevel=2)
    ess = az.ess(posterior, method="bulk")["latent"].min("latent_dim").values
    draws = jnp.asarray(run.draws)
    terms = reference_terms(draws, inputs.contexts, inputs.log_pref, inputs.to_belief)
    on_reference = reference_belief_grid(
        draws, inputs.contexts, inputs.log_pref, config.approximations, config.n_samples, jax.random.fold_in(key, 1), inputs.to_belief
    )
    return Reference(run, rhat, ess, terms["G"], terms["G_se"], terms["q"], terms["risk"], terms["ambiguity"], on_reference)
