r"""EFE error from the belief apart from the error of the integral.

A pair (back-end ``b``, approximation ``a``) computes :math:`G_{b,a}`, the
approximation's rule applied to the back-end's belief. The reference
:math:`G^\star` is Monte Carlo over long NUTS draws. Applying the same rule
``a`` to the reference belief itself gives :math:`G^\star_a` (its draws for
``mc``, their moment-matched logit Gaussian for the Gaussian rules), and the
error splits exactly:

.. math::

    \underbrace{G_{b,a} - G^\star}_{\text{total}}
    = \underbrace{G_{b,a} - G^\star_a}_{\text{belief}}
    + \underbrace{G^\star_a - G^\star}_{\text{integral}}.

The integral part does not depend on the back-end; ``mc`` on the reference
draws is the reference itself, so its integral part is zero by construction
(on a Gaussian belief ``mc`` draws ``n_samples`` logits, and that noise is in
its belief part). The same split holds for the risk
:math:`\mathrm{KL}(q(o)\,\|\,p_{\mathrm{pref}})`, the ambiguity
:math:`\mathbb E_q H[p(o\mid\theta)]` and the information gain
:math:`I = H[q(o)] - \text{ambiguity}` (the mutual information of outcome and
parameter, so :math:`G = -I - \sum_o q(o) \log p_{\mathrm{pref}}(o)`).
"""

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from scipy.special import xlogy

from bandits.efe import all_arms_efe
from inference.belief import SampleBelief
from inference.outcome_integrals import entropy, get_integrals, moments_from_draws, sample_count
from inference.predictive import draws_logits

#: The EFE terms the study splits, in the order its tables show them.
TERMS = ("G", "risk", "ambiguity", "info_gain")

#: The variables of the analysis file the split reads (written by ``analyze-efe``).
REQUIRED = (
    "G",
    "risk",
    "ambiguity",
    "q",
    "G_ref",
    "risk_ref",
    "ambiguity_ref",
    "q_ref",
    "G_refbelief",
    "risk_refbelief",
    "ambiguity_refbelief",
    "q_refbelief",
    "n_obs",
)


def reference_terms(draws, contexts, log_pref, to_belief=lambda belief: belief) -> dict:
    r"""Monte Carlo EFE terms over the reference draws, per (state, arm).

    Parameters
    ----------
    draws : (S, K, chains, draws, D) or (S, K, N, D) latent draws
    contexts : (S, K, C)
    log_pref : (S, F)
    to_belief : maps a :class:`~inference.belief.SampleBelief` of latent draws to the arm's belief.

    Returns
    -------
    dict of arrays (S, K): ``G``, ``G_se`` (the per-draw terms' standard error, draws taken as
    independent), ``risk``, ``ambiguity``, ``info_gain``, and ``q`` (S, K, F).

    Notes
    -----
    With :math:`p_s = \mathrm{softmax}(z_s)`, :math:`q = \bar p`:
    :math:`G = \frac1S\sum_s [p_s \cdot (\log q - \log p_{\mathrm{pref}}) + H(p_s)]`,
    whose mean is risk + ambiguity exactly.
    """

    def arm(d, x, lp):
        z = draws_logits(to_belief(SampleBelief(d)), x)
        m = moments_from_draws(z)
        p = jax.nn.softmax(z, axis=-1)
        phi = p @ (jnp.log(m.q) - lp) + entropy(p)
        risk = jnp.sum(m.q * (jnp.log(m.q) - lp))
        return {
            "G": jnp.mean(phi),
            "G_se": jnp.std(phi) / jnp.sqrt(phi.shape[0]),
            "risk": risk,
            "ambiguity": m.ambiguity,
            "info_gain": entropy(m.q) - m.ambiguity,
            "q": m.q,
        }

    flat = jnp.reshape(draws, draws.shape[:2] + (-1, draws.shape[-1]))
    out = jax.jit(jax.vmap(jax.vmap(arm, in_axes=(0, 0, None))))(flat, contexts, log_pref)
    return {k: np.asarray(v) for k, v in out.items()}


def reference_belief_grid(draws, contexts, log_pref, approximations, n_samples: int, key, to_belief=lambda belief: belief) -> dict:
    """Every approximation's rule applied to the reference belief (its draws), per (state, arm).

    Returns ``{"G", "risk", "ambiguity": (S, K, A), "q": (S, K, A, F)}``, ``A = len(approximations)``.
    """
    flat = jnp.reshape(draws, draws.shape[:2] + (-1, draws.shape[-1]))
    beliefs = jax.vmap(jax.vmap(lambda d: to_belief(SampleBelief(d))))(flat)
    n_states = flat.shape[0]
    parts = {k: [] for k in ("G", "risk", "ambiguity", "q")}
    for j, name in enumerate(approximations):
        integrals = get_integrals(name, **sample_count(name, n_samples))
        fn = jax.jit(jax.vmap(lambda k, b, x, lp: all_arms_efe(integrals, k, b, x, lp)))
        efe = fn(jax.random.split(jax.random.fold_in(key, j), n_states), beliefs, contexts, log_pref)
        for var in parts:
            parts[var].append(np.asarray(getattr(efe, var)))
    return {var: np.stack(values, axis=2) for var, values in parts.items()}


def information_gain(q, ambiguity):
    """``H[q(o)] - ambiguity`` (q's last axis is the outcome); NumPy or xarray (outcome dim) inputs."""
    if isinstance(q, xr.DataArray):
        return -xr.apply_ufunc(xlogy, q, q).sum("outcome") - ambiguity
    return -np.sum(xlogy(q, q), axis=-1) - ambiguity


def check_decomposable(ds: xr.Dataset, source="the analysis") -> None:
    """Raise ``ValueError`` naming what is missing when ``ds`` lacks the variables of the split."""
    missing = [v for v in REQUIRED if v not in ds]
    if missing:
        raise ValueError(
            f"{source} has no {', '.join(missing)}: it was written before the approximation study "
            "(aif-cmab analyze-efe of this version writes them); run aif-cmab analyze-efe again"
        )


def decompose(ds: xr.Dataset) -> xr.Dataset:
    """The split of every term's error (module docstring) from an analysis Dataset.

    Returns a Dataset with, for each term ``t`` of :data:`TERMS`: ``t_total`` and
    ``t_belief`` over (state, arm, backend, approximation), ``t_integral`` over
    (state, arm, approximation), with ``t_total == t_belief + t_integral``.
    """
    check_decomposable(ds)
    pair = {
        "G": ds["G"],
        "risk": ds["risk"],
        "ambiguity": ds["ambiguity"],
        "info_gain": information_gain(ds["q"], ds["ambiguity"]),
    }
    on_reference = {
        "G": ds["G_refbelief"],
        "risk": ds["risk_refbelief"],
        "ambiguity": ds["ambiguity_refbelief"],
        "info_gain": information_gain(ds["q_refbelief"], ds["ambiguity_refbelief"]),
    }
    exact = {
        "G": ds["G_ref"],
        "risk": ds["risk_ref"],
        "ambiguity": ds["ambiguity_ref"],
        "info_gain": information_gain(ds["q_ref"], ds["ambiguity_ref"]),
    }
    out = {}
    for term in TERMS:
        out[f"{term}_total"] = pair[term] - exact[term]
        out[f"{term}_belief"] = pair[term] - on_reference[term]
        out[f"{term}_integral"] = on_reference[term] - exact[term]
    return xr.Dataset(out)


def decomposition_summary(ds: xr.Dataset) -> xr.Dataset:
    """Mean signed and mean absolute error per (backend, approximation), at visited and unvisited arms apart.

    ``visited`` is ``n_obs > 0`` (an unvisited arm's belief is the prior). Variables
    ``t_{total,belief,integral}`` (signed mean) and ``abs_t_...`` (mean absolute), with a
    ``visited`` dimension (False, True).
    """
    parts = decompose(ds)
    visited = ds["n_obs"] > 0
    rows = []
    for flag in (False, True):
        where = visited == flag
        summary = {}
        for name, value in parts.data_vars.items():
            masked = value.where(where)
            summary[name] = masked.mean(("state", "arm"))
            summary[f"abs_{name}"] = np.abs(masked).mean(("state", "arm"))
        rows.append(xr.Dataset(summary))
    out = xr.concat(rows, dim="visited").assign_coords(visited=[False, True])
    return out.assign(n_arms=("visited", [int((visited == flag).sum()) for flag in (False, True)]))
