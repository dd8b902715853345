"""Epsilon-greedy on each arm's empirical mean reward.

With probability ``epsilon`` a uniformly random arm, otherwise an arm of
highest empirical mean (ties uniformly):
``q(a) = epsilon / K + (1 - epsilon) [a in argmax] / |argmax|``.
"""

from dataclasses import dataclass

from bandits.policies.base import DecisionView, PolicyInfo, argmax_set, empirical_means, sample_arm, traced_hyperparameters


@traced_hyperparameters("epsilon")
@dataclass(frozen=True)
class EpsilonGreedy:
    """Epsilon-greedy with exploration rate ``epsilon`` (paper: 0.3)."""

    epsilon: float = 0.3
    uses_belief = False

    def __post_init__(self):
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")

    def select(self, key, view: DecisionView):
        n_arms = view.counts.shape[0]
        probs = self.epsilon / n_arms + (1.0 - self.epsilon) * argmax_set(empirical_means(view))
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
