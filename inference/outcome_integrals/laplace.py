r"""The paper's Laplace approximation of the outcome integrals.

For each hypothetical outcome ``o`` the posterior ``q(z | o)`` is replaced by
its Laplace approximation, solved exactly in logit space
(:mod:`inference.laplace_mode`). Its evidence gives the predictive and its
KL to the prior the information gain:

.. math::

    q(o) = \frac{\exp \log q_\text{raw}(o)}{\sum_{o'} \exp \log q_\text{raw}(o')}, \qquad
    \mathbb{E} H = H(q) - \sum_o q(o)\, \mathrm{KL}_o,

the second by the identity "expected entropy = entropy of the predictive
minus the mutual information", with the mutual information
``sum_o q(o) KL(q(theta | o) || q(theta))``. Then
``G = risk + ambiguity = -sum_o q(o) log p_pref(o) - sum_o q(o) KL_o``, the
paper's eqs. 4-5.
"""

import jax
import jax.numpy as jnp
from jax import Array

from inference.laplace_mode import solve_all_outcomes
from inference.logit_space import LogitGaussian
from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments, entropy


def laplace_evidence(logit: LogitGaussian) -> tuple[Array, Array, Array]:
    """``(q, raw_mass, kl)``: the renormalised Laplace evidence, its raw sum over o, and ``KL_o``."""
    sol = solve_all_outcomes(logit)
    log_mass = jax.nn.logsumexp(sol.log_evidence)
    return jnp.exp(sol.log_evidence - log_mass), jnp.exp(log_mass), sol.kl


def laplace_moments(logit: LogitGaussian) -> OutcomeMoments:
    """Laplace outcome moments of one arm (see module docstring)."""
    q, raw_mass, kl = laplace_evidence(logit)
    return OutcomeMoments(q, entropy(q) - jnp.sum(q * kl), raw_mass)


def laplace() -> OutcomeIntegrals:
    """The paper's Laplace approximation (deterministic)."""

    def gaussian(key: Array, logit: LogitGaussian) -> OutcomeMoments:
        del key
        return laplace_moments(logit)

    return OutcomeIntegrals("laplace", gaussian, None, needs_key=False)
