r"""Calibration of each back-end's belief against the reference posterior.

For one (state, arm), with reference draws :math:`\theta^\star_s` and a
back-end's belief :math:`q_b(\theta)` (a Gaussian or draws):

- **sd ratio** of the coefficients, :math:`\exp \overline{\log(\mathrm{sd}_b / \mathrm{sd}^\star)}`
  over the D coordinates (1 is calibrated, below 1 over-confident), and the
  same for the F logits :math:`z = \tilde x^\top \Theta` at the context the
  arm shows;
- **coverage**: the mass :math:`q_b` puts in the reference's central 50 % and
  90 % intervals of each coordinate, averaged over coordinates (0.5 and 0.9
  when calibrated; more when too wide);
- **predictive distance** :math:`\mathrm{TV}(q_{b,a}(o), q^\star(o)) = \tfrac12 \sum_o |q_{b,a}(o) - q^\star(o)|`
  per pair, and the **mass on unseen labels**, :math:`\sum_{o \notin \text{history}} q(o)`,
  of each pair and of the reference.

The coefficient measures need the beliefs themselves (computed during the
analysis, :func:`belief_calibration`); the predictive ones read only the
analysis file (:func:`predictive_calibration`).
"""

import jax
import jax.numpy as jnp
import numpy as np
import xarray as xr
from jax.scipy.stats import norm

from inference.belief import SampleBelief, is_draws
from inference.predictive import draws_logits, logit_gaussian

#: The central intervals whose coverage is measured.
LEVELS = (0.5, 0.9)

#: Names of the coefficient measures, in the order of :func:`belief_calibration`'s output.
COEFFICIENT_MEASURES = ("sd_ratio_coef", "sd_ratio_logit", "coverage_50", "coverage_90")


def _arm_calibration(belief, reference, context):
    ref_sd = jnp.std(reference, axis=0, ddof=1)
    ref_logits = draws_logits(SampleBelief(reference), context)
    ref_logit_sd = jnp.std(ref_logits, axis=0, ddof=1)
    if is_draws(belief):
        sd = jnp.std(belief.draws, axis=0, ddof=1)
        logit_sd = jnp.std(draws_logits(belief, context), axis=0, ddof=1)
    else:
        sd = jnp.sqrt(jnp.diagonal(belief.cov))
        chol = logit_gaussian(belief, context).chol
        logit_sd = jnp.sqrt(jnp.sum(chol**2, axis=-1))
    out = [jnp.exp(jnp.mean(jnp.log(sd / ref_sd))), jnp.exp(jnp.mean(jnp.log(logit_sd / ref_logit_sd)))]
    for level in LEVELS:
        lo, hi = jnp.quantile(reference, jnp.array([(1 - level) / 2, (1 + level) / 2]), axis=0)
        if is_draws(belief):
            inside = jnp.mean((belief.draws >= lo) & (belief.draws <= hi), axis=0)
        else:
            mean = belief.mean
            inside = norm.cdf((hi - mean) / sd) - norm.cdf((lo - mean) / sd)
        out.append(jnp.mean(inside))
    return jnp.stack(out)


def belief_calibration(beliefs, reference_draws, contexts) -> dict:
    """The coefficient measures of one back-end's beliefs on every (state, arm).

    Parameters
    ----------
    beliefs : GaussianBelief (mean (S, K, D), cov (S, K, D, D)) or SampleBelief (draws (S, K, M, D))
        in the reference's coordinates.
    reference_draws : (S, K, chains, draws, D) or (S, K, N, D)
    contexts : (S, K, C)

    Returns
    -------
    dict of :data:`COEFFICIENT_MEASURES` -> (S, K) arrays.
    """
    ref = jnp.reshape(reference_draws, reference_draws.shape[:2] + (-1, reference_draws.shape[-1]))
    values = jax.jit(jax.vmap(jax.vmap(_arm_calibration)))(beliefs, ref, contexts)
    return {name: np.asarray(values[..., i]) for i, name in enumerate(COEFFICIENT_MEASURES)}


def seen_labels(ds: xr.Dataset) -> xr.DataArray:
    """Whether each label was observed at the arm before the state: (state, arm, outcome) bool."""
    observed = ds["history_observed"].where(ds["history_mask"] > 0)
    labels = xr.DataArray(np.arange(ds.sizes["outcome"]), dims="outcome", coords={"outcome": ds["outcome"]})
    return (observed == labels).any("row")


def predictive_calibration(ds: xr.Dataset) -> xr.Dataset:
    """Predictive distance of every pair and the mass on unseen labels, from an analysis file's arrays.

    Returns ``predictive_tv`` and ``unseen_mass`` over (state, arm, backend,
    approximation), and ``unseen_mass_ref`` over (state, arm).
    """
    unseen = ~seen_labels(ds)
    return xr.Dataset(
        {
            "predictive_tv": 0.5 * np.abs(ds["q"] - ds["q_ref"]).sum("outcome"),
            "unseen_mass": ds["q"].where(unseen, 0.0).sum("outcome"),
            "unseen_mass_ref": ds["q_ref"].where(unseen, 0.0).sum("outcome"),
        }
    )
