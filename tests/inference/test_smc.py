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
    """Softmax arm, raw coordinates: the start is the prior (uniform weights); an update adds log softmax(x~ theta)[o].

    Without a resample (ESS above 1e-6) the weights after the update are the reweighted ones whatever the move
    did (an invariant kernel leaves the weights alone).
    """
    backend = get_backend("smc", n_features=C, n_outcomes=F, capacity=4, num_particles=64, ess_threshold=1e-6, contrast=False)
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
    ess = 1.0 / np.sum(np.exp(2 * expected)) / 64
    assert float(info.resampled) == 0.0 and float(info.ess) == pytest.approx(ess, rel=1e-10)
    assert 0.0 < float(info.accept_prob) <= 1.0  # the particles moved all the same
    assert not np.array_equal(np.asarray(new.particles), np.asarray(state.particles))
    assert int(new.history.count) == 1


@pytest.mark.parametrize("contrast", [True, False])
def test_carried_potentials_and_gradients_are_the_program_s(contrast):
    """After updates, resamples and moves, each particle's carried U and grad U equal the program's on the whole history."""
    from inference.backends import backend_spec
    from inference.coordinates import coordinates

    backend = get_backend("smc", n_features=C, n_outcomes=F, capacity=8, num_particles=32, ess_threshold=0.9, contrast=contrast)
    coords = coordinates(backend_spec("smc", n_features=C, n_outcomes=F, capacity=8), contrast, "smc")
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    update = jax.jit(backend.update)
    rng = np.random.default_rng(4)
    resampled = 0.0
    for i in range(6):
        state, info = update(jax.random.PRNGKey(i), state, jnp.asarray(rng.normal(size=C)), jnp.asarray(int(rng.integers(F))))
        resampled += float(info.resampled)
    assert resampled >= 1  # the bookkeeping went through a resample
    value, grad = jax.vmap(jax.value_and_grad(coords.potential), in_axes=(0, None))(state.particles, state.history)
    np.testing.assert_allclose(state.potentials, value, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(state.gradients, grad, rtol=1e-9, atol=1e-9)


def test_a_resample_resets_the_weights_and_the_step_size_adapts():
    """ess_threshold = 1 resamples at every update: equal weights after, an acceptance in (0, 1], the step size adapted."""
    backend = get_backend("smc", n_features=C, n_outcomes=F, capacity=4, num_particles=64, ess_threshold=1.0)
    state = backend.init(jax.random.PRNGKey(0), prior_belief(C, F))
    new, info = jax.jit(backend.update)(jax.random.PRNGKey(1), state, jnp.array([0.3, -1.2]), jnp.asarray(2))
    assert float(info.resampled) == 1.0 and 0.0 < float(info.accept_prob) <= 1.0
    np.testing.assert_allclose(new.log_weights, np.full(64, -np.log(64.0)), atol=1e-12)
    assert np.all(np.isfinite(np.asarray(new.particles))) and float(new.step_size) != float(state.step_size)
    expected = float(state.step_size) * np.exp(float(info.accept_prob) - 0.75)
    assert float(new.step_size) == pytest.approx(expected, rel=1e-12)


@pytest.mark.parametrize(
    "options",
    [
        {"num_particles": 0},
        {"num_moves": 0},
        {"num_leapfrog": 0},
        {"ess_threshold": 0.0},
        {"ess_threshold": 1.5},
        {"target_accept_prob": 1.0},
        {"target_accept_prob": 0.0},
        {"step_jitter": 1.0},
        {"step_jitter": -0.1},
        {"initial_step_size": 0.0},
    ],
)
def test_bad_smc_options_are_refused(options):
    with pytest.raises(ValueError, match="smc: (num_particles|need 0 < ess_threshold)"):
        get_backend("smc", n_features=C, n_outcomes=F, capacity=4, **options)
