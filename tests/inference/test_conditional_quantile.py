"""The conditional Monte Carlo quantile of Bayes-UCB against SciPy, NumPy's Gaussian conditioning and long plain Monte Carlo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.special import expit, logsumexp
from scipy.stats import norm

from inference.conditional_quantile import conditional_offsets, conditional_quantile, mixture_quantile
from inference.logit_space import LogitGaussian

F = 4
LEVELS = (0.02, 0.3, 0.5, 0.7, 0.9, 0.99, 1 - 1 / 150, 0.999)


def _logits(seed=0):
    """A correlated 4-label logit Gaussian (the target's logit has sd 1.3, correlation up to 0.6 with the others)."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(F, F))
    cov = a @ a.T / F + 0.4 * np.eye(F)
    mean = np.array([0.4, -0.3, 0.1, -1.0])
    return LogitGaussian(jnp.asarray(mean), jnp.asarray(cov), jnp.linalg.cholesky(jnp.asarray(cov)))


@pytest.mark.parametrize("level", LEVELS)
def test_mixture_quantile_is_the_root_of_the_mixture_cdf(level):
    """Six Newton steps on the log tail give SciPy's root of (1/M) sum_s Phi((c - a_s) / sigma) = level to 1e-9."""
    rng = np.random.default_rng(1)
    offsets = np.concatenate([rng.normal(-2.0, 1.5, 100), rng.normal(1.5, 0.3, 28)])  # two clusters, as absent/present labels give
    scale = 0.7
    exact = brentq(lambda c: norm.cdf((c - offsets) / scale).mean() - level, -30, 30, xtol=1e-14)
    got = float(mixture_quantile(jnp.asarray(offsets), jnp.asarray(scale), jnp.asarray(level)))
    np.testing.assert_allclose(got, exact, atol=1e-9)


def test_offsets_are_numpy_s_gaussian_conditioning():
    """a_s = E[z_p | z_-p] - LSE(z_-p) and sigma_c^2 = Var[z_p | z_-p], by NumPy's block formula S_p,-p S_-p,-p^-1."""
    logits, target = _logits(), 2
    z = np.random.default_rng(2).normal(size=(5, F))
    offsets, scale = conditional_offsets(logits, jnp.asarray(z), target)
    cov, mean = np.asarray(logits.cov), np.asarray(logits.mean)
    rest = [f for f in range(F) if f != target]
    weights = np.linalg.solve(cov[np.ix_(rest, rest)], cov[rest, target])
    cond_mean = mean[target] + (z[:, rest] - mean[rest]) @ weights
    cond_var = cov[target, target] - cov[target, rest] @ weights
    np.testing.assert_allclose(offsets, cond_mean - logsumexp(z[:, rest], axis=1), rtol=1e-12)
    np.testing.assert_allclose(float(scale) ** 2, cond_var, rtol=1e-12)


def test_levels_zero_and_one_are_the_ends_of_the_support():
    logits = _logits()
    z = logits.mean + jax.random.normal(jax.random.PRNGKey(0), (64, F)) @ logits.chol.T
    assert float(conditional_quantile(logits, z, 0, jnp.asarray(0.0))) == 0.0
    assert float(conditional_quantile(logits, z, 0, jnp.asarray(1.0))) == 1.0


def _plain_quantiles(logits, target, levels, n, seed):
    """NumPy: the empirical quantiles of softmax(z)_target from n draws of z (the reference, independent of JAX)."""
    z = np.asarray(logits.mean) + np.random.default_rng(seed).standard_normal((n, F)) @ np.asarray(logits.chol).T
    return np.quantile(expit(z[:, target] - logsumexp(np.delete(z, target, axis=1), axis=1)), levels)


def test_conditional_quantile_is_unbiased_for_the_plain_monte_carlo_quantile():
    """Over 32 keys of 4096 draws the mean estimate is within 4 standard errors (about 0.002) of NumPy's quantile
    from 2,000,000 draws (whose own error is about 2e-4) at every level: no bias beyond Monte Carlo's."""
    logits, target = _logits(), 0
    levels = np.array([0.3, 0.5, 0.9, 0.99, 1 - 1 / 150])
    reference = _plain_quantiles(logits, target, levels, 2_000_000, 3)

    def estimate(key):
        z = logits.mean + jax.random.normal(key, (4096, F)) @ logits.chol.T
        return jax.vmap(lambda q: conditional_quantile(logits, z, target, q))(jnp.asarray(levels))

    got = np.asarray(jax.jit(jax.vmap(estimate))(jax.random.split(jax.random.PRNGKey(4), 32)))
    se = got.std(axis=0, ddof=1) / np.sqrt(len(got))
    assert np.all(np.abs(got.mean(axis=0) - reference) < 4 * se + 2e-4), (got.mean(axis=0) - reference, se)


def test_128_conditional_draws_beat_1024_plain_draws_in_the_tail():
    """The design's claim (docs/design.md, section 3): at levels 0.99 and 1 - 1/150, the root-mean-square error over 200 keys
    of the conditional quantile from 128 draws is below that of the empirical quantile of 1024 draws."""
    logits, target = _logits(5), 1
    levels = jnp.asarray([0.99, 1 - 1 / 150])
    reference = _plain_quantiles(logits, target, np.asarray(levels), 2_000_000, 6)

    def both(key):
        k1, k2 = jax.random.split(key)
        z_cond = logits.mean + jax.random.normal(k1, (128, F)) @ logits.chol.T
        z_plain = logits.mean + jax.random.normal(k2, (1024, F)) @ logits.chol.T
        cond = jax.vmap(lambda q: conditional_quantile(logits, z_cond, target, q))(levels)
        return cond, jnp.quantile(jax.nn.softmax(z_plain, axis=-1)[:, target], levels)

    cond, plain = jax.jit(jax.vmap(both))(jax.random.split(jax.random.PRNGKey(7), 200))
    rmse_cond = np.sqrt(((np.asarray(cond) - reference) ** 2).mean(0))
    rmse_plain = np.sqrt(((np.asarray(plain) - reference) ** 2).mean(0))
    assert np.all(rmse_cond < rmse_plain), (rmse_cond, rmse_plain)
