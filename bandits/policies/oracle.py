"""The best-fit oracle: knows ``Theta*`` and picks ``argmax_k p(f_p | Theta*_k, x_k)``.

Its pseudo-regret is zero by definition; it sets the reference of the
realised regret. It reads ``view.true_psi``, which only a simulation provides.
"""

from dataclasses import dataclass

from bandits.policies.base import DecisionView, PolicyInfo, argmax_set, sample_arm, traced_hyperparameters


@traced_hyperparameters()
@dataclass(frozen=True)
class Oracle:
    """Best-fit optimal selection (needs the simulator's ``true_psi``)."""

    uses_belief = False
    uses_truth = True

    def select(self, key, view: DecisionView):
        """Choose among the arms of highest true psi (``view.true_psi``)."""
        probs = argmax_set(view.true_psi)
        return sample_arm(key, probs), PolicyInfo.without_efe(probs)
