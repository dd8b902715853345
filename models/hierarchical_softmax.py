r"""Softmax arms with a population prior over sites (partial pooling).

Every site ``k`` has a softmax arm ``Theta_k`` (:mod:`models.softmax_arm`),
drawn around a shared population mean ``M`` (non-centred):

.. math::

    M \sim \mathcal N(\text{prior\_mean}, \text{prior\_var}), \qquad
    \tau \sim \mathcal N^+(0, \text{pool\_scale}^2), \qquad
    \eta_k \sim \mathcal N(0, I), \qquad \Theta_k = M + \tau \eta_k,

.. math::

    o_n \mid \Theta, x_n, k_n \sim \mathrm{Cat}(\operatorname{softmax}(\tilde x_n^\top \Theta_{k_n})).

An observation at one site moves ``M`` and ``tau``, hence every other site's
predictive. The latent is joint over all K sites, so the back-ends keep one
state for all arms (:mod:`inference.arms`).
"""

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
from jax import Array
from numpyro.distributions import constraints

from models.contract import ArmModel
from models.layout import augment, flat_logits, flatten_theta


def hierarchical_softmax(
    contexts: Array,
    outcomes: Array | None = None,
    *,
    arms: Array,
    n_arms: int,
    n_outcomes: int,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    pool_scale: float = 1.0,
    mask: Array | None = None,
):
    """NumPyro program of K pooled softmax arms: latents ``mean`` (C+1, F), ``tau`` (), ``eta`` (K, C+1, F)."""
    n_obs, n_features = contexts.shape
    dtype = contexts.dtype
    shape = (n_features + 1, n_outcomes)
    mean = numpyro.sample("mean", dist.Normal(jnp.asarray(prior_mean, dtype), jnp.sqrt(prior_var)).expand(shape).to_event(2))
    tau = numpyro.sample("tau", dist.HalfNormal(jnp.asarray(pool_scale, dtype)))
    eta = numpyro.sample("eta", dist.Normal(jnp.zeros((), dtype), 1.0).expand((n_arms,) + shape).to_event(3))
    theta = mean + tau * eta
    z = jnp.einsum("nc,ncf->nf", augment(contexts), theta[arms])
    with numpyro.plate("obs", n_obs), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(logits=z), obs=outcomes)


HIERARCHICAL_SOFTMAX = ArmModel(
    name="hierarchical_softmax",
    program=hierarchical_softmax,
    latent=("mean", "tau", "eta"),
    arm_params=lambda latent: flatten_theta(latent["mean"] + latent["tau"] * latent["eta"]),
    logits=flat_logits,
    hyperparameters={"prior_mean": 0.5, "prior_var": 5.0, "pool_scale": 1.0},
    constraints={"pool_scale": constraints.positive},  # the half-normal's scale
    softmax_layout=True,
    pooled=True,
    description="softmax arms around a shared population mean (partial pooling across sites)",
)
