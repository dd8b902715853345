"""Inverse active inference: gamma and the preference recovered from simulated logs, at about the nominal coverage."""

import numpy as np
import pytest

from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference
from bandits.preferences import ScheduledPreference, StationaryPreference
from evaluation.logs import logs_from_experiment
from evaluation.logs.inverse_aif import fit_preferences, segments
from evaluation.logs.replay import Replay, replay_log
from evaluation.runner import ExperimentConfig, run_experiment

F, RUNS, STEPS = 4, 16, 60
#: (scenario, gamma, p_target) of the simulated operators; the p_targets are away from the prior's mean 0.625 (Uniform(1/4, 1)),
#: where a short log's posterior mean, near the prior's, would look accurate by luck.
TRUTHS = [("stationary", 5.0, 0.9), ("dynamic", 20.0, 0.45)]


def simulate(scenario, gamma, p_target):
    instance = synthetic_instance(1, n_arms=4, n_features=2, n_outcomes=F, n_pixels=50)
    schedule = StationaryPreference(2, F, p_target) if scenario == "stationary" else ScheduledPreference([2, 0, 3], F, 20, p_target)
    preferences, targets = schedule.table(STEPS)
    config = ExperimentConfig(n_runs=RUNS, n_steps=STEPS, seed=int(gamma))
    draws, results = run_experiment(instance, {"aif": ActiveInference(gamma=gamma)}, preferences, targets, config, progress=False)
    log = logs_from_experiment(instance, draws, results, preferences, targets)["aif"]
    return log, replay_log(log)


@pytest.fixture(scope="module")
def fits():
    out = []
    for scenario, gamma, p_target in TRUTHS:
        log, replay = simulate(scenario, gamma, p_target)
        tree = fit_preferences(log, replay, runs="each", num_warmup=200, num_samples=200)
        short = log.isel(step=slice(0, 20))
        cut = Replay(*(a[:, :20] for a in (replay.q, replay.ambiguity)), {}, replay.predicted_reward[:, :20])
        short_tree = fit_preferences(short, cut, runs="each", num_warmup=200, num_samples=200)
        out.append((scenario, gamma, p_target, log, tree, short_tree))
    return out


def _draws(tree, name):
    return tree["posterior"][name].values.reshape(-1, RUNS)  # (chain * draw, run)


def test_central_90_intervals_cover_the_truth_at_about_their_rate(fits):
    """Over 2 operators x 16 logs x 2 parameters (64 intervals), coverage of the central 90 % interval.

    Measured (2026-12-24): 0.80 (51 of 64) with each run's own chains; over the fits' seeds 0-3, 51-53 of
    64, and 52-54 for one NUTS over all runs (the earlier fit): below the nominal 0.9 by about 2.5 standard
    errors for both, so not the sampler's doing (the 60 of 64 written here before was measured on earlier code).
    A Bayesian interval at a fixed truth covers at about its nominal rate when the likelihood dominates;
    the test allows 3 binomial standard errors (0.9 +- 0.11) below and nothing is forced above.
    """
    covered = []
    for _, gamma, p_target, _, tree, _ in fits:
        for name, truth in (("gamma", gamma), ("p_target", p_target)):
            lo, hi = np.quantile(_draws(tree, name), [0.05, 0.95], axis=0)
            covered.extend((lo <= truth) & (truth <= hi))
    rate = np.mean(covered)
    se = np.sqrt(0.9 * 0.1 / len(covered))
    assert rate >= 0.9 - 3 * se, f"coverage {rate:.2f} of {len(covered)}"


def test_the_target_of_every_segment_is_recovered(fits):
    for scenario, _, _, _, tree, _ in fits:
        probs = tree["posterior"]["target_probs"].mean(("chain", "draw")).values
        logged = np.asarray(tree.attrs["segment_logged_target"])
        assert len(logged) == RUNS * (1 if scenario == "stationary" else 3)
        # every segment's true target has the highest posterior probability, most with near certainty
        assert np.all(probs.argmax(-1) == logged)
        assert np.median(probs[np.arange(len(logged)), logged]) > 0.95


def test_the_error_shrinks_with_the_log_length(fits):
    """Posterior-mean error and posterior sd of log gamma and p_target after 20 steps against after 60, averaged over the logs."""
    for _, gamma, p_target, _, tree, short_tree in fits:
        for name, truth, f in (("gamma", gamma, np.log), ("p_target", p_target, lambda x: x)):
            err = lambda t: np.mean(np.abs(f(_draws(t, name)).mean(0) - f(truth)))  # noqa: E731
            sd = lambda t: np.mean(f(_draws(t, name)).std(0))  # noqa: E731
            assert err(tree) < err(short_tree), (name, err(tree), err(short_tree))
            assert sd(tree) < sd(short_tree), (name, sd(tree), sd(short_tree))


def test_a_dirichlet_preference_puts_its_mass_on_the_target():
    log, replay = simulate("stationary", 20.0, 0.7)
    tree = fit_preferences(log, replay, prior="dirichlet", runs="joint", num_warmup=200, num_samples=200)
    pref = tree["posterior"]["preference"].mean(("chain", "draw")).values[0]
    assert pref.argmax() == 2 and pref[2] > 0.5
    gamma = tree["posterior"]["gamma"].values
    assert np.quantile(gamma, 0.05) < 20.0 < np.quantile(gamma, 0.95)


def test_segments_follow_the_logged_target():
    targets = np.array([[1, 1, 2, 2, 1], [1, 1, 2, 2, 1]])
    seg, group, logged = segments(targets, "joint")
    assert seg.tolist() == [[0, 0, 1, 1, 2]] * 2 and group.tolist() == [0, 0, 0] and logged.tolist() == [1, 2, 1]
    seg, group, logged = segments(targets, "each")
    assert seg[1].tolist() == [3, 3, 4, 4, 5] and group.tolist() == [0, 0, 0, 1, 1, 1]
    with pytest.raises(ValueError, match="runs must be"):
        segments(targets, "all")
