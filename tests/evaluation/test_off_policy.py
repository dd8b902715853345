"""Off-policy evaluation: IPS, SNIPS and DR against the truth the simulator knows; support failures said."""

import numpy as np
import pytest

from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference, Boltzmann, EpsilonGreedy, ThompsonSampling
from bandits.preferences import StationaryPreference
from evaluation.logs import logs_from_experiment, make_log
from evaluation.logs.off_policy import evaluate_policy, evaluation_dataset
from evaluation.logs.replay import replay_log
from evaluation.runner import ExperimentConfig, run_experiment

RUNS, STEPS, F = 30, 40, 4
TARGETS = {"aif30": ActiveInference(gamma=30.0), "softmax": Boltzmann(), "ts": ThompsonSampling()}


@pytest.fixture(scope="module")
def simulated():
    """One experiment: two behaviour policies and the targets on the same draws, 30 runs x 40 steps."""
    instance = synthetic_instance(1, n_arms=4, n_features=2, n_outcomes=F, n_pixels=50)
    preferences, targets = StationaryPreference(2, F).table(STEPS)
    behaviours = {"aif5": ActiveInference(gamma=5.0), "egreedy.5": EpsilonGreedy(epsilon=0.5)}
    config = ExperimentConfig(n_runs=RUNS, n_steps=STEPS)
    draws, results = run_experiment(instance, {**behaviours, **TARGETS}, preferences, targets, config, progress=False)
    logs = logs_from_experiment(instance, draws, results, preferences, targets)
    replays = {b: replay_log(logs[b], policies=TARGETS, n_policy_draws=128) for b in behaviours}
    return logs, replays, results


@pytest.mark.parametrize("behaviour", ["aif5", "egreedy.5"])
def test_ips_snips_and_dr_are_unbiased_and_cover_at_their_rate(simulated, behaviour):
    """Each run is one log: per log the estimate against the per-decision truth from every site's outcome.

    Over 30 logs x 3 targets the mean error of IPS and DR is within 3 standard
    errors of zero (their unbiasedness given the draws), and their 95 %
    intervals cover the truth in at least 80 % of the 90 (3 binomial se below 0.95).
    """
    logs, replays, _ = simulated
    log, replay = logs[behaviour], replays[behaviour]
    for estimator in ("ips", "snips", "dr"):
        errors, covered = [], []
        for name in TARGETS:
            for r in range(RUNS):
                ev = evaluate_policy(log.isel(run=[r]), replay.policy_probs[name][r : r + 1], replay.predicted_reward[r : r + 1])
                est = ev.estimates[estimator]
                errors.append(est.value - ev.truth)
                covered.append(abs(est.value - ev.truth) <= 1.96 * est.se)
        errors = np.asarray(errors)
        if estimator != "snips":  # SNIPS is biased O(1/N)
            assert abs(errors.mean()) < 3 * errors.std(ddof=1) / np.sqrt(errors.size), (estimator, errors.mean())
        assert np.mean(covered) >= 0.95 - 3 * np.sqrt(0.95 * 0.05 / len(covered)), (estimator, np.mean(covered))


def test_the_whole_log_estimate_is_close_to_the_truth(simulated):
    logs, replays, _ = simulated
    for behaviour in replays:
        for name in TARGETS:
            ev = evaluate_policy(logs[behaviour], replays[behaviour].policy_probs[name], replays[behaviour].predicted_reward)
            for estimator in ("ips", "snips", "dr"):
                est = ev.estimates[estimator]
                assert abs(est.value - ev.truth) < 4 * est.se + 1e-9, (behaviour, name, estimator, est, ev.truth)


def test_the_replayed_target_probabilities_are_the_policies_own(simulated):
    """On a log of aif (gamma 5), the replay's aif (gamma 30) at the logged histories; TS by counting its choices."""
    logs, replays, results = simulated
    replay = replays["aif5"]
    np.testing.assert_allclose(replay.policy_probs["aif30"].sum(-1), 1.0, atol=1e-12)
    # gamma only rescales the EFE: softmax(-30 G) from the behaviour's own recorded G
    G = results["aif5"].info.efe
    expected = np.exp(-30 * (G - G.min(-1, keepdims=True)))
    np.testing.assert_allclose(replay.policy_probs["aif30"], expected / expected.sum(-1, keepdims=True), atol=1e-10)
    ts = replay.policy_probs["ts"]
    assert np.all(ts * 128 == np.round(ts * 128)) and np.allclose(ts.sum(-1), 1.0)


def test_the_pdis_weights_of_a_long_log_degenerate_and_it_is_said(simulated):
    logs, replays, _ = simulated
    ev = evaluate_policy(logs["aif5"], replays["aif5"].policy_probs["aif30"], replays["aif5"].predicted_reward)
    assert ev.trajectory_ess < 5 and any("PDIS" in w for w in ev.warnings)


def test_a_target_where_the_behaviour_never_goes_is_flagged():
    """A behaviour that never picks site 1 (propensity 0) and a target that always would: no support, said."""
    rng = np.random.default_rng(0)
    n_runs, n_steps, n_arms = 2, 50, 3
    prop = np.tile([0.5, 0.0, 0.5], (n_runs, n_steps, 1))
    choice = rng.choice([0, 2], size=(n_runs, n_steps))
    log = make_log(
        rng.normal(size=(n_runs, n_steps, n_arms, 2)),
        choice,
        rng.integers(0, 3, size=(n_runs, n_steps)),
        np.tile([0.2, 0.6, 0.2], (n_steps, 1)),
        label_names=["a", "b", "c"],
        propensity=prop,
    )
    target = np.tile([0.0, 1.0, 0.0], (n_runs, n_steps, 1))
    ev = evaluate_policy(log, target, np.full(prop.shape, 0.3))
    assert ev.unsupported_mass == 1.0 and ev.estimates["ips"].value == 0.0
    assert any(w.startswith("no support") for w in ev.warnings)


def test_ips_snips_dr_by_hand():
    """Four decisions, two sites, numbers worked by hand."""
    log = make_log(
        np.zeros((1, 4, 2, 1)),
        np.array([[0, 1, 1, 0]]),
        np.array([[1, 1, 0, 0]]),  # target is label 1: rewards 1, 1, 0, 0
        np.tile([0.3, 0.7], (4, 1)),
        label_names=["miss", "hit"],
        propensity=np.tile([0.8, 0.2], (1, 4, 1)),
    )
    pi = np.tile([0.5, 0.5], (1, 4, 1))
    m = np.tile([0.6, 0.4], (1, 4, 1))
    ev = evaluate_policy(log, pi, m)
    w = np.array([0.5 / 0.8, 0.5 / 0.2, 0.5 / 0.2, 0.5 / 0.8])
    r = np.array([1.0, 1.0, 0.0, 0.0])
    assert ev.estimates["ips"].value == pytest.approx(np.mean(w * r))
    assert ev.estimates["snips"].value == pytest.approx(np.sum(w * r) / np.sum(w))
    dm = 0.5
    assert ev.estimates["dm"].value == pytest.approx(dm)
    assert ev.estimates["dr"].value == pytest.approx(np.mean(dm + w * (r - np.array([0.6, 0.4, 0.4, 0.6]))))
    assert ev.estimates["pdis"].value == pytest.approx(np.mean(np.cumprod(w) * r))
    ds = evaluation_dataset({"half": ev}, log)
    assert float(ds["value"].sel(policy="half", estimator="ips")) == pytest.approx(np.mean(w * r))


def test_a_log_without_propensities_is_refused_in_one_line(simulated):
    logs, _, _ = simulated
    with pytest.raises(ValueError, match="recorded no propensities"):
        evaluate_policy(logs["ts"], np.zeros((RUNS, STEPS, 4)), np.zeros((RUNS, STEPS, 4)))
