"""Active inference: sample the arm from ``q(a) = softmax(-gamma G(a))``.

The paper's eqs. 7-8, with ``G`` the expected free energy of each arm at its
context (:func:`bandits.efe.expected_free_energy`); ``gamma`` is the precision.
"""

from dataclasses import dataclass, field

import jax
import jax.numpy as jnp

from bandits.efe import all_arms_efe
from bandits.policies.base import DecisionView, PolicyInfo, sample_arm, traced_hyperparameters
from inference.outcome_integrals import APPROXIMATIONS, OutcomeIntegrals, get_integrals, sample_count


@traced_hyperparameters("gamma")
@dataclass(frozen=True)
class ActiveInference:
    """Active-inference arm selection.

    Parameters
    ----------
    gamma : float
        Precision of the action distribution (paper: 30).
    method : str
        EFE approximation, one of :data:`inference.outcome_integrals.APPROXIMATIONS`: ``laplace``
        (the paper's), ``mc``, ``unscented``, ``probit``, ``laplace-bridge``.
    n_samples : int
        Logit draws per arm when ``method="mc"`` (a sample belief uses its own draws).

    Attributes
    ----------
    integrals : OutcomeIntegrals
        The approximation, built once from ``method`` (and ``n_samples`` where
        it takes it) when the policy is made; ``select`` only calls it.
    """

    gamma: float = 30.0
    method: str = "laplace"
    n_samples: int = 1024
    integrals: OutcomeIntegrals = field(init=False, repr=False, compare=False)
    uses_belief = True

    def __post_init__(self):
        if self.method not in APPROXIMATIONS:
            raise ValueError(f"unknown EFE approximation {self.method!r}; choose one of {', '.join(APPROXIMATIONS)}")
        if not 0 < self.gamma < float("inf"):
            raise ValueError(f"gamma must be positive and finite, got {self.gamma}")
        if self.n_samples <= 0:
            raise ValueError(f"n_samples must be positive, got {self.n_samples}")
        object.__setattr__(self, "integrals", get_integrals(self.method, **sample_count(self.method, self.n_samples)))

    def select(self, key, view: DecisionView):
        """Sample an arm from ``softmax(-gamma G)``, ``G`` the EFE of every arm under :attr:`integrals`; info holds G, risk, ambiguity."""
        key_efe, key_arm = jax.random.split(key)
        efe = all_arms_efe(self.integrals, key_efe, view.belief, view.contexts, jnp.log(view.preference))
        probs = jax.nn.softmax(-self.gamma * efe.G)
        return sample_arm(key_arm, probs), PolicyInfo(probs, efe.G, efe.risk, efe.ambiguity)
