r"""A non-contextual categorical arm with a Dirichlet prior: the framework's exact oracle.

.. math::

    p \sim \mathrm{Dir}(\alpha \mathbf 1_F), \qquad o_n \mid p \sim \mathrm{Cat}(p),

so after counts ``n_f`` the posterior is ``Dir(alpha + n)`` and every quantity
of the EFE has a closed form (:func:`exact_posterior`, :func:`exact_efe`):
``q(o) = a_o / a_0`` and the ambiguity
``E[H(p)] = psi(a_0 + 1) - sum_f (a_f / a_0) psi(a_f + 1)`` with
``a = alpha + n``, ``a_0 = sum_f a_f``. The contexts are ignored. NumPyro
samples ``p`` in the unconstrained (stick-breaking) space of ``F - 1``
coordinates.
"""

import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
from jax import Array
from jax.scipy.special import digamma
from numpyro.distributions import constraints

from models.contract import ArmModel


def dirichlet_arm(
    contexts: Array, outcomes: Array | None = None, *, n_outcomes: int, concentration: float = 1.0, mask: Array | None = None
):
    """NumPyro program of one Dirichlet-categorical arm: latent ``probs`` (F,)."""
    n_obs = contexts.shape[0]
    probs = numpyro.sample("probs", dist.Dirichlet(jnp.full((n_outcomes,), concentration, contexts.dtype)))
    with numpyro.plate("obs", n_obs), numpyro.handlers.mask(mask=True if mask is None else mask):
        numpyro.sample("outcome", dist.Categorical(probs=probs), obs=outcomes)


def exact_posterior(counts: Array, concentration: float = 1.0) -> Array:
    """The posterior concentration ``alpha + n`` (F,)."""
    return concentration + jnp.asarray(counts, float)


def exact_efe(counts: Array, log_preference: Array, concentration: float = 1.0):
    """Closed-form ``(G, q, ambiguity)`` of the arm after ``counts`` (F,) under ``log p_pref`` (F,)."""
    a = exact_posterior(counts, concentration)
    a0 = jnp.sum(a)
    q = a / a0
    ambiguity = digamma(a0 + 1.0) - jnp.sum(q * digamma(a + 1.0))
    return jnp.sum(q * (jnp.log(q) - log_preference)) + ambiguity, q, ambiguity


DIRICHLET_ARM = ArmModel(
    name="dirichlet_arm",
    program=dirichlet_arm,
    latent=("probs",),
    arm_params=lambda latents: latents["probs"],
    logits=lambda probs, context: jnp.log(probs),
    hyperparameters={"concentration": 1.0},
    constraints={"concentration": constraints.positive},  # Dir(alpha 1) needs alpha > 0
    description="non-contextual categorical arm with a Dirichlet prior (closed-form posterior and EFE)",
)
