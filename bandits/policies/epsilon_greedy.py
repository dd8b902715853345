"""Epsilon-greedy on each arm's mean reward.

With probability ``epsilon`` a uniformly random arm, otherwise an arm of
highest mean reward ``mu_hat_k`` (ties uniformly):
``q(a) = epsilon / K + (1 - epsilon) [a in argmax] / |argmax|``.
``mu_hat_k`` is the hit rate of the current target at arm ``k`` (from the
label counts, ``statistics="target"``) or the running mean of the rewards as
collected (``statistics="running"``, blind to a change of target).
"""

from dataclasses import dataclass

from bandits.policies.base import (
    DecisionView,
    PolicyInfo,
    argmax_set,
    check_statistics,
    mean_rewards,
    sample_arm,
    traced_hyperparameters,
)


@traced_hyperparameters("epsilon")
@dataclass(frozen=True)
class EpsilonGreedy:
    """Epsilon-greedy with exploration rate ``epsilon`` (paper: 0.3) on ``statistics`` ("target" or "running")."""

    epsilon: float = 0.3
    statistics: str = "target"
    uses_belief = False

    def __post_init__(self):
        check_statistics("egreedy", self.statistics)
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")

    def select(self, key, view: DecisionView):
        """With probability epsilon a uniform arm, otherwise the best arm by its statistic (ties at random)."""
        n_arms = view.counts.shape[0]
        probs = self.epsilon / n_arms + (1.0 - self.epsilon) * argmax_set(mean_rewards(view, self.statistics))
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
