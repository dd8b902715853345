"""Bayes-UCB (Kaufmann, Cappe and Garivier 2012) on the arm beliefs.

At decision ``t`` (1 for the first) of a horizon ``T``, choose

.. math::

    a_t = \\arg\\max_k \\; Q\\Big(1 - \\frac{1}{t (\\log T)^c},\\; \\psi_k\\Big),

the upper quantile of the posterior of arm ``k``'s hit probability ``psi_k =
p(f_p | theta_k, x_k)`` of the current target. Kaufmann et al. prove their
bound for ``c >= 5`` and recommend ``c = 0`` in practice (the default). The
quantile is the empirical one of ``n_samples`` posterior draws of ``psi_k``
(the shared predictive interface, so every back-end serves; for a Gaussian
belief the arms' draws share normal rows, shifted per arm, see
``inference.predictive.arms_outcome_probs``); it cannot
resolve levels above ``1 - 1/n_samples``, so ``n_samples`` should exceed the
horizon. At ``t = 1`` the level is 0 (the least draw). Ties are broken
uniformly at random.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from jax import Array

from bandits.policies.base import DecisionView, PolicyInfo, argmax_set, sample_arm, target_probability_draws, traced_hyperparameters


def quantile_level(step: Array, horizon: Array, c) -> Array:
    """``1 - 1 / (t (log T)^c)`` with ``t = step + 1`` (``log T`` floored at ``log 2``), clipped to [0, 1]."""
    t = (step + 1).astype(jnp.result_type(float))
    log_t = jnp.log(jnp.maximum(horizon, 2).astype(t.dtype))
    return jnp.clip(1.0 - 1.0 / (t * log_t**c), 0.0, 1.0)


def upper_quantiles(key: Array, view: DecisionView, level: Array, n_samples: int) -> Array:
    """Empirical ``level``-quantile of each arm's hit probability: ``(K,)``."""
    return jnp.quantile(target_probability_draws(key, view, n_samples), level, axis=0)


@traced_hyperparameters("c")
@dataclass(frozen=True)
class BayesUCB:
    """Bayes-UCB with quantile exponent ``c`` (default 0) from ``n_samples`` posterior draws per arm."""

    c: float = 0.0
    n_samples: int = 1024
    uses_belief = True

    def __post_init__(self):
        if not 0 <= self.c < float("inf"):
            raise ValueError(f"bayes-ucb: c must be non-negative and finite, got {self.c}")
        if int(self.n_samples) < 2:
            raise ValueError(f"bayes-ucb: n_samples must be at least 2, got {self.n_samples}")

    def select(self, key, view: DecisionView):
        """Choose the arm with the highest posterior quantile of psi_k at level ``1 - 1/(t (log T)^c)`` (ties at random)."""
        key_draw, key_tie = jax.random.split(key)
        level = quantile_level(view.step, view.horizon, self.c)
        probs = argmax_set(upper_quantiles(key_draw, view, level, int(self.n_samples)))
        return sample_arm(key_tie, probs), PolicyInfo.without_efe(probs)
