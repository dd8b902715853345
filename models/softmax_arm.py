"""The softmax (multinomial-logistic) arm as a NumPyro program.

One arm with hidden parameters ``Theta`` of shape ``(C + 1, F)`` emits a
categorical outcome at context ``x``:

.. math::

    p(o = f \\mid \\Theta, x) = \\operatorname{softmax}(z)_f, \\qquad
    z_f = \\sum_{c} x_c \\Theta_{c f} + \\Theta_{C f},

under the paper's prior ``vec(Theta) ~ N(prior_mean * 1, prior_var * I)``
(Wakayama et al. 2024, section IV-D). The program is the single source of the
log density that the batch back-ends use; the online logit-space Laplace is
tested against it.
"""

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
from jax import Array

from models.contract import ArmModel
from models.layout import flat_logits, flatten_theta, logits


def softmax_arm(
    contexts: Array,
    outcomes: Array | None = None,
    *,
    n_outcomes: int,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    mask: Array | None = None,
):
    """NumPyro program of one softmax arm.

    Parameters
    ----------
    contexts : Array, shape (N, C)
        One context (a PCA-reduced pixel spectrum) per observation.
    outcomes : Array of int, shape (N,), optional
        Observed labels in ``0..F-1``; ``None`` samples them.
    n_outcomes : int
        Number of outcome labels F.
    prior_mean, prior_var : float
        Mean and variance of the iid Gaussian prior on every entry of Theta.
    mask : Array of bool, shape (N,), optional
        Rows with ``False`` contribute exactly zero log-likelihood (a
        fixed-capacity history buffer).

    Notes
    -----
    Two sample sites: ``theta`` of shape (C + 1, F), rows ``0..C-1`` weights and
    the last row the bias (docs/design.md, section 2), and ``outcome`` (N,), the
    categorical observations.
    """
    n_obs, n_features = contexts.shape
    loc = jnp.asarray(prior_mean, dtype=contexts.dtype)
    scale = jnp.sqrt(jnp.asarray(prior_var, dtype=contexts.dtype))
    theta = numpyro.sample(
        "theta",
        dist.Normal(loc, scale).expand((n_features + 1, n_outcomes)).to_event(2),
    )
    z = logits(theta, contexts)
    with numpyro.plate("obs", n_obs), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(logits=z), obs=outcomes)


#: The softmax arm under the contract of :mod:`models.contract`.
SOFTMAX_ARM = ArmModel(
    name="softmax_arm",
    program=softmax_arm,
    latent=("theta",),
    arm_params=lambda latents: flatten_theta(latents["theta"]),
    logits=flat_logits,
    hyperparameters={"prior_mean": 0.5, "prior_var": 5.0},
    softmax_layout=True,
    log_concave=True,
    description="the paper's softmax arm over F labels, Gaussian prior on Theta (C + 1, F)",
    gaussian_prior=True,
)
