"""Triangular solves for many small systems, as unrolled substitution.

The logit-space Laplace (:mod:`inference.laplace_mode`) solves one ``F x F``
triangular system per arm, outcome, run and Newton iteration: 14,000 systems of
size 14 per step of a 100-run experiment. ``jax.scipy.linalg.solve_triangular``
lowers a batch of them on the CPU to one LAPACK call per system, whose fixed
cost dominates at this size. Forward substitution

.. math::

    x_i = \\Big(b_i - \\sum_{k < i} L_{ik} x_k\\Big) / L_{ii}, \\qquad i = 0, \\dots, F - 1,

unrolled over the static ``F`` is a chain of elementwise operations over the
whole batch, which XLA fuses: about four times faster at 14,000 systems on
2 CPU cores and as fast at 140 (measured, ``aif-cmab bench``). Back substitution
for ``L^T x = b`` runs the same recurrence from the last row. The arithmetic
is that of LAPACK's ``trsv`` (the same operations in the same order up to
summation order), so the result agrees to round-off; the tests check it against
``solve_triangular``.
"""

import jax.numpy as jnp
from jax import Array


def forward_substitution(lower: Array, rhs: Array) -> Array:
    """Solve ``L x = b`` for lower-triangular ``L``.

    Parameters
    ----------
    lower : Array, shape (..., F, F)
        Lower-triangular with a non-zero diagonal (entries above it are ignored).
    rhs : Array, shape (..., F)
        Batch dimensions broadcast against those of ``lower``.

    Returns
    -------
    Array, shape (..., F)
    """
    n = lower.shape[-1]
    xs: list[Array] = []
    for i in range(n):
        acc = rhs[..., i]
        for k in range(i):
            acc = acc - lower[..., i, k] * xs[k]
        xs.append(acc / lower[..., i, i])
    return jnp.stack(xs, axis=-1)


def back_substitution_transposed(lower: Array, rhs: Array) -> Array:
    """Solve ``L^T x = b`` for lower-triangular ``L`` (``L^T`` is upper-triangular).

    .. math::

        x_i = \\Big(b_i - \\sum_{k > i} L_{ki} x_k\\Big) / L_{ii}, \\qquad i = F - 1, \\dots, 0.

    Parameters
    ----------
    lower : Array, shape (..., F, F)
    rhs : Array, shape (..., F)

    Returns
    -------
    Array, shape (..., F)
    """
    n = lower.shape[-1]
    xs: list[Array | None] = [None] * n
    for i in reversed(range(n)):
        acc = rhs[..., i]
        for k in range(i + 1, n):
            acc = acc - lower[..., k, i] * xs[k]
        xs[i] = acc / lower[..., i, i]
    return jnp.stack(xs, axis=-1)


def lower_inverse_sq_norm(lower: Array) -> Array:
    """``||L^{-1}||_F^2 = tr((L L^T)^{-1})`` by forward substitution on the identity.

    Column ``j`` of ``L^{-1}`` is zero above row ``j``, so only the lower
    triangle is computed: ``F (F + 1) / 2`` entries.

    Parameters
    ----------
    lower : Array, shape (..., F, F)

    Returns
    -------
    Array, shape (...)
    """
    n = lower.shape[-1]
    total = jnp.zeros(lower.shape[:-2], dtype=lower.dtype)
    for j in range(n):
        col: dict[int, Array] = {j: 1.0 / lower[..., j, j]}
        for i in range(j + 1, n):
            acc = -lower[..., i, j] * col[j]
            for k in range(j + 1, i):
                acc = acc - lower[..., i, k] * col[k]
            col[i] = acc / lower[..., i, i]
        total = total + sum(c * c for c in col.values())
    return total
