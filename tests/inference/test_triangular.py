"""Unrolled substitution against LAPACK's triangular solve (jax.scipy.linalg.solve_triangular)."""

import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.linalg import solve_triangular

from inference.laplace_mode import row_outer_products
from inference.triangular import back_substitution_transposed, forward_substitution


def _lower(rng, batch, n):
    """Cholesky factors of random SPD matrices with condition numbers up to about 1e4."""
    a = rng.normal(size=batch + (n, n))
    scales = np.logspace(0, 2, n)
    spd = (a * scales) @ np.swapaxes(a * scales, -1, -2) + 1e-2 * np.eye(n)
    return jnp.asarray(np.linalg.cholesky(spd))


@pytest.mark.parametrize("n", [1, 3, 14])
def test_substitutions_match_lapack(rng, n):
    lower = _lower(rng, (5, 4), n)
    rhs = jnp.asarray(rng.normal(size=(5, 4, n)))
    forward = np.asarray(forward_substitution(lower, rhs))
    back = np.asarray(back_substitution_transposed(lower, rhs))
    for idx in np.ndindex(5, 4):
        ref_f = np.asarray(solve_triangular(lower[idx], rhs[idx], lower=True))
        ref_b = np.asarray(solve_triangular(lower[idx].T, rhs[idx], lower=False))
        # relative to the solution's size: both are backward stable, the order of summation differs
        np.testing.assert_allclose(forward[idx], ref_f, rtol=0, atol=1e-12 * np.max(np.abs(ref_f)))
        np.testing.assert_allclose(back[idx], ref_b, rtol=0, atol=1e-12 * np.max(np.abs(ref_b)))


def test_substitution_ignores_the_upper_triangle_and_broadcasts(rng):
    lower = _lower(rng, (), 6)
    garbage = lower + jnp.triu(jnp.asarray(rng.normal(size=(6, 6))), 1)
    rhs = jnp.asarray(rng.normal(size=(3, 6)))  # three right-hand sides against one factor
    np.testing.assert_allclose(forward_substitution(garbage, rhs), np.linalg.solve(np.asarray(lower), np.asarray(rhs).T).T, rtol=1e-11)


@pytest.mark.parametrize("n", [1, 2, 14])
def test_substitution_on_the_identity_is_the_transposed_inverse_and_gives_the_trace_of_the_inverse(rng, n):
    """The Laplace mode's ``tr(B^{-1}) = ||R^{-1}||_F^2``, from one substitution with the identity's rows as right-hand sides."""
    lower = _lower(rng, (7,), n)
    rows = forward_substitution(lower[:, None], jnp.eye(n))  # row j solves L x = e_j (batch dims (7, 1) against (n,))
    inverse = np.linalg.inv(np.asarray(lower))
    np.testing.assert_allclose(rows, np.swapaxes(inverse, -1, -2), rtol=0, atol=1e-12 * np.max(np.abs(inverse)))
    spd = np.asarray(lower @ jnp.swapaxes(lower, -1, -2))
    np.testing.assert_allclose(jnp.sum(rows * rows, axis=(-2, -1)), np.trace(np.linalg.inv(spd), axis1=-2, axis2=-1), rtol=1e-9)


def test_row_outer_products_give_the_weighted_gram(rng):
    lower = _lower(rng, (), 14)
    p = jnp.asarray(rng.dirichlet(np.ones(14)))
    gram = jnp.tensordot(p, row_outer_products(lower), axes=1)
    np.testing.assert_allclose(gram, lower.T @ jnp.diag(p) @ lower, rtol=1e-12, atol=1e-12 * float(jnp.max(jnp.abs(gram))))
