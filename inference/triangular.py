"""Triangular solves for many small systems, as unrolled substitution.

The logit-space Laplace (:mod:`inference.laplace_mode`) solves one ``F x F``
triangular system per arm, outcome, run and Newton iteration: 14,000 systems of
size 14 per step of a 100-run experiment. ``jax.scipy.linalg.solve_triangular``
lowers a batch of them on the CPU to one LAPACK call per system, whose fixed
cost dominates at this size. Forward substitution

.. math::

    x_k = b_k / L_{kk}, \\qquad b_i \\leftarrow b_i - L_{ik} x_k \\quad (i > k), \\qquad k = 0, \\dots, F - 1,

unrolled over the static ``F`` is a chain of elementwise operations over the
whole batch, which XLA fuses: about four times faster than LAPACK at 14,000
systems on 2 CPU cores and as fast at 140 (measured, ``aif-cmab bench``). Back
substitution for ``L^T x = b`` runs the same recurrence from the last row.

The recurrence is written by columns: step ``k`` updates the unsolved rest of
``b`` as one vector, so the unrolled program has ``O(F)`` operations rather
than the ``O(F^2)`` scalar ones of the row-by-row form. The run time is the
same, and the program JAX traces, batches (once per ``vmap`` level, twice per
batched ``while_loop``) and XLA compiles is a third the size: at the paper's
sizes the EFE of all arms at 100 runs traced in 1.1 s instead of 2.5 s and
compiled in 2.5 s instead of 4.1 s (2 cores). The products and differences
are LAPACK ``trsv``'s, in another order, so the result agrees to round-off;
the tests check it against ``solve_triangular``.
"""

import jax.numpy as jnp
from jax import Array


def forward_substitution(lower: Array, rhs: Array) -> Array:
    """Solve ``L x = b`` for lower-triangular ``L``.

    Column-oriented: ``x_k = b_k / L_kk``, then ``b_{k+1:} -= L_{k+1:, k} x_k``
    on the rows still unsolved (the same products and differences as the
    row-oriented recurrence, in another order).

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
    rest = jnp.broadcast_to(rhs, jnp.broadcast_shapes(lower.shape[:-1], rhs.shape))
    xs: list[Array] = []
    for k in range(n):
        x_k = rest[..., 0] / lower[..., k, k]
        xs.append(x_k)
        rest = rest[..., 1:] - lower[..., k + 1 :, k] * x_k[..., None]
    return jnp.stack(xs, axis=-1)


def back_substitution_transposed(lower: Array, rhs: Array) -> Array:
    """Solve ``L^T x = b`` for lower-triangular ``L`` (``L^T`` is upper-triangular).

    .. math::

        x_i = \\Big(b_i - \\sum_{k > i} L_{ki} x_k\\Big) / L_{ii}, \\qquad i = F - 1, \\dots, 0,

    column-oriented as :func:`forward_substitution`: ``x_i = b_i / L_ii``, then
    ``b_{:i} -= L_{i, :i} x_i``.

    Parameters
    ----------
    lower : Array, shape (..., F, F)
    rhs : Array, shape (..., F)

    Returns
    -------
    Array, shape (..., F)
    """
    n = lower.shape[-1]
    rest = jnp.broadcast_to(rhs, jnp.broadcast_shapes(lower.shape[:-1], rhs.shape))
    xs: list[Array | None] = [None] * n
    for i in reversed(range(n)):
        x_i = rest[..., i] / lower[..., i, i]
        xs[i] = x_i
        rest = rest[..., :i] - lower[..., i, :i] * x_i[..., None]
    return jnp.stack(xs, axis=-1)
