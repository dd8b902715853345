"""The Agent: a robot loop's decide / observe, preference changes, save and load."""

import jax
import numpy as np
import pytest

from bandits import Agent, make_policy, synthetic_instance
from inference import laplace_update, prior_belief


@pytest.fixture
def site():
    return synthetic_instance(2, n_arms=3, n_features=2, n_pixels=30)


def test_observe_is_the_laplace_update_of_the_chosen_arm(site):
    agent = Agent(3, 2, site.label_names, policy="aif", preference="kaolinite")
    expected = prior_belief(2, 14)
    key = jax.random.PRNGKey(0)
    for t in range(4):
        key, sub = jax.random.split(key)
        contexts = site.contexts[:, t]
        arm = agent.decide(sub, contexts)
        outcome = int(site.labels[arm, t])
        agent.observe(arm, contexts[arm], outcome)
        if arm == 1:
            expected = laplace_update(expected, contexts[arm], outcome)
    np.testing.assert_allclose(agent.belief.mean[1], expected.mean, atol=1e-12)
    assert int(agent.counts.sum()) == 4
    assert agent.last_info.efe.shape == (3,)


def test_preference_can_change_at_any_time(site):
    agent = Agent(3, 2, site.label_names, policy="ts", preference="mica")
    assert agent.target == site.label_index("mica")
    agent.set_preference(np.full(14, 1 / 14).tolist())
    agent.set_preference(6)
    assert agent.target == 6 and np.isclose(agent.preference[6], 0.8)
    with pytest.raises(ValueError, match="no label 'gold'"):
        agent.set_preference("gold")
    with pytest.raises(ValueError, match="sum to 1"):
        agent.set_preference(np.full(14, 0.1))


def test_save_and_load_round_trip(site, tmp_path):
    agent = Agent(3, 2, site.label_names, policy="ucb", preference="smectite")
    for arm in (0, 2, 2):
        agent.observe(arm, site.contexts[arm, 0], int(site.labels[arm, 0]))
    agent.save(tmp_path / "agent.nc")
    back = Agent.load(tmp_path / "agent.nc")
    np.testing.assert_array_equal(back.counts, agent.counts)
    np.testing.assert_allclose(back.belief.cov, agent.belief.cov)
    np.testing.assert_allclose(back.preference, agent.preference)
    assert back.policy == agent.policy and back.label_names == agent.label_names
    key = jax.random.PRNGKey(5)
    assert back.decide(key, site.contexts[:, 1]) == agent.decide(key, site.contexts[:, 1])


def test_label_counts_let_a_classic_policy_follow_a_new_target(site, tmp_path):
    """Arm 0 gave smectite twice, arm 1 kaolinite once. Greedy on smectite picks arm 0; after the scientist switches
    to kaolinite, greedy on the target statistics picks arm 1, on running statistics still arm 0 (stale rewards)."""
    smectite, kaolinite = site.label_names.index("smectite"), site.label_names.index("kaolinite")
    agents = {
        s: Agent(3, 2, site.label_names, policy=make_policy("egreedy", epsilon=0.0, statistics=s), preference="smectite", horizon=40)
        for s in ("target", "running")
    }
    x = site.contexts[:, 0]
    for agent in agents.values():
        for arm, outcome in ((0, smectite), (0, smectite), (1, kaolinite)):
            agent.observe(arm, x[arm], outcome)
        assert agent.decide(jax.random.PRNGKey(0), x) == 0
        agent.set_preference("kaolinite")
    np.testing.assert_array_equal(agents["target"].label_counts[:, [smectite, kaolinite]], [[2, 0], [0, 1], [0, 0]])
    assert agents["target"].decide(jax.random.PRNGKey(0), x) == 1
    assert agents["running"].decide(jax.random.PRNGKey(0), x) == 0
    agents["target"].save(tmp_path / "a.nc")
    back = Agent.load(tmp_path / "a.nc")
    np.testing.assert_array_equal(back.label_counts, agents["target"].label_counts)
    assert back.horizon == 40 and back.decide(jax.random.PRNGKey(0), x) == 1


@pytest.mark.parametrize("name", ["ids", "bayes-ucb"])
def test_information_policies_run_in_the_agent(site, name):
    agent = Agent(3, 2, site.label_names, policy=name, preference="smectite", horizon=20)
    for t in range(3):
        x = site.contexts[:, t]
        arm = agent.decide(jax.random.PRNGKey(t), x)
        assert 0 <= arm < 3
        agent.observe(arm, x[arm], int(site.labels[arm, t]))
    assert np.isclose(np.sum(agent.last_info.action_probs), 1.0)


def test_bad_input(site, tmp_path):
    agent = Agent(3, 2, site.label_names)
    with pytest.raises(ValueError, match="shape"):
        agent.decide(jax.random.PRNGKey(0), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="NaN"):
        agent.decide(jax.random.PRNGKey(0), np.full((3, 2), np.nan))
    with pytest.raises(ValueError, match="0..13"):
        agent.observe(0, np.zeros(2), 14)
    with pytest.raises(ValueError, match="arm must be"):
        agent.observe(3, np.zeros(2), 1)
    with pytest.raises(ValueError, match="simulator"):
        Agent(3, 2, site.label_names, policy="oracle")
    with pytest.raises(ValueError, match="unknown policy"):
        Agent(3, 2, site.label_names, policy="random")
    (tmp_path / "x.nc").write_bytes(b"")
    with pytest.raises((ValueError, OSError)):
        Agent.load(tmp_path / "x.nc")


def test_observe_without_a_key_draws_fresh_randomness_per_update_from_the_agents_seed(site, tmp_path):
    """NUTS keeps draws: two updates without keys must use different keys (no hidden PRNGKey(0)); the stream is the
    agent's seed's, saved with it, so a reloaded agent continues it."""
    from bandits import Agent

    kwargs = dict(policy="ts", backend="nuts", capacity=8, backend_options={"num_warmup": 20, "num_samples": 30})
    a, b = Agent(3, 2, site.label_names, seed=3, **kwargs), Agent(3, 2, site.label_names, seed=4, **kwargs)
    x = site.contexts[:, 0]
    for agent in (a, b):
        agent.observe(0, x[0], 1)
    draws_a = np.asarray(a.belief.draws[0])
    assert not np.allclose(draws_a, np.asarray(b.belief.draws[0]))  # another seed, other draws
    same = Agent(3, 2, site.label_names, seed=3, **kwargs)
    same.observe(0, x[0], 1)
    np.testing.assert_allclose(np.asarray(same.belief.draws[0]), draws_a)  # the same seed, the same draws
    a.save(tmp_path / "a.nc")
    back = Agent.load(tmp_path / "a.nc")
    assert back.seed == 3
    for agent in (a, back):
        agent.observe(0, x[0], 1)
    np.testing.assert_allclose(np.asarray(back.belief.draws[0]), np.asarray(a.belief.draws[0]))


def test_an_agent_uses_the_persistent_compilation_cache_unless_told_not_to(tmp_path):
    """Agent() points JAX's cache at AIF_CMAB_JAX_CACHE (as the CLI does); False, 'off' or a folder set in JAX first win."""
    import os
    import subprocess
    import sys

    code = f"""
import os, jax
from bandits import Agent
def folder(cache, use=True, mine=None):
    jax.config.update("jax_compilation_cache_dir", mine)
    os.environ["AIF_CMAB_JAX_CACHE"] = cache
    Agent(3, 2, ["a", "b", "c"], compilation_cache=use)
    print(jax.config.jax_compilation_cache_dir)
folder({str(tmp_path / "jax")!r})
folder({str(tmp_path / "other")!r}, use=False)
folder("off")
folder({str(tmp_path / "other")!r}, mine="/tmp/mine")
"""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT"))}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env).stdout.split()
    assert out == [str(tmp_path / "jax"), "None", "None", "/tmp/mine"]
    assert (tmp_path / "jax").is_dir() and not (tmp_path / "other").exists()


@pytest.mark.parametrize("policy", ["aif", "ts", "ucb"])
def test_the_agent_and_the_runner_take_the_same_steps(site, policy):
    """Driven by the runner's draws and keys, the Agent makes the runner's choices and ends with its beliefs.

    Both run :mod:`bandits.steps`; the runner computes them compiled in a scan over steps and a vmap over runs,
    the Agent one call at a time, so this checks the shared steps and each side's bookkeeping around them.
    """
    import jax.numpy as jnp

    from bandits.environment import EnvironmentArrays, draw_experiment
    from evaluation import ExperimentConfig
    from evaluation.runner import simulate_policy
    from evaluation.scenarios import get_scenario

    n_steps = 12
    prefs, targets = get_scenario("dynamic").schedule(site, n_steps)  # the target changes within the run
    targets = np.asarray(targets)
    prefs[:, :] = np.where(np.arange(site.n_outcomes) == targets[:, None], 0.8, 0.2 / (site.n_outcomes - 1))
    config = ExperimentConfig(n_runs=1, n_steps=n_steps)
    arms = config.make_arm_beliefs(site.n_arms, site.n_features, site.n_outcomes)
    draws = draw_experiment(jax.random.PRNGKey(5), EnvironmentArrays.from_instance(site), jnp.asarray(targets), 1, "label")
    key = jax.random.PRNGKey(9)
    result = simulate_policy(make_policy(policy), arms, draws, jnp.asarray(prefs), jnp.asarray(targets), key)

    agent = Agent(site.n_arms, site.n_features, site.label_names, policy=policy, horizon=n_steps, compilation_cache=False)
    run_key = jax.random.split(key, 1)[0]
    for t in range(n_steps):
        agent.set_preference(prefs[t])
        key_select, key_update = jax.random.split(jax.random.fold_in(run_key, t))
        arm = agent.decide(key_select, np.asarray(draws.contexts[0, t]))
        assert arm == int(result.choice[0, t]), t
        agent.observe(arm, np.asarray(draws.contexts[0, t, arm]), int(draws.outcomes[0, t, arm]), key=key_update)
    np.testing.assert_array_equal(agent.counts, np.bincount(result.choice[0], minlength=site.n_arms))
    np.testing.assert_array_equal(agent.reward_sums, np.bincount(result.choice[0], weights=result.reward[0], minlength=site.n_arms))
    expected = prior_belief(2, site.n_outcomes)
    for t in np.flatnonzero(result.choice[0] == 0):
        expected = laplace_update(expected, draws.contexts[0, t, 0], int(draws.outcomes[0, t, 0]))
    np.testing.assert_allclose(agent.belief.mean[0], expected.mean, atol=1e-10)
