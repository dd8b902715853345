"""The EFE approximations against a 200k-draw NumPy Monte Carlo, with their error budgets stated.

The budgets below are the measured worst relative error of G over 8 contexts
(same seeds as here), rounded up by about 20 %. They are large on purpose:
under the paper's wide prior the approximations disagree (docs/design.md, section
3), and these tests pin how much, so a change that makes one worse fails.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.special import digamma

from bandits.efe import METHODS, efe_from_moments, expected_free_energy
from inference import GaussianBelief, laplace_update, prior_belief
from inference.belief import SampleBelief, moment_belief
from inference.outcome_integrals import dirichlet_alpha, get_integrals
from inference.predictive import logit_gaussian

C, F = 4, 6
PREF = np.r_[np.full(2, 0.04), 0.8, np.full(F - 3, 0.04)]

#: (method, observations) -> (worst relative error of G, worst total variation of q) against 200k-draw MC.
BUDGETS = {
    ("laplace", 0): (0.70, 0.01),
    ("laplace", 10): (0.46, 0.09),
    ("laplace", 40): (0.23, 0.04),
    ("laplace", 400): (0.003, 0.002),
    # mc with 1024 draws: its own sampling error (about 2 % sd on G here), worst of 8 contexts.
    ("mc", 0): (0.08, 0.05),
    ("mc", 10): (0.08, 0.05),
    ("mc", 40): (0.08, 0.05),
    ("mc", 400): (0.08, 0.05),
    ("unscented", 0): (0.65, 0.01),
    ("unscented", 10): (0.46, 0.22),
    ("unscented", 40): (0.18, 0.13),
    ("unscented", 400): (0.005, 0.003),
    ("probit", 0): (0.55, 0.01),
    ("probit", 10): (1.47, 0.20),
    ("probit", 40): (0.37, 0.23),
    ("probit", 400): (0.012, 0.012),
    ("laplace-bridge", 0): (0.17, 0.01),
    ("laplace-bridge", 10): (0.84, 0.61),
    ("laplace-bridge", 40): (0.57, 0.45),
    ("laplace-bridge", 400): (0.63, 0.18),
}


def _softmax(z):
    e = np.exp(z - z.max(-1, keepdims=True))
    return e / e.sum(-1, keepdims=True)


def _problem(n_obs: int):
    """A belief after ``n_obs`` online Laplace updates on data from a random Theta, and 8 contexts."""
    rng = np.random.default_rng(n_obs)
    theta = rng.normal(size=(C + 1, F))
    belief = prior_belief(C, F)
    update = jax.jit(lambda b, x, o: laplace_update(b, x, o, n_outcomes=F))
    for _ in range(n_obs):
        x = rng.normal(size=C)
        belief = update(belief, jnp.asarray(x), int(rng.choice(F, p=_softmax(np.r_[x, 1] @ theta))))
    return belief, rng.normal(size=(8, C))


def _numpy_reference(mean, cov, n=200_000):
    z = np.random.default_rng(1).multivariate_normal(mean, cov, size=n)
    p = _softmax(z)
    q = p.mean(0)
    ambiguity = -(p * np.log(p)).sum(1).mean()
    return q, np.sum(q * np.log(q / PREF)) + ambiguity


@pytest.fixture(scope="module")
def problems():
    out = {}
    for n_obs in (0, 10, 40, 400):
        belief, contexts = _problem(n_obs)
        logits = [logit_gaussian(belief, jnp.asarray(x)) for x in contexts]
        refs = [_numpy_reference(np.asarray(lg.mean), np.asarray(lg.cov)) for lg in logits]
        out[n_obs] = (logits, refs)
    return out


@pytest.mark.parametrize("method,n_obs", sorted(BUDGETS))
def test_approximation_within_its_error_budget(problems, method, n_obs, record_property):
    logits, refs = problems[n_obs]
    integrals = get_integrals(method, **({"n_samples": 1024} if method == "mc" else {}))
    g_err, tv = [], []
    gaussian = jax.jit(integrals.gaussian)  # one program for the eight contexts (eagerly, each traced anew)
    for j, (lg, (q_ref, g_ref)) in enumerate(zip(logits, refs)):
        efe = efe_from_moments(gaussian(jax.random.PRNGKey(j), lg), jnp.log(PREF))
        g_err.append(abs(float(efe.G) - g_ref) / g_ref)
        tv.append(0.5 * np.abs(np.asarray(efe.q) - q_ref).sum())
    record_property("worst_relative_G_error", float(max(g_err)))
    record_property("worst_q_total_variation", float(max(tv)))
    g_budget, tv_budget = BUDGETS[(method, n_obs)]
    assert max(g_err) <= g_budget, f"{method} after {n_obs} observations: G error {max(g_err):.4f} > {g_budget}"
    assert max(tv) <= tv_budget, f"{method} after {n_obs} observations: q error {max(tv):.4f} > {tv_budget}"


def test_every_approximation_of_a_point_mass_is_exact():
    """With a vanishing covariance, q = softmax(m) and the ambiguity is H(q) (hand computed)."""
    n_out = 3
    q = np.array([0.7, 0.2, 0.1])
    mean = jnp.zeros(2 * n_out).at[n_out:].set(jnp.log(jnp.asarray(q)))
    belief = GaussianBelief(mean, 1e-10 * jnp.eye(2 * n_out))
    pref = np.array([0.8, 0.1, 0.1])
    for method in METHODS:
        if method == "laplace-bridge":
            continue  # the bridge's Dirichlet is not the point mass for unequal variances (next test)
        out = expected_free_energy(belief, jnp.zeros(1), pref, method=method, key=jax.random.PRNGKey(0))
        np.testing.assert_allclose(out.q, q, atol=1e-5, err_msg=method)
        np.testing.assert_allclose(out.ambiguity, -np.sum(q * np.log(q)), atol=1e-4, err_msg=method)


def test_laplace_bridge_closed_forms_against_dirichlet_draws():
    """q = alpha / alpha_0 and E H = psi(alpha_0 + 1) - sum q psi(alpha + 1), checked by 400k NumPy Dirichlet draws."""
    belief, contexts = _problem(10)
    lg = logit_gaussian(belief, jnp.asarray(contexts[0]))
    alpha = np.asarray(dirichlet_alpha(lg))
    out = get_integrals("laplace-bridge").gaussian(None, lg)
    p = np.random.default_rng(0).dirichlet(alpha, size=400_000)
    entropy = -(p * np.log(np.clip(p, 1e-300, None))).sum(1)
    np.testing.assert_allclose(out.q, p.mean(0), atol=4 * p.std(0).max() / np.sqrt(len(p)))
    np.testing.assert_allclose(out.ambiguity, entropy.mean(), atol=4 * entropy.std() / np.sqrt(len(p)))
    total = alpha.sum()
    np.testing.assert_allclose(out.ambiguity, digamma(total + 1) - np.sum(alpha / total * digamma(alpha + 1)), rtol=1e-12)


def test_sample_belief_mc_is_the_mean_over_its_draws_and_others_use_its_moments(rng):
    """MC over a sample belief = NumPy mean over its own draws; the rest see the moment-matched Gaussian."""
    draws = jnp.asarray(rng.normal(0.3, 0.8, size=(500, (C + 1) * F)))
    x = rng.normal(size=C)
    out = expected_free_energy(SampleBelief(draws), x, PREF, method="mc")
    z = np.asarray(draws).reshape(500, C + 1, F).transpose(0, 2, 1) @ np.r_[x, 1]
    p = _softmax(z)
    np.testing.assert_allclose(out.q, p.mean(0), rtol=1e-12)
    np.testing.assert_allclose(out.ambiguity, -(p * np.log(p)).sum(1).mean(), rtol=1e-12)
    gaussian = moment_belief(SampleBelief(draws))
    for method in ("laplace", "unscented", "probit", "laplace-bridge"):
        a = expected_free_energy(SampleBelief(draws), x, PREF, method=method)
        b = expected_free_energy(gaussian, x, PREF, method=method)
        np.testing.assert_allclose(a.G, b.G, rtol=1e-6, err_msg=method)


def test_bad_options_are_clear_errors():
    with pytest.raises(ValueError, match="unknown EFE approximation 'exact'"):
        get_integrals("exact")
    with pytest.raises(ValueError, match="n_samples"):
        get_integrals("mc", n_samples=0)
    with pytest.raises(ValueError, match="kappa"):
        get_integrals("unscented", kappa=-1.0)
    with pytest.raises(ValueError, match="unknown option\\(s\\) n_samples for EFE approximation 'laplace'; it takes none"):
        get_integrals("laplace", n_samples=64)
    with pytest.raises(ValueError, match="unknown option\\(s\\) kappa for EFE approximation 'mc'; it takes n_samples"):
        get_integrals("mc", kappa=1.0)
