"""Bayes-UCB (Kaufmann, Cappe and Garivier 2012) on the arm beliefs.

At decision ``t`` (1 for the first) of a horizon ``T``, choose

.. math::

    a_t = \\arg\\max_k \\; Q\\Big(1 - \\frac{1}{t (\\log T)^c},\\; \\psi_k\\Big),

the upper quantile of the posterior of arm ``k``'s hit probability ``psi_k =
p(f_p | theta_k, x_k)`` of the current target. Kaufmann et al. prove their
bound for ``c >= 5`` and recommend ``c = 0`` in practice (the default). At
``t = 1`` the level is 0, every arm's quantile is 0 and the first choice is
uniform. Ties are broken uniformly at random.

How the quantile is estimated depends on the belief:

- a Gaussian belief (the Laplace and variational back-ends): by conditional
  Monte Carlo (:mod:`inference.conditional_quantile`). ``n_samples`` joint
  draws of the arms' logits (:func:`inference.predictive.arms_logit_draws`)
  each give a normal distribution of the target's logit given the others, and
  the quantile is that of their mixture. Unlike the empirical quantile of
  ``n_samples`` draws of ``psi_k``, it resolves a level ``1 - 1/t`` with every
  draw, not only the top ``n_samples / t``. On beliefs of the paper's
  experiment (docs/design.md, section 3) its 128 draws give the reference
  quantile (2^19 draws) with an error of 0.008-0.010 at levels 0.99-0.9933
  against 0.036-0.038 for the empirical quantile of 1024 draws, and 0.006
  against 0.003 at level 0.5 (t = 2); an experiment (100 runs x 150 steps)
  runs in a fifth of the time (6 s against 29 s);
- a draws belief (NUTS, SMC, any model's latent draws): the empirical quantile
  of the back-end's own draws of ``psi_k``, all of them (resampling them would
  only add noise); ``n_samples`` is not used.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
from jax import Array

from bandits.policies.base import DecisionView, PolicyInfo, argmax_set, sample_arm, traced_hyperparameters
from inference.belief import is_draws
from inference.conditional_quantile import conditional_quantile
from inference.predictive import arms_logit_draws, draws_logits


def quantile_level(step: Array, horizon: Array, c) -> Array:
    """``1 - 1 / (t (log T)^c)`` with ``t = step + 1`` (``log T`` floored at ``log 2``), clipped to [0, 1]."""
    t = (step + 1).astype(jnp.result_type(float))
    log_t = jnp.log(jnp.maximum(horizon, 2).astype(t.dtype))
    return jnp.clip(1.0 - 1.0 / (t * log_t**c), 0.0, 1.0)


def upper_quantiles(key: Array, view: DecisionView, level: Array, n_samples: int) -> Array:
    """The ``level``-quantile of each arm's hit probability ``psi_k``: ``(K,)`` (module docstring)."""
    if is_draws(view.belief):
        psi = jax.vmap(lambda b, x: jax.nn.softmax(draws_logits(b, x), axis=-1)[:, view.target])(view.belief, view.contexts)
        return jnp.quantile(psi, level, axis=-1)
    logits, draws = arms_logit_draws(key, view.belief, view.contexts, n_samples)
    return jax.vmap(conditional_quantile, (0, 1, None, None))(logits, draws, view.target, level)


@traced_hyperparameters("c")
@dataclass(frozen=True)
class BayesUCB:
    """Bayes-UCB with quantile exponent ``c`` (default 0); ``n_samples`` logit draws per arm on a Gaussian belief."""

    c: float = 0.0
    n_samples: int = 128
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
