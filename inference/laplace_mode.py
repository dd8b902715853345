"""The Laplace approximation of one outcome, solved exactly in logit space.

For a logit Gaussian ``z ~ N(m, S)`` (``S = L L^T``) and an outcome ``o``, the
Laplace approximation of ``q(z | o) ∝ softmax(z)_o N(z; m, S)`` needs the mode

.. math::

    z^* = \\arg\\max_z \\; \\ell(z) = \\log \\operatorname{softmax}(z)_o
          - \\tfrac12 (z - m)^T S^{-1} (z - m).

We write ``z = m + S a`` (no ``S^{-1}`` is ever formed) and take damped Newton
steps in the dual variable ``a``:

.. math::

    r = e_o - p(z) - a, \\qquad H = \\operatorname{diag}(p) - p p^T, \\qquad
    (I + H S)\\, \\Delta a = r,

solved through the symmetric positive definite ``B = I + L^T H L`` (``I + H S``
is similar to ``B``), damped by an Armijo backtracking line search on ``ell``
over the step sizes ``1, 1/2, ..., 2^-11``: the largest that passes is taken.
Along a direction the quadratic term is a polynomial in ``t``,

.. math::

    (a + t\\,\\Delta a)^T (z - m + t\\,\\Delta z)
      = a^T (z - m) + t \\left[\\Delta a^T (z - m) + a^T \\Delta z\\right] + t^2\\, \\Delta a^T \\Delta z,

so each trial step costs one log-sum-exp, and the search stops at the first
step that passes (usually the full one). Within round-off of the mode, where
``ell`` cannot tell steps apart, the full step is taken. Plain full-step
Newton oscillates under the paper's wide prior. ``r`` is the gradient of
``ell`` in ``z``, so the loop stops when ``max |r| < tol``. The start is the
best of the step sizes ``1, ..., 2^-15`` along the fixed-point direction,
``a_0 = t (e_o - softmax(m))`` (all evaluated at once): the full fixed-point
step overshoots badly when ``S`` is large.

At the mode, with ``g = e_o - p(z^*)`` and ``R = chol(B)``:

.. math::

    \\log q(o) &= \\log p_o(z^*) - \\tfrac12 g^T S g - \\tfrac12 \\log\\det(I + H S), \\\\
    \\mathrm{KL}_o &= \\tfrac12 \\left[ \\operatorname{tr}((I + H S)^{-1}) - F
                     + g^T S g + \\log\\det(I + H S) \\right],

the paper's Laplace evidence (its eq. 13) and the information gain
``KL(q(theta | o) || q(theta))``, both exact F x F forms of the D-dimensional
computation (docs/design.md, section 3).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from inference.logit_space import LogitGaussian
from inference.triangular import back_substitution_transposed, forward_substitution

#: Step sizes tried by the line search, largest first.
_STEPS = 0.5 ** jnp.arange(12.0)
_ARMIJO = 1e-4
_ROUNDOFF = 100.0
#: Step sizes tried along the fixed-point direction for the start.
_START_STEPS = 0.5 ** jnp.arange(16.0)


class OutcomeLaplace(NamedTuple):
    """Laplace approximation of ``q(z | o)`` for one outcome.

    Attributes
    ----------
    mode : (F,) the posterior mode ``z*``.
    g : (F,) ``e_o - softmax(z*)``; the mode is ``m + S g``.
    weight : (F, F) ``(I + H S)^{-1} H``, symmetric; the posterior logit
        covariance is ``S - S W S``.
    log_evidence : () raw Laplace ``log q(o)`` (not normalised over o).
    kl : () ``KL(q(theta | o) || q(theta))``.
    residual : () ``max |r|`` at exit (the gradient in z).
    n_iter : () Newton iterations taken.
    """

    mode: Array
    g: Array
    weight: Array
    log_evidence: Array
    kl: Array
    residual: Array
    n_iter: Array


def default_tolerance(dtype) -> float:
    """Stopping tolerance on ``max |r|``: 1e-11 in float64, 1e-5 in float32."""
    return 1e-11 if jnp.finfo(dtype).bits >= 64 else 1e-5


def _objective(z: Array, a: Array, m: Array, outcome: Array) -> Array:
    """``ell`` at ``z = m + S a``: uses ``(z - m)^T S^{-1} (z - m) = a . (z - m)``."""
    return z[outcome] - jax.nn.logsumexp(z) - 0.5 * jnp.dot(a, z - m)


def row_outer_products(chol: Array) -> Array:
    """``O[f] = l_f l_f^T`` for the rows ``l_f`` of ``L``: ``L^T diag(p) L = sum_f p_f O[f]``.

    Formed once per arm (shared by its F outcomes and every Newton iteration),
    it turns the ``F x F`` product ``L^T diag(p) L`` of each outcome into one
    contraction over ``f``.
    """
    return chol[:, :, None] * chol[:, None, :]


def _factor(logit: LogitGaussian, outer: Array, p: Array) -> Array:
    """``chol(B)`` with ``B = I + L^T H L = I + sum_f p_f O[f] - (L^T p)(L^T p)^T``."""
    u = logit.chol.T @ p
    b = jnp.eye(p.shape[0], dtype=p.dtype) + jnp.tensordot(p, outer, axes=1) - jnp.outer(u, u)
    return jax.lax.linalg.cholesky(0.5 * (b + b.T), symmetrize_input=False)


def _newton_direction(logit: LogitGaussian, outer: Array, p: Array, r: Array) -> Array:
    """Solve ``(I + H S) da = r`` as ``da = L^{-T} R^{-T} R^{-1} L^T r`` with ``R = chol(B)``."""
    chol_b = _factor(logit, outer, p)
    w = back_substitution_transposed(chol_b, forward_substitution(chol_b, logit.chol.T @ r))
    return back_substitution_transposed(logit.chol, w)


def solve_outcome(logit: LogitGaussian, outcome: Array, *, tol: float | None = None, max_iter: int = 50) -> OutcomeLaplace:
    """Damped Newton for the Laplace mode of outcome ``outcome`` and its quantities.

    Parameters
    ----------
    logit : LogitGaussian of shape (F,), (F, F)
    outcome : int scalar in ``0..F-1``
    tol : float, optional
        Stop when ``max |r| < tol``; :func:`default_tolerance` by default.
    max_iter : int
        Upper bound on Newton iterations.

    Returns
    -------
    OutcomeLaplace
    """
    m, s = logit.mean, logit.cov
    n_out = m.shape[0]
    tol = default_tolerance(m.dtype) if tol is None else tol
    e_o = jax.nn.one_hot(outcome, n_out, dtype=m.dtype)
    steps = _STEPS.astype(m.dtype)
    outer = row_outer_products(logit.chol)
    eps = jnp.finfo(m.dtype).eps

    def residual(a, z):
        return e_o - jax.nn.softmax(z) - a

    def cond(carry):
        _, _, res, it = carry
        return (jnp.max(jnp.abs(res)) > tol) & (it < max_iter)

    def along(a, z, da, dz):
        """``t -> ell(a + t da)``, the quadratic term in closed form (one log-sum-exp per ``t``)."""
        q0, q1, q2 = jnp.dot(a, z - m), jnp.dot(da, z - m) + jnp.dot(a, dz), jnp.dot(da, dz)
        z_o, dz_o = jnp.dot(e_o, z), jnp.dot(e_o, dz)

        def ell(t):
            t_ = t[..., None]
            return z_o + t * dz_o - jax.nn.logsumexp(z + t_ * dz, axis=-1) - 0.5 * (q0 + t * (q1 + t * q2))

        return ell

    def body(carry):
        a, z, res, it = carry
        da = _newton_direction(logit, outer, jax.nn.softmax(z), res)
        dz = s @ da
        ell0 = _objective(z, a, m, outcome)
        gain = jnp.dot(res, dz)  # predicted increase of ell for the full step
        ell = along(a, z, da, dz)

        def armijo(k):
            return ell(steps[k]) >= ell0 + _ARMIJO * steps[k] * gain

        # Backtrack from the full step; within round-off of the mode ell cannot tell
        # steps apart, so the full step is taken there. No step passing: the smallest.
        first = armijo(0) | (gain <= _ROUNDOFF * eps * (1.0 + jnp.abs(ell0)))
        k, _ = jax.lax.while_loop(
            lambda c: ~c[1] & (c[0] < steps.shape[0] - 1),
            lambda c: (c[0] + 1, armijo(c[0] + 1)),
            (jnp.asarray(0), first),
        )
        t = steps[k]
        a_new, z_new = a + t * da, z + t * dz
        return a_new, z_new, residual(a_new, z_new), it + 1

    da0 = e_o - jax.nn.softmax(m)
    start_steps = _START_STEPS.astype(m.dtype)
    t0 = start_steps[jnp.argmax(along(jnp.zeros_like(m), m, da0, s @ da0)(start_steps))]
    a0 = t0 * da0
    z0 = m + s @ a0
    a, z, res, n_iter = jax.lax.while_loop(cond, body, (a0, z0, residual(a0, z0), jnp.asarray(0)))

    p = jax.nn.softmax(z)
    g = e_o - p
    chol_b = _factor(logit, outer, p)
    h = jnp.diag(p) - jnp.outer(p, p)
    chol_b_inv_t = forward_substitution(chol_b, jnp.eye(n_out, dtype=m.dtype))  # row i: R^{-1} e_i, so this is R^{-T}
    v = chol_b_inv_t.T @ (logit.chol.T @ h)  # R^{-1} L^T H
    weight = h - v.T @ v  # (I + H S)^{-1} H, by Woodbury
    log_det = 2.0 * jnp.sum(jnp.log(jnp.diag(chol_b)))
    trace_inv = jnp.sum(chol_b_inv_t * chol_b_inv_t)  # tr(B^{-1}) = tr((I + H S)^{-1}) = ||R^{-1}||_F^2
    quad = g @ s @ g
    log_evidence = jax.nn.log_softmax(z)[outcome] - 0.5 * quad - 0.5 * log_det
    kl = 0.5 * (trace_inv - n_out + quad + log_det)
    return OutcomeLaplace(z, g, weight, log_evidence, kl, jnp.max(jnp.abs(res)), n_iter)


def solve_all_outcomes(logit: LogitGaussian, **kwargs) -> OutcomeLaplace:
    """:func:`solve_outcome` for every ``o in 0..F-1`` (leading axis F), sharing ``chol(S)``."""
    outcomes = jnp.arange(logit.mean.shape[0])
    return jax.vmap(lambda o: solve_outcome(logit, o, **kwargs))(outcomes)
