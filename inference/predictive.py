"""The predictive interface: what a belief says about the outcome at a context.

Everything here works in logit space: for a Gaussian belief the logits at
context ``x`` are ``z ~ N(m, S)`` (:mod:`inference.logit_space`), so posterior
draws of the outcome probabilities are ``softmax(z)`` with ``z`` drawn in F
dimensions, never theta in D.

Functions take one arm's belief (mean (D,), cov (D, D)) and context (C,);
``jax.vmap`` them over arms.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from inference.belief import GaussianBelief
from inference.laplace_mode import OutcomeLaplace, solve_all_outcomes
from inference.logit_space import LogitGaussian, project


def logit_gaussian(belief: GaussianBelief, context: Array) -> LogitGaussian:
    """The Gaussian of the logits at ``context`` (drops the cross-covariance)."""
    return project(belief, context)[0]


def sample_logits(key: Array, belief: GaussianBelief, context: Array, n_samples: int) -> Array:
    """``n_samples`` draws of ``z = x~ @ Theta`` under the belief: ``(n_samples, F)``."""
    logit = logit_gaussian(belief, context)
    eps = jax.random.normal(key, (n_samples, logit.mean.shape[0]), dtype=logit.mean.dtype)
    return logit.mean + eps @ logit.chol.T


def sample_outcome_probs(key: Array, belief: GaussianBelief, context: Array, n_samples: int) -> Array:
    """Posterior draws of ``p(o | theta, x)``: ``(n_samples, F)``, rows sum to one."""
    return jax.nn.softmax(sample_logits(key, belief, context, n_samples), axis=-1)


def laplace_outcomes(belief: GaussianBelief, context: Array) -> OutcomeLaplace:
    """The Laplace approximation for every hypothetical outcome (leading axis F)."""
    return solve_all_outcomes(logit_gaussian(belief, context))


class LaplacePredictive(NamedTuple):
    """Laplace predictive ``q(o)`` and its diagnostics.

    Attributes
    ----------
    q : (F,) renormalised Laplace evidence.
    raw_mass : () ``sum_o exp(log q_raw(o))``; 1 for an exact evidence.
    kl : (F,) information gain of each outcome.
    """

    q: Array
    raw_mass: Array
    kl: Array


def laplace_predictive(belief: GaussianBelief, context: Array) -> LaplacePredictive:
    """Predictive ``q(o)`` from the Laplace evidence of each outcome, renormalised over o."""
    sol = laplace_outcomes(belief, context)
    log_mass = jax.nn.logsumexp(sol.log_evidence)
    return LaplacePredictive(jnp.exp(sol.log_evidence - log_mass), jnp.exp(log_mass), sol.kl)
