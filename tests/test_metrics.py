"""Regret metrics on hand-computed arrays."""

import numpy as np

from evaluation.metrics import oracle_reward, pseudo_regret


def test_pseudo_regret_by_hand():
    psi = np.array([[0.1, 0.6, 0.3], [0.5, 0.2, 0.4]])
    np.testing.assert_allclose(pseudo_regret(psi, np.array([2, 0])), [0.3, 0.0])


def test_oracle_reward_reads_the_outcome_at_the_best_arm():
    psi = np.array([[0.1, 0.6, 0.3], [0.5, 0.2, 0.4]])
    outcomes = np.array([[4, 4, 1], [0, 4, 4]])
    np.testing.assert_array_equal(oracle_reward(psi, outcomes, np.array([4, 4])), [1.0, 0.0])
