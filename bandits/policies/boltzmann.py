"""Softmax (Boltzmann) exploration on each arm's empirical mean reward.

``q(a) = softmax(mu_hat / tau)``, with ``tau`` the temperature.
"""

from dataclasses import dataclass

import jax

from bandits.policies.base import DecisionView, PolicyInfo, empirical_means, sample_arm, traced_hyperparameters


@traced_hyperparameters("tau")
@dataclass(frozen=True)
class Boltzmann:
    """Boltzmann exploration with temperature ``tau`` (paper: 0.1)."""

    tau: float = 0.1
    uses_belief = False

    def __post_init__(self):
        if not self.tau > 0:
            raise ValueError(f"tau must be positive, got {self.tau}")

    def select(self, key, view: DecisionView):
        probs = jax.nn.softmax(empirical_means(view) / self.tau)
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
