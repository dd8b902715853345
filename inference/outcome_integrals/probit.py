r"""The probit (MacKay) approximation of the predictive, with a second-order ambiguity.

Predictive: the multiclass probit, or mean-field, approximation (MacKay 1992;
Gibbs 1997; Lu, Ie and Sha 2020) scales each logit by its own variance,

.. math::

    q(o) \propto \exp\!\Big( m_{c,o} \big/ \sqrt{1 + \tfrac{\pi}{8} (S_c)_{oo}} \Big),

ignoring the correlations of the logits. It is applied to the sum-zero
logits ``m_c = P m``, ``S_c = P S P`` (``P = I - 1 1^T / F``): softmax does
not see a shift common to all logits, whose variance stays at the prior's
however much is observed, and would otherwise flatten ``q``.

Ambiguity (the stated rule): the second-order (delta-method) expansion of
the expected entropy around the mean logit,

.. math::

    \mathbb{E} H \approx H(\operatorname{softmax}(m))
        + \tfrac12 \operatorname{tr}\big(\nabla_z^2 H(\operatorname{softmax}(z))|_{z=m}\, S\big),

clipped to ``[0, log F]``. It is exact to second order in ``S`` and is the
rule that stays cheapest (one ``F x F`` Hessian); it over-corrects when the
logit variance is large (the prior), where the clip takes over.
"""

import jax
import jax.numpy as jnp
from jax import Array

from inference.logit_space import LogitGaussian
from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments, entropy


def _softmax_entropy(z: Array) -> Array:
    return entropy(jax.nn.softmax(z))


def probit() -> OutcomeIntegrals:
    """Probit predictive and delta-method ambiguity (deterministic)."""

    def gaussian(key: Array, logit: LogitGaussian) -> OutcomeMoments:
        del key
        n_out = logit.mean.shape[0]
        proj = jnp.eye(n_out, dtype=logit.mean.dtype) - 1.0 / n_out
        m, s = proj @ logit.mean, proj @ logit.cov @ proj
        q = jax.nn.softmax(m / jnp.sqrt(1.0 + jnp.pi / 8.0 * jnp.diag(s)))
        hessian = jax.hessian(_softmax_entropy)(m)
        ambiguity = _softmax_entropy(m) + 0.5 * jnp.sum(hessian * s)
        ambiguity = jnp.clip(ambiguity, 0.0, jnp.log(m.shape[0]))
        return OutcomeMoments(q, ambiguity, jnp.ones((), m.dtype))

    return OutcomeIntegrals("probit", gaussian, None, needs_key=False)
