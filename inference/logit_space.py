"""Project a Gaussian belief on theta to the Gaussian of the logits at one context.

The likelihood depends on theta only through ``z = Phi^T theta`` with
``Phi = x~ (kron) I_F`` (``D x F``). For ``theta ~ N(mu, Sigma)``:

.. math::

    m = \\Phi^T \\mu = \\tilde x^T M, \\qquad
    S = \\Phi^T \\Sigma \\Phi, \\qquad
    \\text{cross} = \\Sigma \\Phi \\; (D \\times F),

with ``M = reshape(mu, (C + 1, F))``. Every Laplace quantity of the paper is an
``F x F`` problem in these (docs/design.md, section 3).
"""

from typing import NamedTuple

import jax.numpy as jnp
from jax import Array

from inference.belief import GaussianBelief, SampleBelief
from models.layout import augment


class LogitGaussian(NamedTuple):
    """The Gaussian ``N(mean, cov)`` of the logits, with ``cov = chol @ chol.T``.

    Attributes
    ----------
    mean : Array, shape (F,)
    cov : Array, shape (F, F)
    chol : Array, shape (F, F)
        Lower Cholesky factor of ``cov``.
    """

    mean: Array
    cov: Array
    chol: Array


def cross_covariance(belief: GaussianBelief, context: Array) -> Array:
    """``Sigma Phi`` (``D x F``): only the F columns of Sigma that the context touches.

    ``(Sigma Phi)[i, g] = sum_d Sigma[i, d F + g] x~_d``.

    Written as a broadcast product and a sum, not an ``einsum``: XLA fuses it
    into one pass over ``Sigma``, where its CPU dot for a contraction of
    length C + 1 inside the last axis is about seven times slower at 1,000
    arms (``aif-cmab bench``).
    """
    n_out = belief.mean.shape[-1] // (context.shape[-1] + 1)
    x_aug = augment(context)
    blocks = jnp.reshape(belief.cov, belief.cov.shape[:-1] + (x_aug.shape[-1], n_out))
    return jnp.sum(blocks * x_aug[..., None, :, None], axis=-2)


def project(belief: GaussianBelief, context: Array) -> tuple[LogitGaussian, Array]:
    """Logit Gaussian at ``context`` and the cross-covariance ``Sigma Phi``.

    Parameters
    ----------
    belief : GaussianBelief with mean (D,) and cov (D, D)
    context : Array, shape (C,)

    Returns
    -------
    logit : LogitGaussian
    cross : Array, shape (D, F)
    """
    x_aug = augment(context)
    n_out = belief.mean.shape[-1] // x_aug.shape[-1]
    cross = cross_covariance(belief, context)
    s = jnp.sum(jnp.reshape(cross, (x_aug.shape[-1], n_out, n_out)) * x_aug[:, None, None], axis=0)
    s = 0.5 * (s + s.T)
    m = x_aug @ jnp.reshape(belief.mean, (x_aug.shape[-1], n_out))
    return LogitGaussian(m, s, jnp.linalg.cholesky(s)), cross


def logit_draws(belief: SampleBelief, context: Array) -> Array:
    """Logits ``z_s = x~ @ Theta_s`` of every posterior draw: ``(S, F)``."""
    x_aug = augment(context)
    n_out = belief.draws.shape[-1] // x_aug.shape[-1]
    thetas = jnp.reshape(belief.draws, belief.draws.shape[:-1] + (x_aug.shape[-1], n_out))
    return jnp.einsum("c,...scf->...sf", x_aug, thetas)


def moment_match(draws: Array) -> LogitGaussian:
    """The Gaussian with the mean and covariance of logit draws ``(S, F)``.

    A jitter of the mean variance times ``1e-10`` (float64) or ``1e-5``
    (float32) keeps the Cholesky factor defined when the draws are degenerate
    (fewer draws than outcomes).
    """
    mean = jnp.mean(draws, axis=0)
    centred = draws - mean
    cov = centred.T @ centred / (draws.shape[0] - 1)
    scale = 1e-10 if jnp.finfo(cov.dtype).bits >= 64 else 1e-5
    jitter = scale * (jnp.trace(cov) / cov.shape[0] + jnp.finfo(cov.dtype).tiny)
    cov = cov + jitter * jnp.eye(cov.shape[0], dtype=cov.dtype)
    return LogitGaussian(mean, cov, jnp.linalg.cholesky(cov))
