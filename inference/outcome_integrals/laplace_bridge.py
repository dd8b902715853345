r"""The Laplace bridge: match the logit Gaussian to a Dirichlet (Hobbhahn, Kristiadi and Hennig 2022).

Softmax is invariant to adding a constant to every logit, so the Gaussian is
first projected on the sum-zero logits: ``m_c = P m``, ``S_c = P S P`` with
``P = I - 1 1^T / F``. The bridge then maps ``N(m_c, diag S_c)`` to
``Dir(alpha)`` with

.. math::

    \alpha_o = \frac{1}{(S_c)_{oo}} \Big( 1 - \frac{2}{F}
        + \frac{e^{m_{c,o}}}{F^2} \sum_{l} e^{-m_{c,l}} \Big),

and both integrals are closed-form under the Dirichlet (``alpha_0 = sum alpha``):

.. math::

    q(o) = \alpha_o / \alpha_0, \qquad
    \mathbb{E} H = \psi(\alpha_0 + 1) - \sum_o \frac{\alpha_o}{\alpha_0} \psi(\alpha_o + 1).

The correlations of the logits are dropped (only ``diag S_c`` enters).
"""

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.special import digamma

from inference.logit_space import LogitGaussian
from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments


def dirichlet_alpha(logit: LogitGaussian) -> Array:
    """The bridge's Dirichlet concentrations ``alpha`` (F,)."""
    m, s = logit.mean, logit.cov
    n_out = m.shape[0]
    proj = jnp.eye(n_out, dtype=m.dtype) - 1.0 / n_out
    m_c = proj @ m
    var = jnp.diag(proj @ s @ proj)
    log_term = m_c + jax.nn.logsumexp(-m_c) - 2.0 * jnp.log(n_out)
    return (1.0 - 2.0 / n_out + jnp.exp(log_term)) / var


def laplace_bridge() -> OutcomeIntegrals:
    """Dirichlet-matched integrals (deterministic, closed form)."""

    def gaussian(key: Array, logit: LogitGaussian) -> OutcomeMoments:
        del key
        alpha = dirichlet_alpha(logit)
        total = jnp.sum(alpha)
        q = alpha / total
        ambiguity = digamma(total + 1.0) - jnp.sum(q * digamma(alpha + 1.0))
        return OutcomeMoments(q, ambiguity, jnp.ones((), q.dtype))

    return OutcomeIntegrals("laplace-bridge", gaussian, None, needs_key=False)
