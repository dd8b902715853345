"""Each policy on a case whose answer is known by hand, and conformance over all of them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits import POLICIES, DecisionView, make_policy, parse_policies, target_preference
from bandits.policies import UCB, ActiveInference, Boltzmann, EpsilonGreedy, Oracle, ThompsonSampling
from inference import GaussianBelief, prior_belief

N_DRAWS = 4000


def _view(counts, sums, *, step=None, belief=None, contexts=None, target=0, pref=None, psi=None):
    k = len(counts)
    belief = belief or prior_belief(1, 3, n_arms=k)
    n_out = belief.mean.shape[-1] // 2
    pref = target_preference(target, n_out) if pref is None else pref
    return DecisionView(
        contexts=jnp.zeros((k, 1)) if contexts is None else jnp.asarray(contexts),
        belief=belief,
        preference=jnp.asarray(pref),
        target=jnp.asarray(target),
        counts=jnp.asarray(counts),
        reward_sums=jnp.asarray(sums, dtype=float),
        step=jnp.asarray(sum(counts) if step is None else step),
        true_psi=jnp.asarray(np.full(k, np.nan) if psi is None else psi, dtype=float),
    )


def _frequencies(policy, view, n=N_DRAWS):
    keys = jax.random.split(jax.random.PRNGKey(0), n)
    arms = jax.jit(jax.vmap(lambda k: policy.select(k, view)[0]))(keys)
    return np.bincount(np.asarray(arms), minlength=view.counts.shape[0]) / n


def _within_6_se(freq, probs, n=N_DRAWS):
    se = np.sqrt(np.maximum(probs * (1 - probs), 1e-12) / n)
    return np.all(np.abs(freq - probs) <= 6 * se + 1e-12)


def test_ucb_plays_unvisited_arms_first_then_the_highest_bound():
    arm, _ = UCB().select(jax.random.PRNGKey(0), _view([1, 1, 0], [1, 0, 0]))
    assert int(arm) == 2
    # t = 6: arm 0: 1/2 + 0.8 sqrt(ln 6 / 2) = 1.257; arm 1: 3/4 + 0.8 sqrt(ln 6 / 4) = 1.285
    arm, info = UCB(c=0.8).select(jax.random.PRNGKey(0), _view([2, 4], [1, 3]))
    assert int(arm) == 1
    np.testing.assert_allclose(info.action_probs, [0.0, 1.0])
    # with c = 2 the less-visited arm 0 wins: 0.5 + 2 * 0.946 = 2.39 > 0.75 + 2 * 0.669 = 2.09
    assert int(UCB(c=2.0).select(jax.random.PRNGKey(0), _view([2, 4], [1, 3]))[0]) == 0


def test_epsilon_greedy_probabilities_and_frequencies():
    view = _view([3, 3, 3, 3], [1, 2, 2, 0])  # arms 1 and 2 tie for the best mean
    probs = np.array([0.3 / 4, 0.3 / 4 + 0.35, 0.3 / 4 + 0.35, 0.3 / 4])
    _, info = EpsilonGreedy(0.3).select(jax.random.PRNGKey(0), view)
    np.testing.assert_allclose(info.action_probs, probs, atol=1e-12)
    assert _within_6_se(_frequencies(EpsilonGreedy(0.3), view), probs)


def test_boltzmann_is_softmax_of_mean_over_tau():
    view = _view([4, 4, 2], [1, 2, 1])  # means 0.25, 0.5, 0.5
    e = np.exp(np.array([0.25, 0.5, 0.5]) / 0.1)
    probs = e / e.sum()
    _, info = Boltzmann(0.1).select(jax.random.PRNGKey(0), view)
    np.testing.assert_allclose(info.action_probs, probs, atol=1e-12)
    assert _within_6_se(_frequencies(Boltzmann(0.1), view), probs)


def test_oracle_takes_the_highest_true_psi():
    view = _view([0, 0, 0], [0, 0, 0], psi=[0.2, 0.7, 0.4])
    assert int(Oracle().select(jax.random.PRNGKey(0), view)[0]) == 1


def _point_beliefs(probs_per_arm, scale=1e-10):
    """Beliefs with C = 1 whose bias row gives softmax = probs at context 0, covariance scale * I."""
    means = [np.r_[np.zeros(len(p)), np.log(p)] for p in probs_per_arm]
    d = len(means[0])
    return GaussianBelief(jnp.asarray(np.stack(means)), jnp.asarray(np.stack([scale * np.eye(d)] * len(means))))


def test_thompson_sampling_follows_the_target_probability():
    certain = _point_beliefs([[0.9, 0.05, 0.05], [0.1, 0.45, 0.45]])
    assert np.all(_frequencies(ThompsonSampling(), _view([0, 0], [0, 0], belief=certain), 200) == [1.0, 0.0])
    # two identical wide beliefs: each arm half the time
    wide = prior_belief(1, 3, n_arms=2)
    freq = _frequencies(ThompsonSampling(), _view([0, 0], [0, 0], belief=wide))
    assert _within_6_se(freq, np.array([0.5, 0.5]))


def test_active_inference_on_hand_computed_efe():
    """Point beliefs: G = KL(q || p_pref) + H(q). Arm 0 predicts exactly the preference."""
    pref = np.array([0.8, 0.1, 0.1])
    q = np.array([pref, [1 / 3] * 3, [0.1, 0.8, 0.1]])
    g = np.sum(q * np.log(q / pref), axis=1) - np.sum(q * np.log(q), axis=1)
    view = _view([0, 0, 0], [0, 0, 0], belief=_point_beliefs(q), pref=pref)
    policy = ActiveInference(gamma=30.0)
    _, info = policy.select(jax.random.PRNGKey(0), view)
    np.testing.assert_allclose(info.efe, g, atol=1e-6)
    probs = np.exp(-30 * g) / np.exp(-30 * g).sum()
    np.testing.assert_allclose(info.action_probs, probs, atol=1e-5)
    policy = ActiveInference(gamma=1.0)
    probs = np.exp(-g) / np.exp(-g).sum()
    assert _within_6_se(_frequencies(policy, view), probs)


@pytest.mark.parametrize("name", sorted(POLICIES))
def test_conformance_every_policy_jits_with_finite_probabilities(name):
    policy = make_policy(name)
    view = _view([1, 2, 0], [1, 0, 0], psi=[0.1, 0.5, 0.2])
    arm, info = jax.jit(policy.select)(jax.random.PRNGKey(1), view)
    assert arm.shape == () and 0 <= int(arm) < 3
    assert info.efe.shape == (3,)
    if name != "ts":
        np.testing.assert_allclose(np.sum(info.action_probs), 1.0, atol=1e-12)
    assert np.all(np.isfinite(info.efe)) == (name == "aif")


def test_bad_policy_names_and_hyperparameters():
    with pytest.raises(ValueError, match="unknown policy 'greedy'"):
        make_policy("greedy")
    with pytest.raises(ValueError, match="unknown policy 'bogus'"):
        parse_policies("aif,bogus")
    with pytest.raises(ValueError, match="twice"):
        parse_policies("aif,aif")
    with pytest.raises(ValueError, match="epsilon"):
        EpsilonGreedy(1.5)
    with pytest.raises(ValueError, match="tau"):
        Boltzmann(0.0)
    with pytest.raises(ValueError, match="unknown EFE approximation"):
        ActiveInference(method="exact")
