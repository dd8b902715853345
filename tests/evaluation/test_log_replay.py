"""Replaying a log: the simulated agent's own beliefs back, and the EFE under any preference from them."""

import jax
import numpy as np
import pytest

from bandits.efe import expected_free_energy
from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference, EpsilonGreedy, Oracle
from bandits.preferences import ScheduledPreference
from evaluation.logs import logs_from_experiment
from evaluation.logs.replay import replay_log
from evaluation.runner import ExperimentConfig, run_experiment
from inference.belief import GaussianBelief


class CountedEgreedy(EpsilonGreedy):
    """Epsilon-greedy whose probabilities the replay must count from its choices."""

    has_action_probs = False


@pytest.fixture(scope="module")
def simulated():
    instance = synthetic_instance(2, n_arms=3, n_features=2, n_outcomes=4, n_pixels=40)
    preferences, targets = ScheduledPreference([1, 3], 4, period=8).table(24)
    config = ExperimentConfig(n_runs=4, n_steps=24)
    draws, results = run_experiment(instance, {"aif": ActiveInference(gamma=8.0)}, preferences, targets, config, progress=False)
    log = logs_from_experiment(instance, draws, results, preferences, targets)["aif"]
    return log, results["aif"]


def test_the_replay_gives_back_the_simulated_efe_and_choice_probabilities(simulated):
    log, result = simulated
    replay = replay_log(log, policies={"aif": ActiveInference(gamma=8.0)})
    G = replay.efe(np.log(log["preference"].values))
    np.testing.assert_allclose(G, result.info.efe, rtol=0, atol=1e-10)
    np.testing.assert_allclose(replay.policy_probs["aif"], result.info.action_probs, rtol=0, atol=1e-12)
    # the direct method's prediction is the predictive probability of the target in force
    target = log["target"].values[..., None, None]
    np.testing.assert_allclose(
        replay.predicted_reward, np.take_along_axis(replay.q, np.broadcast_to(target, replay.q.shape[:3] + (1,)), -1)[..., 0]
    )


def test_the_efe_is_linear_in_the_log_preference():
    """G(p1) - G(p2) = -sum_o q(o) (log p1 - log p2) for every approximation (what a fit over preferences relies on)."""
    rng = np.random.default_rng(3)
    n_arms, n_features, n_labels = 3, 2, 4
    d = (n_features + 1) * n_labels
    a = rng.normal(size=(n_arms, d, d)) * 0.3
    belief = GaussianBelief(rng.normal(size=(n_arms, d)), a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d))
    contexts = rng.normal(size=(n_arms, n_features))
    p1, p2 = np.array([0.7, 0.1, 0.1, 0.1]), np.array([0.05, 0.05, 0.3, 0.6])
    for method in ("laplace", "unscented", "probit", "laplace-bridge", "mc"):
        key = jax.random.PRNGKey(0)
        e1 = expected_free_energy(belief, contexts, p1, method=method, key=key)
        e2 = expected_free_energy(belief, contexts, p2, method=method, key=key)
        np.testing.assert_allclose(e1.G - e2.G, -np.asarray(e1.q) @ (np.log(p1) - np.log(p2)), atol=1e-12, err_msg=method)


def test_counted_probabilities_agree_with_the_closed_form(simulated):
    """512 selections per decision against epsilon-greedy's exact probabilities, within 4.5 binomial se."""
    log, _ = simulated
    replay = replay_log(log, policies={"exact": EpsilonGreedy(), "counted": CountedEgreedy()}, n_policy_draws=512)
    exact, counted = replay.policy_probs["exact"], replay.policy_probs["counted"]
    se = np.sqrt(exact * (1 - exact) / 512)
    assert np.all(np.abs(counted - exact) <= 4.5 * se + 1e-12)
    assert np.abs(counted - exact).max() > 0  # counted, not copied


def test_a_policy_that_needs_the_truth_needs_a_simulated_log(simulated):
    log, _ = simulated
    replay = replay_log(log, policies={"oracle": Oracle()})
    psi = log["psi"].values
    best = psi == psi.max(-1, keepdims=True)
    np.testing.assert_allclose(replay.policy_probs["oracle"], best / best.sum(-1, keepdims=True))
    with pytest.raises(ValueError, match="needs the true parameters"):
        replay_log(log.drop_vars("psi"), policies={"oracle": Oracle()})


def test_an_agents_log_survives_a_save_and_replays_to_its_own_efe(tmp_path):
    """A robot's Agent: 8 decisions, a preference change between them, one observation with no decision."""
    from bandits.agent import Agent

    agent = Agent(3, 2, ["a", "b", "c"], policy="aif", preference="c", compilation_cache=False)
    rng = np.random.default_rng(0)
    efe = []
    for t in range(8):
        if t == 4:
            agent.set_preference("a")
        x = rng.normal(size=(3, 2))
        arm = agent.decide(jax.random.PRNGKey(t), x)
        efe.append(np.asarray(agent.last_info.efe))
        agent.observe(arm, x[arm], int(rng.integers(3)))
    agent.save(tmp_path / "agent.nc")
    loaded = Agent.load(tmp_path / "agent.nc")
    log = loaded.decision_log()
    assert log.sizes["step"] == 8 and log.attrs["has_propensity"] == 1 and log.attrs["behaviour"] == "aif"
    assert log["target"].values.tolist() == [[2, 2, 2, 2, 0, 0, 0, 0]]
    replay = replay_log(log)
    np.testing.assert_allclose(replay.efe(np.log(log["preference"].values))[0], np.stack(efe), atol=1e-10)
    loaded.observe(0, [0.1, 0.2], 1)  # no decide() before it: kept out of the log, and counted
    assert loaded.unlogged_observations == 1 and loaded.decision_log().sizes["step"] == 8
    loaded.write_log(tmp_path / "agent-log.nc")
    from bandits.decision_log import read_log

    assert read_log(tmp_path / "agent-log.nc").sizes["step"] == 8
    with pytest.raises(ValueError, match="logged no decision"):
        Agent(3, 2, ["a", "b", "c"], compilation_cache=False).decision_log()
