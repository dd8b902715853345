"""The logit-space Laplace against the D-dimensional Laplace of the NumPyro program."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from helpers import dense_laplace, gaussian_state_objective, program_objective
from inference import (
    GaussianBelief,
    get_backend,
    laplace_outcomes,
    laplace_update,
    logit_gaussian,
    prior_belief,
)
from inference.backends.base import NoInfo
from models import augment

C, F = 8, 14  # the paper's sizes: D = 126


def _paper_sequence(rng, n):
    """Contexts of norm about 1-3 and outcomes concentrated on a few labels, as at a real site."""
    x = rng.normal(scale=0.8, size=(n, C))
    o = rng.choice([2, 5, 5, 9], size=n)
    return x, o


def test_first_update_equals_program_laplace(rng):
    x, o = _paper_sequence(rng, 1)
    post = laplace_update(prior_belief(C, F), x[0], int(o[0]))
    mode, cov, _, grad = dense_laplace(program_objective(x, o, F), np.full(C * F + F, 0.5))
    np.testing.assert_allclose(post.mean, mode, atol=1e-8)
    np.testing.assert_allclose(post.cov, cov, atol=1e-8)
    assert np.max(np.abs(grad)) < 1e-8


@pytest.mark.slow
def test_sequential_updates_equal_dense_laplace_each_step(rng):
    """Each online step equals the D-dimensional Laplace from the previous Gaussian state, under 5 I."""
    x, o = _paper_sequence(rng, 8)
    belief = prior_belief(C, F)
    for t in range(len(o)):
        post = laplace_update(belief, x[t], int(o[t]))
        neg = gaussian_state_objective(belief, x[t], int(o[t]), F)
        mode, cov, _, _ = dense_laplace(neg, belief.mean)
        np.testing.assert_allclose(post.mean, mode, atol=1e-8, err_msg=f"step {t}")
        np.testing.assert_allclose(post.cov, cov, atol=1e-8, err_msg=f"step {t}")
        grad = jax.grad(neg)(post.mean)  # gradient of the D-dim objective at our mode
        assert float(jnp.max(jnp.abs(grad))) < 1e-8, f"step {t}"
        belief = post


def _plain_newton_residual(m, s, o, iters=50):
    """Undamped Newton in the dual variable from the fixed-point start (NumPy)."""
    e = np.eye(len(m))[o]
    softmax = lambda z: np.exp(z - z.max()) / np.exp(z - z.max()).sum()  # noqa: E731
    a = e - softmax(m)
    for _ in range(iters):
        p = softmax(m + s @ a)
        h = np.diag(p) - np.outer(p, p)
        a = a + np.linalg.solve(np.eye(len(m)) + h @ s, e - p - a)
    p = softmax(m + s @ a)
    return np.max(np.abs(e - p - a))


def test_damped_newton_converges_where_plain_newton_does_not():
    """After two updates under the paper's 5 I prior, full-step Newton oscillates for many outcomes."""
    x, o = _paper_sequence(np.random.default_rng(7), 4)
    belief = prior_belief(C, F)
    for t in range(2):
        belief = laplace_update(belief, x[t], int(o[t]))
    logit = logit_gaussian(belief, jnp.asarray(x[2]))
    m, s = np.asarray(logit.mean), np.asarray(logit.cov)
    plain = np.array([_plain_newton_residual(m, s, outcome) for outcome in range(F)])
    assert np.sum(plain > 1e-2) >= 5, plain
    sols = laplace_outcomes(belief, jnp.asarray(x[2]))
    assert float(jnp.max(sols.residual)) < 1e-10
    outcome = int(np.argmax(plain))
    mode, _, _, _ = dense_laplace(gaussian_state_objective(belief, x[2], outcome, F), belief.mean)
    np.testing.assert_allclose(sols.mode[outcome], augment(jnp.asarray(x[2])) @ mode.reshape(C + 1, F), atol=1e-8)


def test_evidence_and_information_gain_equal_dense_computation(rng):
    """log q(o) = log g(theta*) + D/2 log 2 pi - 1/2 log|A| and KL_o between D-dim Gaussians."""
    x, o = _paper_sequence(rng, 4)
    belief = prior_belief(C, F)
    for t in range(3):
        belief = laplace_update(belief, x[t], int(o[t]))
    sols = laplace_outcomes(belief, jnp.asarray(x[3]))
    d = belief.mean.shape[0]
    _, logdet_prior = np.linalg.slogdet(np.asarray(belief.cov))
    for outcome in (0, 5, 13):
        neg = gaussian_state_objective(belief, x[3], outcome, F)
        mode, cov, hess, _ = dense_laplace(neg, belief.mean)
        _, logdet_a = np.linalg.slogdet(hess)
        log_norm_prior = -0.5 * d * np.log(2 * np.pi) - 0.5 * logdet_prior
        log_evidence = -float(neg(jnp.asarray(mode))) + log_norm_prior + 0.5 * d * np.log(2 * np.pi) - 0.5 * logdet_a
        np.testing.assert_allclose(sols.log_evidence[outcome], log_evidence, atol=1e-9)
        prec = np.linalg.inv(np.asarray(belief.cov))
        diff = mode - np.asarray(belief.mean)
        kl = 0.5 * (np.trace(prec @ cov) - d + diff @ prec @ diff + logdet_prior - np.linalg.slogdet(cov)[1])
        np.testing.assert_allclose(sols.kl[outcome], kl, atol=1e-9)


def test_float32_runs_and_agrees_with_float64(rng):
    x, o = _paper_sequence(rng, 5)
    b64 = prior_belief(C, F)
    b32 = prior_belief(C, F, dtype=jnp.float32)
    for t in range(5):
        b64 = laplace_update(b64, x[t], int(o[t]))
        b32 = laplace_update(b32, jnp.asarray(x[t], jnp.float32), int(o[t]))
    assert b32.mean.dtype == jnp.float32
    np.testing.assert_allclose(b32.mean, b64.mean, atol=2e-3)
    np.testing.assert_allclose(b32.cov, b64.cov, atol=2e-3)


def test_backend_contract_jits_and_vmaps(rng):
    backend = get_backend("laplace")
    keys = jax.random.split(jax.random.PRNGKey(0), 4)
    state = jax.vmap(backend.init)(keys, prior_belief(2, 3, n_arms=4))
    x = jnp.asarray(rng.normal(size=(4, 2)))
    new, info = jax.jit(jax.vmap(backend.update))(keys, state, x, jnp.asarray([0, 1, 2, 0]))
    assert jax.tree.structure(new) == jax.tree.structure(state) and info == NoInfo()
    for k in range(4):
        single = laplace_update(GaussianBelief(state.mean[k], state.cov[k]), x[k], [0, 1, 2, 0][k])
        np.testing.assert_allclose(new.mean[k], single.mean, atol=1e-13)
    assert isinstance(backend.belief(new), GaussianBelief)


@pytest.mark.parametrize(
    "context, outcome, message",
    [
        (np.ones(3), 0, "does not fit"),
        (np.array([np.nan, 0.0]), 0, "NaN"),
        (np.zeros(2), 3, "0..2"),
        (np.zeros(2), -1, "0..2"),
        (np.zeros(2), 1.5, "integer"),
    ],
)
def test_update_rejects_bad_input(context, outcome, message):
    with pytest.raises(ValueError, match=message):
        laplace_update(prior_belief(2, 3), context, outcome)


def test_unknown_backend_name():
    with pytest.raises(ValueError, match="unknown back-end 'hmc'.*laplace"):
        get_backend("hmc")
