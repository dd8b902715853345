"""Stage 5, agreement: the EFE grid's error, rank and choice agreement and the action KL against the reference."""

import jax
import jax.numpy as jnp
import numpy as np
from scipy.stats import spearmanr


def action_kl(g_ref: np.ndarray, g: np.ndarray, gamma: float) -> np.ndarray:
    """``KL(softmax(-gamma G_ref) || softmax(-gamma G))`` over the last axis (arms)."""
    lp = jax.nn.log_softmax(-gamma * jnp.asarray(g_ref), axis=-1)
    lq = jax.nn.log_softmax(-gamma * jnp.asarray(g), axis=-1)
    return np.asarray(jnp.sum(jnp.exp(lp) * (lp - lq), axis=-1))


def agreement_metrics(G: np.ndarray, G_ref: np.ndarray, gamma: float) -> dict:
    """Stage 5, metrics: relative EFE error, choice and rank agreement and the action KL against the reference.

    ``G`` is (S, K, backend, approximation), ``G_ref`` (S, K). Returns the four
    arrays: ``relative_error`` (S, K, b, a) and the others (S, b, a).
    """
    n_states, _, n_b, n_a = G.shape
    rel = (G - G_ref[..., None, None]) / np.abs(G_ref)[..., None, None]
    agree = np.argmin(G, axis=1) == np.argmin(G_ref, axis=1)[:, None, None]
    rank = np.full((n_states, n_b, n_a), np.nan)
    for s in range(n_states):
        for i in range(n_b):
            for j in range(n_a):
                rank[s, i, j] = spearmanr(G[s, :, i, j], G_ref[s]).statistic
    kl = action_kl(np.moveaxis(G_ref[..., None, None] * np.ones(G.shape), 1, -1), np.moveaxis(G, 1, -1), gamma)
    return {"relative_error": rel, "choice_agreement": agree.astype(float), "rank_agreement": rank, "action_kl": kl}
