"""Expected free energy: its identities, Laplace against Monte Carlo, MC against NumPy."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bandits import expected_free_energy, target_preference
from inference import GaussianBelief, laplace_update, prior_belief, sample_outcome_probs

C, F = 3, 5
PREF = target_preference(2, F)


def _belief(rng, n_updates=4):
    belief = prior_belief(C, F)
    for _ in range(n_updates):
        belief = laplace_update(belief, rng.normal(size=C), int(rng.integers(F)))
    return belief


def _softmax(z):
    e = np.exp(z - z.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


@pytest.mark.parametrize("method", ["laplace", "mc"])
def test_G_is_risk_plus_ambiguity_and_q_is_a_distribution(rng, method):
    belief = _belief(rng)
    out = expected_free_energy(belief, rng.normal(size=C), PREF, method=method, key=jax.random.PRNGKey(3))
    np.testing.assert_allclose(out.G, out.risk + out.ambiguity, atol=1e-12)
    np.testing.assert_allclose(jnp.sum(out.q), 1.0, atol=1e-12)
    assert float(out.risk) >= 0.0 and float(out.ambiguity) >= 0.0


def test_two_forms_of_the_paper_agree_on_the_same_draws(rng):
    """eq. 4 (risk + expected entropy) equals eq. 5 (-E log p_pref - E KL(q(theta|o) || q(theta))).

    On N posterior draws the belief is the empirical distribution; q(theta | o)
    reweights draw i by p_o(theta_i). Form 5 is computed here in NumPy.
    """
    belief, x, key, n = _belief(rng), rng.normal(size=C), jax.random.PRNGKey(11), 4000
    out = expected_free_energy(belief, x, PREF, method="mc", key=key, n_samples=n)
    probs = np.asarray(sample_outcome_probs(key, belief, jnp.asarray(x), n))
    q = probs.mean(0)
    w = probs / probs.sum(0, keepdims=True)  # (n, F): q(theta_i | o)
    kl = np.sum(w * np.log(n * w), axis=0)
    g5 = -np.sum(q * np.log(PREF)) - np.sum(q * kl)
    np.testing.assert_allclose(float(out.G), g5, rtol=1e-10)
    # and the epistemic term is the mutual information H[q] - E H[p]
    np.testing.assert_allclose(np.sum(q * kl), -np.sum(q * np.log(q)) - float(out.ambiguity), rtol=1e-9)


def test_point_mass_belief_has_the_hand_computed_efe():
    """With a vanishing covariance, q = softmax(m), risk = KL(q || p), ambiguity = H(q)."""
    n_out = 3
    mean = jnp.zeros((1 + 1) * n_out).at[n_out:].set(jnp.log(jnp.array([0.7, 0.2, 0.1])))  # bias row
    belief = GaussianBelief(mean, 1e-10 * jnp.eye(2 * n_out))
    pref = np.array([0.8, 0.1, 0.1])
    q = np.array([0.7, 0.2, 0.1])
    risk = np.sum(q * np.log(q / pref))
    entropy = -np.sum(q * np.log(q))
    for method in ("laplace", "mc"):
        out = expected_free_energy(belief, jnp.zeros(1), pref, method=method, key=jax.random.PRNGKey(0))
        np.testing.assert_allclose(out.q, q, atol=1e-5)
        np.testing.assert_allclose(out.risk, risk, atol=1e-5)
        np.testing.assert_allclose(out.ambiguity, entropy, atol=1e-5)


def _mc_reference(logit_mean, logit_cov, pref, n, seed):
    """Independent NumPy Monte Carlo of G with its standard error (G is a mean of per-draw terms)."""
    z = np.random.default_rng(seed).multivariate_normal(logit_mean, logit_cov, size=n)
    p = _softmax(z)
    q = p.mean(0)
    phi = p @ np.log(q / pref) - np.sum(p * np.log(p), axis=1)
    return phi.mean(), phi.std(ddof=1) / np.sqrt(n), q, p.std(0, ddof=1) / np.sqrt(n)


def test_mc_agrees_with_independent_numpy_within_6_standard_errors(rng):
    from inference import logit_gaussian

    belief, x = _belief(rng), rng.normal(size=C)
    lg = logit_gaussian(belief, jnp.asarray(x))
    n = 40_000
    out = expected_free_energy(belief, x, PREF, method="mc", key=jax.random.PRNGKey(5), n_samples=n)
    g_ref, se_ref, q_ref, q_se = _mc_reference(np.asarray(lg.mean), np.asarray(lg.cov), PREF, 200_000, 1)
    se = np.sqrt(se_ref**2 + (se_ref * np.sqrt(200_000 / n)) ** 2)  # ours has the same spread, n draws
    assert abs(float(out.G) - g_ref) < 6 * se
    q_err = np.abs(np.asarray(out.q) - q_ref)
    assert np.all(q_err < 6 * q_se * np.sqrt(1 + 200_000 / n))


def test_laplace_approaches_monte_carlo_as_the_covariance_shrinks(rng):
    """Laplace's error is O(s^2) in the covariance scale s: clearly visible at s = 2, within noise at s = 0.1.

    Error budget: 6 Monte Carlo standard errors of a 400k-draw NumPy reference
    (plus 0.1 % of |G| at s = 0.1 for the remaining O(s^2) bias).
    """
    from inference import logit_gaussian

    mean = jnp.asarray(rng.normal(size=(C + 1) * F))
    x = rng.normal(size=C)
    for scale, visible in ((2.0, True), (0.1, False)):
        belief = GaussianBelief(mean, scale**2 * jnp.eye((C + 1) * F))
        lap = expected_free_energy(belief, x, PREF, method="laplace")
        lg = logit_gaussian(belief, jnp.asarray(x))
        g_ref, se, _, _ = _mc_reference(np.asarray(lg.mean), np.asarray(lg.cov), PREF, 400_000, 2)
        err = abs(float(lap.G) - g_ref)
        if visible:
            assert err > 6 * se and err > 0.01 * abs(g_ref), (err, se)
        else:
            assert err < 6 * se + 1e-3 * abs(g_ref), (err, se)


def test_vectorises_over_arms(rng):
    beliefs = prior_belief(C, F, n_arms=4)
    x = rng.normal(size=(4, C))
    out = expected_free_energy(beliefs, x, PREF)
    assert out.G.shape == (4,) and out.q.shape == (4, F)
    single = expected_free_energy(GaussianBelief(beliefs.mean[2], beliefs.cov[2]), x[2], PREF)
    np.testing.assert_allclose(out.G[2], single.G, atol=1e-13)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"method": "sigma-points"}, "unknown EFE approximation"),
        ({"method": "mc"}, "PRNG key"),
        ({"method": "mc", "key": jax.random.PRNGKey(0), "n_samples": 0}, "n_samples"),
        ({"method": "mc", "key": 0}, "key must be one JAX PRNG key"),  # was JAX's "invalid PRNG key data"
        ({"preference": np.array([0.5, 0.5, 0.1, 0.1, 0.1])}, "sum to 1"),
        ({"preference": np.array([0.5, 0.5, 0.0, 0.0, 0.0])}, "positive"),
        ({"preference": np.array([np.nan, 0.5, 0.5, 0.0, 0.0])}, "finite"),
        ({"preference": np.full(4, 0.25)}, "F = 4"),
        ({"preference": np.full(3, 1 / 3)}, "F = 3 outcomes does not fit"),
        ({"context": np.array([0.0, np.nan, 1.0])}, "NaN"),
        ({"context": np.zeros(4)}, "shape"),
    ],
)
def test_bad_input_is_a_clear_error(kwargs, message):
    args = {"belief": prior_belief(C, F), "context": np.zeros(C), "preference": PREF}
    for name in ("belief", "context", "preference"):
        if name in kwargs:
            args[name] = kwargs.pop(name)
    with pytest.raises(ValueError, match=message):
        expected_free_energy(args["belief"], args["context"], args["preference"], **kwargs)
