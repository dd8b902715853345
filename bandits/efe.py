"""Expected free energy of choosing an arm, with its risk and ambiguity.

For a belief ``q(theta)`` at context ``x`` and a preference ``p_pref``
(Wakayama et al. 2024, eqs. 4-5):

.. math::

    G = \\underbrace{\\sum_o q(o) \\log \\frac{q(o)}{p_{\\mathrm{pref}}(o)}}_{\\text{risk}}
      + \\underbrace{\\mathbb{E}_{q(\\theta)} H[p(o \\mid \\theta)]}_{\\text{ambiguity}}
      = -\\mathbb{E}_{q(o)} \\log p_{\\mathrm{pref}}(o)
        - \\mathbb{E}_{q(o)} \\mathrm{KL}(q(\\theta \\mid o) \\,\\|\\, q(\\theta)).

Methods:

- ``"laplace"`` (the paper's): ``q(o)`` from the Laplace evidence of each
  outcome (renormalised), ``KL_o`` from the Laplace posterior, all in logit
  space; ``G`` by the second form, ``ambiguity = G - risk``.
- ``"mc"``: ``n_samples`` logit draws ``z ~ N(m, S)``;
  ``q(o) = mean softmax(z)``, ``ambiguity = mean H(softmax(z))``, ``G`` by the
  first form.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from bandits.preferences import validate_preference
from inference.belief import GaussianBelief
from inference.predictive import laplace_predictive, sample_outcome_probs
from inference.validation import check_context, is_concrete

METHODS = ("laplace", "mc")


class EFE(NamedTuple):
    """Expected free energy and its parts (scalars per arm, ``q`` has a trailing F axis).

    Attributes
    ----------
    G : expected free energy, ``risk + ambiguity``.
    risk : ``KL(q(o) || p_pref)``.
    ambiguity : expected entropy of the outcome, ``G - risk``.
    q : predictive outcome distribution ``q(o)``.
    raw_mass : Laplace evidence summed over o before renormalising (1 for ``"mc"``).
    """

    G: Array
    risk: Array
    ambiguity: Array
    q: Array
    raw_mass: Array


def _risk(q: Array, log_pref: Array) -> Array:
    return jnp.sum(q * (jnp.log(jnp.clip(q, jnp.finfo(q.dtype).tiny)) - log_pref))


def laplace_efe(belief: GaussianBelief, context: Array, log_pref: Array) -> EFE:
    """Paper's Laplace EFE for one arm (see module docstring)."""
    pred = laplace_predictive(belief, context)
    g = -jnp.sum(pred.q * log_pref) - jnp.sum(pred.q * pred.kl)
    risk = _risk(pred.q, log_pref)
    return EFE(g, risk, g - risk, pred.q, pred.raw_mass)


def mc_efe(key: Array, belief: GaussianBelief, context: Array, log_pref: Array, n_samples: int) -> EFE:
    """Monte Carlo EFE for one arm from ``n_samples`` logit draws."""
    probs = sample_outcome_probs(key, belief, context, n_samples)
    q = jnp.mean(probs, axis=0)
    entropy = -jnp.sum(jax.scipy.special.xlogy(probs, probs), axis=-1)
    ambiguity = jnp.mean(entropy)
    risk = _risk(q, log_pref)
    return EFE(risk + ambiguity, risk, ambiguity, q, jnp.ones((), q.dtype))


def expected_free_energy(
    belief: GaussianBelief,
    context: Array,
    preference: Array,
    method: str = "laplace",
    key: Array | None = None,
    n_samples: int = 2048,
) -> EFE:
    """EFE of one arm (context (C,)) or of every arm (contexts (K, C), belief stacked over K).

    Parameters
    ----------
    belief : GaussianBelief, mean (D,) or (K, D)
    context : Array, (C,) or (K, C)
    preference : Array, (F,)
        A distribution over outcomes (checked when concrete).
    method : {"laplace", "mc"}
    key : PRNG key, required for ``"mc"``
    n_samples : int
        Logit draws per arm for ``"mc"``.

    Returns
    -------
    EFE
        Fields of shape () or (K,); ``q`` of shape (F,) or (K, F).

    Raises
    ------
    ValueError
        Unknown method, missing key, ``n_samples <= 0``, a preference that is
        not a distribution, or contexts of the wrong shape or with NaN.
    """
    if method not in METHODS:
        raise ValueError(f"unknown EFE method {method!r}; choose one of {', '.join(METHODS)}")
    batched = belief.mean.ndim == 2
    dim, n_out = belief.mean.shape[-1], np.shape(preference)[-1] if np.ndim(preference) else 0
    if n_out < 2 or dim % n_out:
        raise ValueError(f"a preference over F = {n_out} outcomes does not fit a belief of length D = {dim} = (C + 1) F")
    n_features = dim // n_out - 1
    check_context(
        context,
        n_features,
        name=f"context (belief D = {dim}, preference F = {n_out})",
        batch_shape=belief.mean.shape[:1] if batched else None,
    )
    if is_concrete(preference):
        preference = validate_preference(preference, n_out)
    preference = jnp.asarray(preference, dtype=belief.mean.dtype)
    context = jnp.asarray(context, dtype=belief.mean.dtype)
    log_pref = jnp.log(preference)
    if method == "laplace":
        fn = lambda b, x, k: laplace_efe(b, x, log_pref)  # noqa: E731
    else:
        if key is None:
            raise ValueError("method 'mc' draws samples: pass a PRNG key")
        if int(n_samples) <= 0:
            raise ValueError(f"n_samples must be positive, got {n_samples}")
        fn = lambda b, x, k: mc_efe(k, b, x, log_pref, int(n_samples))  # noqa: E731
    if key is None:
        key = jax.random.PRNGKey(0)
    if not batched:
        return fn(belief, context, key)
    keys = jax.random.split(key, belief.mean.shape[0])
    return jax.vmap(fn)(belief, context, keys)
