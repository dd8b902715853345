r"""Monte Carlo in logit space, and over the posterior draws of a sample belief.

With draws ``z_s`` of the logits (``s = 1..n``):

.. math::

    q(o) \approx \frac1n \sum_s \operatorname{softmax}(z_s)_o, \qquad
    \mathbb{E} H \approx \frac1n \sum_s H(\operatorname{softmax}(z_s)).

For a Gaussian belief the draws are ``z = m + L eps``, ``eps ~ N(0, I_F)``;
for a sample belief (NUTS) they are the logits of its posterior draws. Both
estimates are unbiased; the error falls as ``n^{-1/2}``.
"""

import jax
import jax.numpy as jnp
from jax import Array

from inference.logit_space import LogitGaussian
from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments, entropy


def moments_from_draws(logits: Array) -> OutcomeMoments:
    """Outcome moments of equally weighted logit draws ``(S, F)``."""
    probs = jax.nn.softmax(logits, axis=-1)
    q = jnp.mean(probs, axis=0)
    return OutcomeMoments(q, jnp.mean(entropy(probs)), jnp.ones((), q.dtype))


def monte_carlo(n_samples: int = 1024) -> OutcomeIntegrals:
    """Monte Carlo with ``n_samples`` logit draws per arm.

    Raises
    ------
    ValueError
        If ``n_samples`` is not a positive integer.
    """
    if int(n_samples) != n_samples or int(n_samples) <= 0:
        raise ValueError(f"n_samples must be a positive integer, got {n_samples}")
    n_samples = int(n_samples)

    def gaussian(key: Array, logit: LogitGaussian) -> OutcomeMoments:
        eps = jax.random.normal(key, (n_samples, logit.mean.shape[0]), dtype=logit.mean.dtype)
        return moments_from_draws(logit.mean + eps @ logit.chol.T)

    return OutcomeIntegrals("mc", gaussian, moments_from_draws, needs_key=True)
