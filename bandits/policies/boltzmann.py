"""Softmax (Boltzmann) exploration on each arm's mean reward.

``q(a) = softmax(mu_hat / tau)``, with ``tau`` the temperature. ``mu_hat_k``
is the hit rate of the current target at arm ``k`` (``statistics="target"``)
or the running mean of the rewards as collected (``statistics="running"``).
"""

from dataclasses import dataclass

import jax

from bandits.policies.base import DecisionView, PolicyInfo, check_statistics, mean_rewards, sample_arm, traced_hyperparameters


@traced_hyperparameters("tau")
@dataclass(frozen=True)
class Boltzmann:
    """Boltzmann exploration with temperature ``tau`` (paper: 0.1) on ``statistics`` ("target" or "running")."""

    tau: float = 0.1
    statistics: str = "target"
    uses_belief = False

    def __post_init__(self):
        check_statistics("softmax", self.statistics)
        if not 0 < self.tau < float("inf"):
            raise ValueError(f"tau must be positive and finite, got {self.tau}")

    def select(self, key, view: DecisionView):
        """Sample an arm from ``softmax(mean / tau)`` of each arm's statistic (the ``statistics`` field)."""
        probs = jax.nn.softmax(mean_rewards(view, self.statistics) / self.tau)
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
