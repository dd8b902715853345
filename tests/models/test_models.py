"""The softmax arm program and the parameter layout, against SciPy densities."""

import jax
import jax.numpy as jnp
import numpy as np
import numpyro
import scipy.special
import scipy.stats
from numpyro.infer.util import log_density

from models import augment, flatten_theta, logits, n_params, sizes_from_dim, unflatten_theta
from models.softmax_arm import softmax_arm


def test_layout_round_trip_and_order(rng):
    theta = rng.normal(size=(4, 3))  # C = 3, F = 3
    flat = flatten_theta(jnp.asarray(theta))
    assert flat.shape == (12,)
    assert float(flat[1 * 3 + 2]) == theta[1, 2]  # row-major: theta[c * F + f]
    np.testing.assert_array_equal(unflatten_theta(flat, 3), theta)
    assert n_params(3, 3) == 12 and sizes_from_dim(12, 3) == 3


def test_logits_use_last_row_as_bias(rng):
    theta, x = rng.normal(size=(3, 4)), rng.normal(size=2)
    np.testing.assert_allclose(logits(jnp.asarray(theta), jnp.asarray(x)), x @ theta[:2] + theta[2], atol=1e-14)
    np.testing.assert_array_equal(augment(jnp.asarray(x)), np.r_[x, 1.0])


def test_program_log_density_matches_scipy(rng):
    n_obs, c, f = 7, 2, 4
    x, theta = rng.normal(size=(n_obs, c)), rng.normal(size=(c + 1, f))
    o = rng.integers(0, f, size=n_obs)
    lp, _ = log_density(softmax_arm, (jnp.asarray(x), jnp.asarray(o)), {"n_outcomes": f}, {"theta": jnp.asarray(theta)})
    z = x @ theta[:c] + theta[c]
    ref = scipy.stats.norm(0.5, np.sqrt(5.0)).logpdf(theta).sum() + (z[np.arange(n_obs), o] - scipy.special.logsumexp(z, axis=1)).sum()
    np.testing.assert_allclose(float(lp), ref, rtol=1e-12)


def test_mask_gives_zero_log_likelihood_to_padding(rng):
    x = jnp.asarray(rng.normal(size=(5, 2)))
    o = jnp.asarray([0, 1, 2, 0, 1])
    theta = {"theta": jnp.asarray(rng.normal(size=(3, 3)))}
    mask = jnp.asarray([True, True, True, False, False])
    full, _ = log_density(softmax_arm, (x[:3], o[:3]), {"n_outcomes": 3}, theta)
    padded, _ = log_density(softmax_arm, (x, o), {"n_outcomes": 3, "mask": mask}, theta)
    np.testing.assert_allclose(float(padded), float(full), rtol=1e-13)


def test_program_samples_theta_of_the_documented_shape():
    seeded = numpyro.handlers.seed(softmax_arm, jax.random.PRNGKey(0))
    trace = numpyro.handlers.trace(seeded).get_trace(jnp.zeros((4, 8)), n_outcomes=14)
    assert trace["theta"]["value"].shape == (9, 14)
    assert trace["outcome"]["value"].shape == (4,)
