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



def stuck_runs(regret: np.ndarray, fraction: float = 0.25, ratio: float = 0.5) -> np.ndarray:
    """Which runs are stuck in a local minimum or still exploring at the end.

    Rule: with ``r_early`` and ``r_late`` the mean per-step pseudo-regret over
    the first and the last ``fraction`` of the steps, a run is stuck (or still
    exploring) when ``r_late > ratio * r_early``: it has not cut its regret
    rate by at least ``1 / ratio`` (half, by default) since the start. A run
    without regret in either window (the oracle) is not stuck.

    Parameters
    ----------
    regret : ndarray, (..., run, step)
        Per-step pseudo-regret.

    Returns
    -------
    ndarray of bool, (..., run)
    """
    n = regret.shape[-1]
    w = max(1, int(round(fraction * n)))
    early = regret[..., :w].mean(axis=-1)
    late = regret[..., n - w :].mean(axis=-1)
    return (late > ratio * early) & (late > 0)


def paired_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Mean and standard error of ``a - b`` over paired runs (common random numbers make runs pairs)."""
    d = np.asarray(a, float) - np.asarray(b, float)
    return float(d.mean()), float(d.std(ddof=1) / np.sqrt(d.size)) if d.size > 1 else float("nan")
