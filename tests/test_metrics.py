"""Regret metrics on hand-computed arrays."""

import numpy as np
import pytest

from evaluation.metrics import oracle_reward, pseudo_regret


def test_pseudo_regret_by_hand():
    psi = np.array([[0.1, 0.6, 0.3], [0.5, 0.2, 0.4]])
    np.testing.assert_allclose(pseudo_regret(psi, np.array([2, 0])), [0.3, 0.0])


def test_oracle_reward_reads_the_outcome_at_the_best_arm():
    psi = np.array([[0.1, 0.6, 0.3], [0.5, 0.2, 0.4]])
    outcomes = np.array([[4, 4, 1], [0, 4, 4]])
    np.testing.assert_array_equal(oracle_reward(psi, outcomes, np.array([4, 4])), [1.0, 0.0])


def test_stuck_runs_by_hand():
    from evaluation.metrics import stuck_runs

    steps = 8  # windows of 2 steps
    learnt = [0.4, 0.4, 0.3, 0.2, 0.1, 0.1, 0.1, 0.1]  # late rate 0.1 <= 0.5 * 0.4
    still = [0.4, 0.4, 0.4, 0.4, 0.4, 0.3, 0.3, 0.3]  # late rate 0.3 > 0.2
    oracle = [0.0] * steps
    np.testing.assert_array_equal(stuck_runs(np.array([learnt, still, oracle])), [False, True, False])


def test_paired_difference_by_hand():
    from evaluation.metrics import paired_difference

    mean, se = paired_difference([3.0, 5.0, 7.0], [1.0, 2.0, 3.0])  # differences 2, 3, 4
    assert mean == pytest.approx(3.0) and se == pytest.approx(1.0 / np.sqrt(3))
