"""The SMC back-end's parts against hand computations: resampling counts, the weight update, the start, the options.

Its posterior against a long NUTS run is in test_backends.py (BUDGETS), and
against the Dirichlet closed form and the pooled reference in
tests/models/test_arm_models.py.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from inference import get_backend, prior_belief
from inference.backends.smc import systematic_resample

C, F = 2, 3


def test_systematic_resampling_takes_each_particle_floor_or_ceil_of_n_w_times():
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.full(40, 0.3))
    n = 200
    for seed in range(20):
        idx = np.asarray(systematic_resample(jax.random.PRNGKey(seed), jnp.log(jnp.asarray(w)), n))
        counts = np.bincount(idx, minlength=w.size)
        assert counts.sum() == n
        assert np.all(counts >= np.floor(n * w) - 1e-9) and np.all(counts <= np.ceil(n * w) + 1e-9), (seed, counts, n * w)
    equal = np.asarray(systematic_resample(jax.random.PRNGKey(0), jnp.full(8, -jnp.log(8.0)), 8))
    assert sorted(equal.tolist()) == list(range(8))  # equal weights: every particle once


def test_start_is_the_prior_and_one_observation_reweights_by_its_likelihood():
    """Softmax arm: the start is the prior itself (uniform weights); an update without a move adds log softmax(x~ theta)[o]."""
    backend = get_backend("smc", n_features=C, n_outcomes=F, capacity=4, num_particles=64, ess_threshold=1e-6)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    np.testing.assert_allclose(state.log_weights, np.full(64, -np.log(64.0)), atol=1e-10)
    x, o = jnp.array([0.3, -1.2]), 2
    new, info = backend.update(jax.random.PRNGKey(1), state, x, jnp.asarray(o))
    theta = np.asarray(state.particles).reshape(64, C + 1, F)
    z = np.einsum("c,pcf->pf", np.r_[np.asarray(x), 1.0], theta)
    loglik = z[:, o] - np.log(np.exp(z).sum(1))
    expected = np.asarray(state.log_weights) + loglik
    expected -= np.log(np.exp(expected).sum())
    np.testing.assert_allclose(new.log_weights, expected, atol=1e-10)
    np.testing.assert_array_equal(new.particles, state.particles)  # no move: the ESS stayed above 1e-6
    ess = 1.0 / np.sum(np.exp(2 * expected)) / 64
    assert float(info.resampled) == 0.0 and float(info.ess) == pytest.approx(ess, rel=1e-10)
    assert np.isnan(float(info.accept_prob))
    assert int(new.history.count) == 1


def test_a_move_resets_the_weights_and_keeps_the_particles_finite():
    """ess_threshold = 1 moves at every update: equal weights after, an acceptance in (0, 1], the step size adapted."""
    backend = get_backend("smc", n_features=C, n_outcomes=F, capacity=4, num_particles=64, ess_threshold=1.0)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    new, info = jax.jit(backend.update)(jax.random.PRNGKey(1), state, jnp.array([0.3, -1.2]), jnp.asarray(2))
    assert float(info.resampled) == 1.0 and 0.0 < float(info.accept_prob) <= 1.0
    np.testing.assert_allclose(new.log_weights, np.full(64, -np.log(64.0)), atol=1e-12)
    assert np.all(np.isfinite(np.asarray(new.particles))) and float(new.step_size) != float(state.step_size)
    assert not np.array_equal(np.asarray(new.particles), np.asarray(state.particles))


@pytest.mark.parametrize(
    "options",
    [
        {"num_particles": 0},
        {"num_moves": 0},
        {"num_leapfrog": 0},
        {"ess_threshold": 0.0},
        {"ess_threshold": 1.5},
        {"target_accept_prob": 1.0},
    ],
)
def test_bad_smc_options_are_refused(options):
    with pytest.raises(ValueError, match="num_particles|ess_threshold"):
        get_backend("smc", n_features=C, n_outcomes=F, capacity=4, **options)
