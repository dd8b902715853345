"""The softmax contrasts (inference/coordinates.py) against the program and against the exact law of the class means.

The class mean ``c_r = (1/F) sum_f Theta_rf`` of each row is a posteriori exactly
``N(prior_mean, prior_var / F)`` whatever the data (the likelihood does not see
it); that is checked on a long NUTS run of the raw program (independent of the
coordinates) and on the draws of every back-end that uses the contrasts.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from inference import get_backend, prior_belief
from inference.backends import backend_spec
from inference.coordinates import contrast_basis, coordinates
from inference.history import append, empty_history

C, F = 2, 4


def _history(n=12, seed=0, capacity=16):
    rng = np.random.default_rng(seed)
    hist = empty_history(capacity, C)
    for x, o in zip(rng.normal(size=(n, C)), rng.integers(0, F, size=n), strict=True):
        hist = append(hist, jnp.asarray(x), jnp.asarray(o))
    return hist


def _contrasts(model="softmax_arm", **hyper):
    spec = backend_spec("nuts", model=model, n_features=C, n_outcomes=F, capacity=16, **hyper)
    return spec, coordinates(spec, None, "nuts")


def test_basis_is_orthonormal_and_sums_to_zero():
    q = contrast_basis(F)
    assert q.shape == (F, F - 1)
    np.testing.assert_allclose(q.T @ q, np.eye(F - 1), atol=1e-14)
    np.testing.assert_allclose(q.sum(0), 0.0, atol=1e-14)


def test_round_trip_and_the_potential_is_the_program_s_at_the_embedding():
    spec, coords = _contrasts()
    assert coords.name == "contrast" and coords.dim == (C + 1) * (F - 1) and coords.exact_dim == C + 1
    rng = np.random.default_rng(1)
    u = jnp.asarray(rng.normal(size=coords.dim))
    means = jnp.asarray(rng.normal(size=C + 1))
    theta = coords.to_flat(u, means)
    np.testing.assert_allclose(coords.from_flat(theta), u, atol=1e-12)  # the class means drop out
    np.testing.assert_allclose(np.asarray(theta).reshape(C + 1, F).mean(1), means, atol=1e-12)
    hist = _history()
    # The likelihood ignores the class means: U(theta) - U(embed(u)) is the prior's difference alone.
    shifted = float(spec.flat.potential(theta, hist) - coords.potential(u, hist))
    prior_part = 0.5 / 5.0 * (np.sum((np.asarray(theta) - 0.5) ** 2) - np.sum((np.asarray(coords.to_flat(u)) - 0.5) ** 2))
    assert shifted == pytest.approx(prior_part, abs=1e-10)


def test_gaussians_map_back_and_forth_and_the_prior_is_exact():
    _, coords = _contrasts()
    prior = prior_belief(C, F)
    back = coords.gaussian_to_flat(coords.gaussian_from_flat(prior))
    np.testing.assert_allclose(back.mean, prior.mean, atol=1e-12)
    np.testing.assert_allclose(back.cov, prior.cov, atol=1e-12)  # 5 (Q Q^T + 1 1^T / F) = 5 I
    np.testing.assert_allclose(coords.gaussian_from_flat(prior).cov, 5.0 * np.eye(coords.dim), atol=1e-12)


def test_structured_hessian_in_contrasts_is_autodiff_s():
    _, coords = _contrasts()
    hist = _history()
    u = jnp.asarray(np.random.default_rng(2).normal(size=coords.dim))
    expected = jax.hessian(lambda v: coords.potential(v, hist))(u)
    np.testing.assert_allclose(coords.hessian(hist)(u), expected, atol=1e-10)


def test_raw_coordinates_are_the_identity_and_contrast_needs_the_softmax_prior():
    spec, _ = _contrasts()
    raw = coordinates(spec, False, "nuts")
    assert raw.name == "raw" and raw.dim == spec.flat.dim and raw.exact_dim == 0
    spec_d = backend_spec("nuts", model="dirichlet_arm", n_features=C, n_outcomes=F, capacity=16)
    assert coordinates(spec_d, None, "nuts").name == "raw"  # the default takes contrasts only where they apply
    for backend in ("nuts", "smc", "vi"):
        with pytest.raises(ValueError, match=f"back-end '{backend}': contrast=True needs a model with the softmax layout"):
            get_backend(backend, model="dirichlet_arm", n_features=C, n_outcomes=F, capacity=4, contrast=True)


def _class_means(draws):
    return np.asarray(draws).reshape(-1, C + 1, F).mean(-1)  # (S, C + 1)


def _assert_class_means_are_the_prior_s(means, what):
    """Each row's class mean ~ N(0.5, 5 / F): mean within 4 standard errors, variance by a chi-square interval."""
    n = means.shape[0]
    sd = np.sqrt(5.0 / F)
    for r in range(C + 1):
        m = means[:, r]
        assert abs(m.mean() - 0.5) < 4 * sd / np.sqrt(n), (what, r, m.mean())
        lo, hi = stats.chi2.ppf([1e-4, 1 - 1e-4], n - 1) / (n - 1)
        assert lo < m.var(ddof=1) / sd**2 < hi, (what, r, m.var(ddof=1) / sd**2)


def test_class_means_of_a_long_raw_nuts_run_are_the_prior_s():
    """The fact the contrasts rest on, checked without them: NumPyro NUTS on the raw program."""
    from numpyro.infer import MCMC, NUTS

    from models.softmax_arm import softmax_arm

    hist = _history(n=16)
    mcmc = MCMC(NUTS(softmax_arm), num_warmup=500, num_samples=1000, num_chains=2, chain_method="vectorized", progress_bar=False)
    mcmc.run(jax.random.PRNGKey(0), hist.contexts, hist.outcomes, n_outcomes=F)
    theta = mcmc.get_samples()["theta"]
    # thinned by 4: the chains' draws are autocorrelated along the uninformed direction
    _assert_class_means_are_the_prior_s(_class_means(theta)[::4], "long nuts")


@pytest.mark.parametrize("name, options", [("smc", {"num_particles": 512}), ("nuts", {"num_samples": 600})])
def test_class_means_of_the_contrast_back_ends_are_exact(name, options):
    hist = _history(n=10)
    backend = get_backend(name, n_features=C, n_outcomes=F, capacity=16, **options)
    state = backend.init(jax.random.PRNGKey(3), prior_belief(C, F))
    update = jax.jit(backend.update)
    for i in range(10):
        state, _ = update(jax.random.PRNGKey(10 + i), state, hist.contexts[i], hist.outcomes[i])
    means = _class_means(backend.belief(state).draws)
    _assert_class_means_are_the_prior_s(means, name)


def test_the_contrast_vi_belief_carries_the_class_means_law():
    """The guide's Gaussian over the flat latent: every row's class mean has mean 0.5 and variance 5 / F exactly."""
    hist = _history(n=6)
    backend = get_backend("vi", n_features=C, n_outcomes=F, capacity=16, num_steps=20)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    for i in range(6):
        state, _ = backend.update(jax.random.PRNGKey(i), state, hist.contexts[i], hist.outcomes[i])
    belief = backend.belief(state)
    average = np.kron(np.eye(C + 1), np.ones((1, F)) / F)  # theta -> class means
    np.testing.assert_allclose(average @ np.asarray(belief.mean), 0.5, atol=1e-12)
    np.testing.assert_allclose(average @ np.asarray(belief.cov) @ average.T, (5.0 / F) * np.eye(C + 1), atol=1e-12)
