"""Regret metrics on labelled results (plain array functions; the Dataset layer is in results).

Pseudo-regret at step t (the paper's eq. 2, per step):
``psi*_t - psi_{a_t, t}`` with ``psi*_t = max_k psi_{k,t}``. Realised regret:
cumulative reward of the best-fit oracle (the arm of ``psi*_t``, whose outcome
is in the shared draws) minus the policy's.
"""

import numpy as np


def pseudo_regret(psi: np.ndarray, choice: np.ndarray) -> np.ndarray:
    """``max_k psi[..., k] - psi[..., choice]``; ``psi`` (..., K), ``choice`` (...)."""
    chosen = np.take_along_axis(psi, choice[..., None], axis=-1)[..., 0]
    return psi.max(axis=-1) - chosen


def oracle_reward(psi: np.ndarray, outcomes: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Reward of the oracle (first arm of highest psi) given all arms' outcomes ``(..., K)``."""
    best = np.argmax(psi, axis=-1)
    got = np.take_along_axis(outcomes, best[..., None], axis=-1)[..., 0]
    return (got == targets).astype(float)

