"""UCB1 on each arm's mean reward.

.. math::

    a_t = \\arg\\max_k \\; \\hat\\mu_k + c \\sqrt{\\ln t / n_k},

with ``t`` the number of decisions so far (at least 1) and arms never chosen
first (score ``+inf``). Ties are broken uniformly at random. ``mu_hat_k`` is
the hit rate of the current target at arm ``k`` (``statistics="target"``) or
the running mean of the rewards as collected (``statistics="running"``).
"""

from dataclasses import dataclass

import jax.numpy as jnp

from bandits.policies.base import (
    DecisionView,
    PolicyInfo,
    argmax_set,
    check_statistics,
    mean_rewards,
    sample_arm,
    traced_hyperparameters,
)


@traced_hyperparameters("c")
@dataclass(frozen=True)
class UCB:
    """Upper confidence bound with exploration weight ``c`` (paper: 0.8) on ``statistics`` ("target" or "running")."""

    c: float = 0.8
    statistics: str = "target"
    uses_belief = False

    def __post_init__(self):
        check_statistics("ucb", self.statistics)
        if not 0 <= self.c < float("inf"):
            raise ValueError(f"c must be non-negative and finite, got {self.c}")

    def select(self, key, view: DecisionView):
        """Choose the arm of highest ``mean + c sqrt(log t / n)`` (an unvisited arm first)."""
        t = jnp.maximum(view.step, 1).astype(view.reward_sums.dtype)
        bonus = self.c * jnp.sqrt(jnp.log(t) / jnp.maximum(view.counts, 1))
        score = jnp.where(view.counts > 0, mean_rewards(view, self.statistics) + bonus, jnp.inf)
        probs = argmax_set(score)
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
