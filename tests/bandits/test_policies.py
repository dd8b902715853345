"""Each policy on a case whose answer is known by hand, and conformance over all of them."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits import POLICIES, DecisionView, make_policy, parse_policies, target_preference
from bandits.policies import UCB, ActiveInference, Boltzmann, EpsilonGreedy, Oracle, ThompsonSampling
from inference import GaussianBelief, prior_belief

N_DRAWS = 4000


def _view(counts, sums, *, step=None, belief=None, contexts=None, target=0, pref=None, psi=None, label_counts=None, horizon=100):
    """A view; by default the label counts agree with the rewards (hits of ``target``, misses at the next label)."""
    k = len(counts)
    belief = belief or prior_belief(1, 3, n_arms=k)
    n_out = belief.mean.shape[-1] // 2
    pref = target_preference(target, n_out) if pref is None else pref
    if label_counts is None:
        label_counts = np.zeros((k, n_out), int)
        label_counts[:, target] = sums
        label_counts[:, (target + 1) % n_out] = np.asarray(counts) - np.asarray(sums)
    return DecisionView(
        contexts=jnp.zeros((k, 1)) if contexts is None else jnp.asarray(contexts),
        belief=belief,
        preference=jnp.asarray(pref),
        target=jnp.asarray(target),
        counts=jnp.asarray(counts),
        reward_sums=jnp.asarray(sums, dtype=float),
        label_counts=jnp.asarray(label_counts),
        step=jnp.asarray(sum(counts) if step is None else step),
        horizon=jnp.asarray(horizon),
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


def _after_switch_view():
    """Target switched to label 0: arm 0 gave label 1 (the old target) 4 times, arm 1 gave label 0 twice in 4."""
    label_counts = np.array([[0, 4, 0], [2, 0, 2]])
    return _view([4, 4], [4, 0], target=0, label_counts=label_counts)


@pytest.mark.parametrize("policy_cls, option", [(EpsilonGreedy, {"epsilon": 0.0}), (UCB, {"c": 0.0})])
def test_target_statistics_follow_the_current_target_running_ones_do_not(policy_cls, option):
    view = _after_switch_view()
    # target: means (0/4, 2/4) -> arm 1; running: means (4/4, 0/4) -> arm 0 (the previous target's hits)
    assert int(policy_cls(**option).select(jax.random.PRNGKey(0), view)[0]) == 1
    assert int(policy_cls(**option, statistics="running").select(jax.random.PRNGKey(0), view)[0]) == 0


def test_boltzmann_target_statistics_by_hand():
    view = _after_switch_view()
    for statistics, means in (("target", [0.0, 0.5]), ("running", [1.0, 0.0])):
        e = np.exp(np.array(means) / 0.1)
        _, info = Boltzmann(0.1, statistics=statistics).select(jax.random.PRNGKey(0), view)
        np.testing.assert_allclose(info.action_probs, e / e.sum(), atol=1e-12)


@pytest.mark.parametrize("name", ["egreedy", "softmax", "ucb"])
def test_unknown_statistics_is_an_error_naming_the_policy(name):
    with pytest.raises(ValueError, match=f"policy {name}: statistics must be one of 'target', 'running'"):
        make_policy(name, statistics="mean")


def test_ids_terms_and_distribution_by_hand():
    """Arm 0 certainly 0.5; arm 1 is 0.2 or 0.9, each half the time.

    A* = 0 or 1 with p* = (1/2, 1/2); rho* = (0.5 + 0.9) / 2 = 0.7; Delta = (0.2, 0.15);
    E[psi | A* = 0] = (0.5, 0.2), E[psi | A* = 1] = (0.5, 0.9), so v = (0, (0.35^2 + 0.35^2) / 2 = 0.1225).
    Mixing in arm 0 only adds regret without information: play arm 1, ratio 0.15^2 / 0.1225.
    """
    from bandits.policies.information_directed import ids_distribution, ids_terms

    draws = jnp.array([[0.5, 0.2], [0.5, 0.9]] * 4)
    terms = ids_terms(draws)
    np.testing.assert_allclose(terms.best_prob, [0.5, 0.5], atol=1e-12)
    np.testing.assert_allclose(terms.regret, [0.2, 0.15], atol=1e-12)
    np.testing.assert_allclose(terms.gain, [0.0, 0.1225], atol=1e-12)
    probs, ratio = ids_distribution(terms.regret, terms.gain)
    np.testing.assert_allclose(probs, [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(ratio, 0.15**2 / 0.1225, rtol=1e-10)


def test_ids_randomises_between_two_arms_as_a_grid_search_does():
    """Least information ratio against an exhaustive grid over q for every pair (independent reference)."""
    from bandits.policies.information_directed import ids_distribution

    rng = np.random.default_rng(3)
    q = np.linspace(0.0, 1.0, 20001)
    for _ in range(5):
        regret, gain = rng.uniform(0.01, 0.3, 4), rng.uniform(0.0, 0.05, 4)
        best = np.inf
        for i in range(4):
            for j in range(4):
                d = q * regret[i] + (1 - q) * regret[j]
                g = q * gain[i] + (1 - q) * gain[j]
                best = min(best, np.min(np.where(g > 0, d**2 / np.where(g > 0, g, 1), np.inf)))
        probs, ratio = ids_distribution(jnp.asarray(regret), jnp.asarray(gain))
        assert float(ratio) <= best * (1 + 1e-9)
        assert float(ratio) >= best * (1 - 1e-4)  # the grid's resolution
        np.testing.assert_allclose(float(np.sum(probs)), 1.0, atol=1e-12)
        assert np.sum(np.asarray(probs) > 0) <= 2
        d, g = float(probs @ regret), float(probs @ gain)
        np.testing.assert_allclose(d**2 / g, float(ratio), rtol=1e-10)
    # a case that randomises: arm 0 costs little and teaches little (ratio 10), arm 1 costs more and teaches
    # (ratio 0.9); q* = 0.3 / -0.2 - 2 (0.1) / -0.099 = 0.5202 on arm 0 gives (0.3 - 0.2 q*)^2 / (0.1 - 0.099 q*) = 0.792
    probs, ratio = ids_distribution(jnp.array([0.1, 0.3]), jnp.array([0.001, 0.1]))
    q_star = -1.5 + 0.2 / 0.099
    np.testing.assert_allclose(probs, [q_star, 1 - q_star], atol=1e-12)
    np.testing.assert_allclose(ratio, (0.3 - 0.2 * q_star) ** 2 / (0.1 - 0.099 * q_star), rtol=1e-12)
    # an arm that costs nothing is played alone (ratio 0, 0/0 counting 0)
    probs, _ = ids_distribution(jnp.array([0.0, 0.5]), jnp.array([0.0, 0.1]))
    np.testing.assert_allclose(probs, [1.0, 0.0], atol=1e-12)


def test_ids_plays_a_certainly_best_arm():
    certain = _point_beliefs([[0.9, 0.05, 0.05], [0.1, 0.45, 0.45], [0.5, 0.25, 0.25]])
    freq = _frequencies(make_policy("ids", n_samples=64), _view([0, 0, 0], [0, 0, 0], belief=certain), 200)
    np.testing.assert_allclose(freq, [1.0, 0.0, 0.0])


def test_bayes_ucb_quantile_level_and_quantiles_by_hand():
    """F = 2 and C = 1 at context 0: psi = sigmoid(z_0 - z_1) with z_0 - z_1 ~ N(mu, s^2), so the level-quantile
    is sigmoid(mu + s Phi^-1(level)) exactly (sigmoid is monotone)."""
    from scipy.special import expit, ndtri

    from bandits.policies.bayes_ucb import quantile_level, upper_quantiles

    np.testing.assert_allclose(quantile_level(jnp.asarray(0), jnp.asarray(100), 0.0), 0.0)
    np.testing.assert_allclose(quantile_level(jnp.asarray(19), jnp.asarray(100), 0.0), 1 - 1 / 20)
    np.testing.assert_allclose(quantile_level(jnp.asarray(9), jnp.asarray(100), 1.0), 1 - 1 / (10 * np.log(100)))
    # arm 0: bias of label 0 ~ N(0, 4), arm 1: ~ N(0.5, 0.01); label 1's bias fixed at 0
    mean = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0]])
    cov = np.zeros((2, 4, 4))
    cov[0, 2, 2], cov[1, 2, 2] = 4.0, 0.01
    cov += 1e-12 * np.eye(4)
    view = _view([0, 0], [0, 0], belief=GaussianBelief(jnp.asarray(mean), jnp.asarray(cov)), target=0, pref=np.array([0.8, 0.2]))
    for level in (0.5, 0.95):
        got = upper_quantiles(jax.random.PRNGKey(0), view, jnp.asarray(level), 20000)
        exact = expit(np.array([0.0, 0.5]) + np.sqrt([4.0, 0.01]) * ndtri(level))
        np.testing.assert_allclose(got, exact, atol=0.01)
    policy = make_policy("bayes-ucb", n_samples=4000)
    # t = 2 (level 1/2): arm 1's median 0.62 beats arm 0's 0.5; t = 20 (level 0.95): arm 0's 0.96 beats 0.63
    assert int(policy.select(jax.random.PRNGKey(0), view._replace(step=jnp.asarray(1)))[0]) == 1
    assert int(policy.select(jax.random.PRNGKey(0), view._replace(step=jnp.asarray(19)))[0]) == 0


def test_bayes_ucb_s_conditional_quantile_picks_the_reference_arm_more_often_than_1024_plain_draws():
    """Four sites with correlated logits whose level-0.99 quantiles of psi are 0.934, 0.899, 0.931 and 0.902 (NumPy, 10^6 draws
    each): over 400 keys the conditional estimate from 128 draws picks the reference's best site more often than the empirical
    quantile of 1024 draws (measured 0.905 against 0.77)."""
    from scipy.special import softmax

    from bandits.policies.base import target_probability_draws
    from bandits.policies.bayes_ucb import upper_quantiles

    rng = np.random.default_rng(0)
    means = np.array([[0.0, 0.3, -0.5], [0.2, 0.0, -0.2], [-0.95, 0.1, 0.0], [0.1, -0.3, 0.3]])
    blocks = []
    for sd in (1.2, 0.9, 1.5, 1.0):
        a = rng.normal(size=(3, 3)) * 0.5
        blocks.append(a @ a.T + sd**2 * np.eye(3))
    mean, cov = np.zeros((4, 6)), np.zeros((4, 6, 6)) + 1e-9 * np.eye(6)
    mean[:, 3:], cov[:, 3:, 3:] = means, np.asarray(blocks) + 1e-9 * np.eye(3)  # context 0: the logits are the bias row
    level = 0.99
    reference = [
        np.quantile(softmax(m + rng.standard_normal((1_000_000, 3)) @ np.linalg.cholesky(c[3:, 3:]).T, axis=-1)[:, 0], level)
        for m, c in zip(means, cov)
    ]
    view = _view([0] * 4, [0] * 4, belief=GaussianBelief(jnp.asarray(mean), jnp.asarray(cov)), target=0)
    keys = jax.random.split(jax.random.PRNGKey(1), 400)
    conditional = jax.jit(jax.vmap(lambda k: upper_quantiles(k, view, jnp.asarray(level), 128)))(keys)
    plain = jax.jit(jax.vmap(lambda k: jnp.quantile(target_probability_draws(k, view, 1024), level, axis=0)))(keys)
    agree = [float(np.mean(np.asarray(q).argmax(axis=1) == np.argmax(reference))) for q in (conditional, plain)]
    assert agree[0] > agree[1] + 0.05 and agree[0] > 0.8, agree


def test_bayes_ucb_on_draws_is_the_empirical_quantile_of_the_back_end_s_own_draws():
    """A draws belief (NUTS, SMC) has no Gaussian to condition: its quantile is NumPy's of its own draws' psi (all, no resampling)."""
    from scipy.special import softmax

    from bandits.policies.bayes_ucb import upper_quantiles
    from inference import SampleBelief

    draws = np.random.default_rng(0).normal(size=(2, 50, 6))  # C = 1, F = 3: theta rows (weight, bias)
    view = _view([0, 0], [0, 0], target=2)._replace(belief=SampleBelief(jnp.asarray(draws)))
    psi = softmax(draws[:, :, 3:], axis=-1)[:, :, 2]  # at context 0 the logits are the bias row
    for level in (0.0, 0.5, 0.97):
        got = upper_quantiles(jax.random.PRNGKey(0), view, jnp.asarray(level), 128)
        np.testing.assert_allclose(got, np.quantile(psi, level, axis=1), rtol=1e-12)


def test_joint_draws_are_independent_across_arms_with_each_arm_s_law():
    """IDS's p*(a) = P(A* = a) needs arms independent within a joint draw; the Gaussian path shares normal rows, shifted.

    F = 2, C = 1 at context 0: psi_k = sigmoid(d_k) with d_k ~ N(mu_k, s_k^2) independent, so
    P(A* = 0) = Phi((mu_0 - mu_1) / sqrt(s_0^2 + s_1^2)) exactly. Arms reading the *same* rows would give
    Phi((mu_0 - mu_1) / |s_0 - s_1|) (0.62 against 0.55 here).
    """
    from scipy.special import expit, ndtri
    from scipy.stats import norm

    from bandits.policies.base import target_probability_draws
    from inference import arms_outcome_probs

    mu, sd = np.array([0.3, 0.0]), np.array([2.0, 1.0])
    mean = np.zeros((2, 4))
    mean[:, 2] = mu
    cov = np.zeros((2, 4, 4))
    cov[:, 2, 2] = sd**2
    cov += 1e-12 * np.eye(4)
    belief = GaussianBelief(jnp.asarray(mean), jnp.asarray(cov))
    n = 40_000
    view = _view([0, 0], [0, 0], belief=belief, target=0, pref=np.array([0.8, 0.2]))
    psi = np.asarray(target_probability_draws(jax.random.PRNGKey(3), view, n))  # (n, 2)
    p_best = np.mean(psi[:, 0] > psi[:, 1])
    exact = norm.cdf((mu[0] - mu[1]) / np.hypot(*sd))
    assert abs(p_best - exact) < 5 * np.sqrt(exact * (1 - exact) / n), (p_best, exact)
    for k in range(2):  # each arm's draws have its own law: quantiles of psi_k = sigmoid(mu_k + sd_k Phi^-1(level))
        for level in (0.1, 0.5, 0.9):
            np.testing.assert_allclose(np.quantile(psi[:, k], level), expit(mu[k] + sd[k] * ndtri(level)), atol=0.01)
    # the shift itself: arm k's normal row s is arm 0's row s + k; within a draw the rows differ
    for m in (16, 1):
        probs = np.asarray(arms_outcome_probs(jax.random.PRNGKey(3), belief, jnp.zeros((2, 1)), m))
        eps = (np.log(probs[..., 0] / probs[..., 1]) - mu) / sd  # (m, 2)
        np.testing.assert_allclose(eps[1:, 0], eps[:-1, 1], atol=1e-5)  # the 1e-12 jitter: sd 1e-6 in the other logit
        assert not np.any(np.isclose(eps[:, 0], eps[:, 1]))


def test_target_draws_are_the_joint_draws_at_the_target():
    """``arms_target_draws`` (IDS's draws): in float64 the joint draws at the target; in float32 the same law.

    A paper-size Gaussian belief (K = 10 arms, C = 8, F = 14, random SPD covariances). With
    ``compute_dtype=None`` the draws equal ``arms_outcome_probs(...)[:, :, p]`` on the same key at every target
    (1e-10). The float32 default draws its own rows: against 2^15 float64 draws on another key, each arm's mean
    hit probability and ``p*(a) = P(A* = a)`` agree within 4 standard errors of the difference (both Monte
    Carlo), and each arm's 0.1 / 0.5 / 0.9 quantiles within 0.01. A draws belief takes the path of
    ``arms_outcome_probs``; logits far enough apart that ``exp`` overflows give 0 or 1, never NaN.
    """
    from inference import SampleBelief, arms_outcome_probs, arms_target_draws

    rng = np.random.default_rng(7)
    k, c, f = 10, 8, 14
    d = (c + 1) * f  # theta with its bias row
    a = rng.normal(size=(k, d, d)) / np.sqrt(d)
    belief = GaussianBelief(jnp.asarray(rng.normal(size=(k, d))), jnp.asarray(a @ np.swapaxes(a, 1, 2) + 0.1 * np.eye(d)))
    contexts = jnp.asarray(rng.normal(size=(k, c)))
    key = jax.random.PRNGKey(11)
    joint = np.asarray(arms_outcome_probs(key, belief, contexts, 64))  # (64, K, F)
    in64 = jax.jit(lambda t: arms_target_draws(key, belief, contexts, 64, t, compute_dtype=None))
    for target in range(f):
        np.testing.assert_allclose(np.asarray(in64(target)), joint[..., target], rtol=1e-10, atol=1e-300)
    n, target = 2**15, 5
    fast = np.asarray(arms_target_draws(jax.random.PRNGKey(12), belief, contexts, n, target))
    assert fast.dtype == np.float64 and fast.shape == (n, k)
    ref = np.asarray(arms_target_draws(jax.random.PRNGKey(13), belief, contexts, n, target, compute_dtype=None))
    se = np.sqrt((fast.var(0) + ref.var(0)) / n)
    assert np.all(np.abs(fast.mean(0) - ref.mean(0)) < 4 * se), (fast.mean(0), ref.mean(0), se)
    p_fast, p_ref = (np.bincount(x.argmax(1), minlength=k) / n for x in (fast, ref))
    assert np.all(np.abs(p_fast - p_ref) < 4 * np.sqrt((p_fast * (1 - p_fast) + p_ref * (1 - p_ref)) / n) + 1e-9), (p_fast, p_ref)
    np.testing.assert_allclose(np.quantile(fast, [0.1, 0.5, 0.9], 0), np.quantile(ref, [0.1, 0.5, 0.9], 0), atol=0.01)
    draws = SampleBelief(jnp.asarray(rng.normal(size=(k, 30, d))))
    np.testing.assert_array_equal(
        np.asarray(arms_target_draws(key, draws, contexts, 16, 3)), np.asarray(arms_outcome_probs(key, draws, contexts, 16))[..., 3]
    )
    far = GaussianBelief(jnp.asarray(np.tile([800.0, -800.0, 0.0], (2, 2))), jnp.asarray(np.tile(1e-6 * np.eye(6), (2, 1, 1))))
    x = jnp.zeros((2, 1))  # logits (800, -800, 0): the bias row
    for dtype in (None, jnp.float32):
        np.testing.assert_allclose(np.asarray(arms_target_draws(key, far, x, 4, 0, compute_dtype=dtype)), 1.0)
        np.testing.assert_array_equal(np.asarray(arms_target_draws(key, far, x, 4, 1, compute_dtype=dtype)), 0.0)
