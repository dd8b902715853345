"""The predictive interface: what a belief says about the outcome at a context.

Everything here works in logit space: for a Gaussian belief the logits at
context ``x`` are ``z ~ N(m, S)`` (:mod:`inference.logit_space`), so posterior
draws of the outcome probabilities are ``softmax(z)`` with ``z`` drawn in F
dimensions, never theta in D.

Functions take one arm's belief and context (C,); ``jax.vmap`` them over
arms. A belief is a :class:`~inference.belief.GaussianBelief` (mean (D,), cov
(D, D)) or a :class:`~inference.belief.SampleBelief` (draws (S, D)); for the
latter the logits are the draws' logits, and a Gaussian view of them is their
moment match. A :class:`~inference.belief.LatentBelief` (draws of any model's
arm parameter) goes the same way, its logits given by the model's ``logits``.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from inference.belief import GaussianBelief, LatentBelief, is_draws
from inference.laplace_mode import OutcomeLaplace, solve_all_outcomes
from inference.logit_space import LogitGaussian, logit_draws, moment_match, project
from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments
from inference.outcome_integrals.laplace import laplace_evidence


def draws_logits(belief, context: Array) -> Array:
    """Logits ``(S, F)`` of every draw of a draws belief at ``context``."""
    if isinstance(belief, LatentBelief):
        return jax.vmap(belief.logits, (0, None))(belief.draws, context)
    return logit_draws(belief, context)


def logit_gaussian(belief, context: Array) -> LogitGaussian:
    """The Gaussian of the logits at ``context``: exact for a Gaussian belief, moment-matched for draws."""
    if is_draws(belief):
        return moment_match(draws_logits(belief, context))
    return project(belief, context)[0]


def sample_logits(key: Array, belief, context: Array, n_samples: int) -> Array:
    """``n_samples`` draws of ``z = x~ @ Theta`` under the belief: ``(n_samples, F)``.

    For a sample belief the draws are picked uniformly (with replacement) from
    its posterior draws.
    """
    if is_draws(belief):
        index = jax.random.randint(key, (n_samples,), 0, belief.draws.shape[-2])
        return draws_logits(jax.tree.map(lambda d: d[index], belief), context)
    logit = logit_gaussian(belief, context)
    eps = jax.random.normal(key, (n_samples, logit.mean.shape[0]), dtype=logit.mean.dtype)
    return logit.mean + eps @ logit.chol.T


def outcome_moments(integrals: OutcomeIntegrals, key: Array, belief, context: Array) -> OutcomeMoments:
    """``q(o)`` and the ambiguity of one arm under an approximation (:mod:`inference.outcome_integrals`).

    A sample belief goes through the approximation's ``draws`` rule when it has
    one (Monte Carlo over the posterior draws), else through the Gaussian
    moment match of its logits.
    """
    if is_draws(belief) and integrals.draws is not None:
        return integrals.draws(draws_logits(belief, context))
    return integrals.gaussian(key, logit_gaussian(belief, context))


def sample_outcome_probs(key: Array, belief, context: Array, n_samples: int) -> Array:
    """Posterior draws of ``p(o | theta, x)``: ``(n_samples, F)``, rows sum to one."""
    return jax.nn.softmax(sample_logits(key, belief, context, n_samples), axis=-1)


def _shared_rows(key: Array, n_samples: int, n_arms: int, n_out: int, dtype) -> Array:
    """The ``M + K - 1`` standard normal rows ``(M + K - 1, F)`` that the K arms share (:func:`arms_logit_draws`)."""
    return jax.random.normal(key, (n_samples + n_arms - 1, n_out), dtype)


def _arm_windows(every_row: Array, n_samples: int) -> Array:
    """``(M, K, ...)`` from ``(M + K - 1, K, ...)`` computed for every arm on every row: arm k's rows k .. k + M - 1."""
    return jnp.stack([every_row[k : k + n_samples, k] for k in range(every_row.shape[1])], axis=1)


def arms_logit_draws(key: Array, beliefs: GaussianBelief, contexts: Array, n_samples: int) -> tuple[LogitGaussian, Array]:
    """The arms' logit Gaussians (stacked over K) and joint draws of their logits ``(n_samples, K, F)``, arms independent.

    ``beliefs`` is a Gaussian belief stacked over the K arms, ``contexts`` is
    (K, C). The arms share one set of standard normal rows
    ``eps_0 .. eps_{M+K-2}`` (M = ``n_samples``): draw ``s`` of arm ``k`` is

    .. math::

        z_k^{(s)} = m_k + L_k \\, \\varepsilon_{s + k}, \\qquad s = 0, \\dots, M - 1,

    so within one joint draw ``s`` the K arms read K distinct rows: every
    joint draw has exactly the law of independent arms, and every arm's M
    draws are i.i.d. from its belief. Draws ``s != s'`` share rows across arms
    (the estimates stay unbiased; their variance is that of this shifted
    design), and the generator makes ``(M + K - 1) F`` normal numbers instead
    of ``K M F`` (the normal numbers were about 90 % of the cost of 1024
    independent draws per arm at the paper's sizes).
    """
    logits = jax.vmap(logit_gaussian)(beliefs, contexts)  # mean (K, F), chol (K, F, F)
    eps = _shared_rows(key, n_samples, contexts.shape[0], logits.mean.shape[-1], logits.mean.dtype)
    shared = jnp.einsum("sg,kfg->skf", eps, logits.chol)  # every arm on every row: one product, not K small ones
    return logits, _arm_windows(shared, n_samples) + logits.mean


def arms_target_draws(key: Array, beliefs, contexts: Array, n_samples: int, target, *, compute_dtype=jnp.float32) -> Array:
    r"""Joint posterior draws ``(n_samples, K)`` of each arm's probability of outcome ``target``, arms independent.

    With ``compute_dtype=None`` these are the draws of
    ``arms_outcome_probs(key, beliefs, contexts, n_samples)[:, :, target]``
    (the same normal rows, equal to round-off). For
    a Gaussian belief arm ``k`` reads its window ``eps_k .. eps_{k+M-1}`` of
    the shared normal rows (:func:`arms_logit_draws`), in the target's
    difference space ``d = z - z_p 1 = (m - m_p 1) + (L - 1 l_p^T) eps``
    (``l_p`` the Cholesky factor's target row):

    .. math::

        \psi^{(s)} = \mathrm{softmax}(z^{(s)})_p = \frac{1}{\sum_f \exp d_f^{(s)}},

    whose sum is at least 1 (the term ``f = p`` is ``exp 0``), so no maximum is
    subtracted and an overflow gives the right limit 0. Every arm is computed
    on every row (one matrix product) and the shift per arm is taken on the
    ``(M + K - 1, K)`` hit probabilities, not on the ``(M, K, F)`` logits,
    whose shifted gather cost more than the product.

    The normal rows, the product and the exponentials are computed in
    ``compute_dtype``: float32 by default, which halves their cost on a CPU
    (the policy's draws then come from another stream of the same law; each
    ``psi`` carries a relative round-off of about 1e-6, far below the Monte
    Carlo error of any estimate from the draws; docs/design.md, section 3), or
    ``None`` for the belief's dtype. The result has the belief's dtype.
    """
    if is_draws(beliefs):
        return arms_outcome_probs(key, beliefs, contexts, n_samples)[:, :, target]
    logits = jax.vmap(logit_gaussian)(beliefs, contexts)  # mean (K, F), chol (K, F, F)
    dtype = logits.mean.dtype
    compute = dtype if compute_dtype is None else compute_dtype
    eps = _shared_rows(key, n_samples, contexts.shape[0], logits.mean.shape[-1], compute)
    rows = (logits.chol - logits.chol[:, target, None, :]).astype(compute)  # (K, F, F): L - 1 l_p^T, the target's row zero
    shift = (logits.mean - logits.mean[:, target, None]).astype(compute)  # (K, F): m - m_p 1
    diffs = jnp.einsum("sg,kfg->skf", eps, rows) + shift  # every arm on every row: one product
    psi = (1.0 / jnp.sum(jnp.exp(diffs), axis=-1)).astype(dtype)  # (M + K - 1, K)
    return _arm_windows(psi, n_samples)


def arms_outcome_probs(key: Array, beliefs, contexts: Array, n_samples: int) -> Array:
    """Joint posterior draws of ``p(o | theta_k, x_k)`` for every arm: ``(n_samples, K, F)``, arms independent.

    ``beliefs`` is stacked over the K arms, ``contexts`` is (K, C). A draws
    belief picks each arm's draws with its own key, as :func:`sample_outcome_probs`;
    a Gaussian belief's draws are :func:`arms_logit_draws`' (shared normal
    rows, shifted per arm).
    """
    n_arms = contexts.shape[0]
    if is_draws(beliefs):
        keys = jax.random.split(key, n_arms)
        return jnp.swapaxes(jax.vmap(lambda k, b, x: sample_outcome_probs(k, b, x, n_samples))(keys, beliefs, contexts), 0, 1)
    return jax.nn.softmax(arms_logit_draws(key, beliefs, contexts, n_samples)[1], axis=-1)


def laplace_outcomes(belief, context: Array) -> OutcomeLaplace:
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


def laplace_predictive(belief, context: Array) -> LaplacePredictive:
    """Predictive ``q(o)`` from the Laplace evidence of each outcome, renormalised over o."""
    return LaplacePredictive(*laplace_evidence(logit_gaussian(belief, context)))
