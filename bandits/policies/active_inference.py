"""Active inference: sample the arm from ``q(a) = softmax(-gamma G(a))``.

The paper's eqs. 7-8, with ``G`` the expected free energy of each arm at its
context (:func:`bandits.efe.expected_free_energy`); ``gamma`` is the precision.
"""

from dataclasses import dataclass

import jax
import jax.numpy as jnp

from bandits.efe import METHODS, laplace_efe, mc_efe
from bandits.policies.base import DecisionView, PolicyInfo, sample_arm


@dataclass(frozen=True)
class ActiveInference:
    """Active-inference arm selection.

    Parameters
    ----------
    gamma : float
        Precision of the action distribution (paper: 30).
    method : {"laplace", "mc"}
        EFE approximation.
    n_samples : int
        Logit draws per arm when ``method="mc"``.
    """

    gamma: float = 30.0
    method: str = "laplace"
    n_samples: int = 1024
    uses_belief = True

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"unknown EFE method {self.method!r}; choose one of {', '.join(METHODS)}")
        if not self.gamma > 0:
            raise ValueError(f"gamma must be positive, got {self.gamma}")
        if self.n_samples <= 0:
            raise ValueError(f"n_samples must be positive, got {self.n_samples}")

    def select(self, key, view: DecisionView):
        key_efe, key_arm = jax.random.split(key)
        log_pref = jnp.log(view.preference)
        if self.method == "laplace":
            efe = jax.vmap(lambda b, x: laplace_efe(b, x, log_pref))(view.belief, view.contexts)
        else:
            keys = jax.random.split(key_efe, view.contexts.shape[0])
            efe = jax.vmap(lambda k, b, x: mc_efe(k, b, x, log_pref, self.n_samples))(keys, view.belief, view.contexts)
        probs = jax.nn.softmax(-self.gamma * efe.G)
        return sample_arm(key_arm, probs), PolicyInfo(probs, efe.G, efe.risk, efe.ambiguity)
