"""Expected free energy of choosing an arm, with its risk and ambiguity.

For a belief ``q(theta)`` at context ``x`` and a preference ``p_pref``
(Wakayama et al. 2024, eqs. 4-5):

.. math::

    G = \\underbrace{\\sum_o q(o) \\log \\frac{q(o)}{p_{\\mathrm{pref}}(o)}}_{\\text{risk}}
      + \\underbrace{\\mathbb{E}_{q(\\theta)} H[p(o \\mid \\theta)]}_{\\text{ambiguity}}
      = -\\mathbb{E}_{q(o)} \\log p_{\\mathrm{pref}}(o)
        - \\mathbb{E}_{q(o)} \\mathrm{KL}(q(\\theta \\mid o) \\,\\|\\, q(\\theta)).

The two integrals ``q(o)`` and the ambiguity come from one of the
approximations of :mod:`inference.outcome_integrals`, chosen by name
(``method``): ``"laplace"`` (the paper's), ``"mc"``, ``"unscented"``,
``"probit"``, ``"laplace-bridge"``. With a sample belief (NUTS), ``"mc"`` is
Monte Carlo over its posterior draws and the others use the moment-matched
logit Gaussian.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from bandits.preferences import validate_preference
from inference.belief import LatentBelief, is_draws
from inference.outcome_integrals import APPROXIMATIONS, OutcomeIntegrals, OutcomeMoments, approximation_options, get_integrals
from inference.predictive import outcome_moments
from inference.validation import check_context, check_key, is_concrete

#: The EFE approximations registered when this module was imported (the built-in five); checks read the live
#: registry, :data:`inference.outcome_integrals.APPROXIMATIONS`, which may have gained entries since.
METHODS = tuple(APPROXIMATIONS)


class EFE(NamedTuple):
    """Expected free energy and its parts (scalars per arm, ``q`` has a trailing F axis).

    Attributes
    ----------
    G : expected free energy, ``risk + ambiguity``.
    risk : ``KL(q(o) || p_pref)``.
    ambiguity : expected entropy of the outcome.
    q : predictive outcome distribution ``q(o)``.
    raw_mass : the approximation's mass of ``q`` before renormalising
        (the Laplace evidence's sum; 1 for the others).
    """

    G: Array
    risk: Array
    ambiguity: Array
    q: Array
    raw_mass: Array


def _risk(q: Array, log_pref: Array) -> Array:
    return jnp.sum(q * (jnp.log(jnp.clip(q, jnp.finfo(q.dtype).tiny)) - log_pref))


def efe_from_moments(moments: OutcomeMoments, log_pref: Array) -> EFE:
    """``G = KL(q || p_pref) + ambiguity`` from an approximation's outcome moments."""
    risk = _risk(moments.q, log_pref)
    return EFE(risk + moments.ambiguity, risk, moments.ambiguity, moments.q, moments.raw_mass)


def arm_efe(integrals: OutcomeIntegrals, key: Array, belief, context: Array, log_pref: Array) -> EFE:
    """EFE of one arm (belief of one arm, context (C,)) under ``integrals``."""
    return efe_from_moments(outcome_moments(integrals, key, belief, context), log_pref)


def all_arms_efe(integrals: OutcomeIntegrals, key: Array | None, beliefs, contexts: Array, log_pref: Array) -> EFE:
    """EFE of every arm: beliefs stacked over K, contexts (K, C); fields (K,).

    ``key`` may be None for an approximation that draws nothing (``integrals.needs_key`` False, or a sample belief).
    """
    if key is None:
        return jax.vmap(lambda b, x: arm_efe(integrals, None, b, x, log_pref))(beliefs, contexts)
    keys = jax.random.split(key, contexts.shape[0])
    return jax.vmap(lambda k, b, x: arm_efe(integrals, k, b, x, log_pref))(keys, beliefs, contexts)


def _dim_and_batch(belief) -> tuple[int, bool]:
    if is_draws(belief):
        return belief.draws.shape[-1], belief.draws.ndim == 3
    return belief.mean.shape[-1], belief.mean.ndim == 2


def expected_free_energy(
    belief,
    context: Array,
    preference: Array,
    method: str = "laplace",
    key: Array | None = None,
    n_samples: int | None = None,
    **options,
) -> EFE:
    """EFE of one arm (context (C,)) or of every arm (contexts (K, C), belief stacked over K).

    Parameters
    ----------
    belief : GaussianBelief (mean (D,) or (K, D)) or SampleBelief (draws (S, D) or (K, S, D))
    context : Array, (C,) or (K, C)
    preference : Array, (F,)
        A distribution over outcomes (checked when concrete).
    method : str
        One of :data:`METHODS`.
    key : PRNG key, required for ``"mc"`` on a Gaussian belief
    n_samples : int
        Logit draws per arm for ``"mc"`` (2048 when omitted); an error for an approximation that draws none.
    **options
        Further options of the approximation (``kappa`` for ``"unscented"``).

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
    if n_samples is None and method in APPROXIMATIONS and "n_samples" in approximation_options(method):
        n_samples = 2048
    integrals = get_integrals(method, **options, **({} if n_samples is None else {"n_samples": n_samples}))
    dim, batched = _dim_and_batch(belief)
    n_out = np.shape(preference)[-1] if np.ndim(preference) else 0
    dtype = jax.tree.leaves(belief)[0].dtype
    batch_shape = jax.tree.leaves(belief)[0].shape[:1] if batched else None
    if isinstance(belief, LatentBelief):  # any model: the logits' length is checked against the preference
        n_features = np.shape(context)[-1]
        one = jax.tree.map(lambda d: d[0], belief) if batched else belief
        n_logits = jax.eval_shape(lambda b: b.logits(b.draws[0], jnp.zeros(n_features, dtype)), one).shape[-1]
        if n_out != n_logits:
            raise ValueError(f"a preference over F = {n_out} outcomes does not fit a model with {n_logits} outcomes")
        name = "context"
    else:
        if n_out < 2 or dim % n_out:
            raise ValueError(f"a preference over F = {n_out} outcomes does not fit a belief of length D = {dim} = (C + 1) F")
        n_features = dim // n_out - 1
        name = f"context (belief D = {dim}, preference F = {n_out})"
    check_context(context, n_features, name=name, batch_shape=batch_shape)
    if is_concrete(preference):
        preference = validate_preference(preference, n_out)
    log_pref = jnp.log(jnp.asarray(preference, dtype=dtype))
    context = jnp.asarray(context, dtype=dtype)
    if key is None and integrals.needs_key and not is_draws(belief):
        raise ValueError(f"method {method!r} draws samples: pass a PRNG key")
    if key is not None:
        key = check_key(key)
    if not batched:
        return _arm_efe_program(integrals, key, belief, context, log_pref)
    return _all_arms_efe_program(integrals, key, belief, context, log_pref)


# expected_free_energy computes through one jitted program per approximation and sizes (the approximation is a
# static argument: get_integrals returns the same object for the same options), not operation by operation: a
# later call of the same sizes runs the compiled program without tracing anything (called eagerly, the vmap over
# arms traced and dispatched every operation anew on each call). Inside a caller's jit it is inlined as usual.
_arm_efe_program = jax.jit(arm_efe, static_argnums=0)
_all_arms_efe_program = jax.jit(all_arms_efe, static_argnums=0)
