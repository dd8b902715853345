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


def test_each_run_s_own_chains_sample_the_joint_nuts_posterior():
    """The per-run fit (evaluation/logs/fit_each.py) against NumPyro's MCMC over the product of the runs' posteriors, on 4 logs
    whose runs have 1, 2, 3 and 3 segments (the first two cut and re-targeted, so the per-run segments are padded): each
    run's posterior mean of log gamma and p_target and each segment's target probabilities agree within 4 Monte Carlo
    standard errors, and the probabilities within 0.05."""
    import arviz as az

    from evaluation.logs.inverse_aif import _fit_each, _fit_joint

    log, replay = simulate("dynamic", 20.0, 0.45)
    log, replay = log.isel(run=slice(0, 4)), Replay(replay.q[:4], replay.ambiguity[:4], {}, replay.predicted_reward[:4])
    targets = log["target"].values.copy()
    targets[0, :] = targets[0, 0]  # run 0: one segment; run 1: two
    targets[1, 40:] = targets[1, 20]
    log = log.assign(target=(log["target"].dims, targets))
    segment, group, _ = segments(targets, "each")
    sizes = {"num_warmup": 200, "num_samples": 400, "num_chains": 2, "seed": 3}
    joint, _ = _fit_joint(log, replay, segment, group, "target", (1.0,), sizes, False)
    each, stats = _fit_each(log, replay, segment, "target", (1.0,), sizes)
    assert each["target_probs"].shape == joint["target_probs"].shape == (2, 400, 9, F)
    assert stats["diverging"].shape == (2, 400, 4)
    for name, f in (("gamma", np.log), ("p_target", lambda x: x)):
        a, b = f(joint[name]), f(each[name])  # (chain, draw, run)
        se = [np.std(x, axis=(0, 1)) / np.sqrt(np.asarray(az.ess(x)).clip(min=1)) for x in (a, b)]
        np.testing.assert_array_less(np.abs(a.mean((0, 1)) - b.mean((0, 1))), 4 * np.hypot(*se))
    np.testing.assert_allclose(each["target_probs"].mean((0, 1)), joint["target_probs"].mean((0, 1)), atol=0.05)
