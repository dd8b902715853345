r"""Batch Laplace back-end: MAP and Hessian over the arm's whole history, from the NumPyro program.

After each observation the belief is the Laplace approximation of the full
posterior ``p(theta | D_k)`` of the arm's history ``D_k``, computed from the
prior (not by chaining one-observation updates as the online back-end does):

.. math::

    \hat\theta = \arg\min_\theta U(\theta), \qquad
    U(\theta) = -\log p(\theta) - \sum_{n \in D_k} \log p(o_n \mid \theta, x_n),
    \qquad \Sigma = \big(\nabla^2 U(\hat\theta)\big)^{-1},

with ``U`` the NumPyro program's potential energy
(:mod:`inference.model_density`). ``U`` is convex for the softmax and
logistic arms (a log-concave likelihood and a Gaussian prior), so Newton's
method with a backtracking line search, ``theta <- theta - t H^{-1} grad U``
with ``t in {1, 1/2, ..., 2^-11}`` the largest that decreases ``U``
(Armijo; within round-off of the minimum, where ``U`` cannot tell steps
apart, the full step), converges; each solve starts from the previous MAP, so few
iterations are needed, fewer still after a first step with the previous
covariance (:func:`warm_start`). For a model that is not log-concave (a Dirichlet in
stick-breaking coordinates, a hierarchical prior) ``H`` may be indefinite
away from the mode: the step then uses ``H + tau I`` with the smallest shift
of a doubling ladder that makes it positive definite (a modified Cholesky,
:func:`modified_cholesky`); at a strict local minimum ``tau = 0``, so the
covariance is the plain inverse Hessian there.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.linalg import cho_solve, solve_triangular

from inference.backends.base import Backend, history_sizes
from inference.belief import GaussianBelief
from inference.history import History, append, empty_history
from inference.model_density import FlatModel
from inference.validation import check_counts, check_positive_real
from models.layout import augment

_STEPS = 0.5 ** jnp.arange(12.0)
_ROUNDOFF = 100.0


class BatchLaplaceState(NamedTuple):
    """State of one arm: its history and the Laplace belief."""

    history: History
    mean: Array
    cov: Array


class BatchLaplaceInfo(NamedTuple):
    """What one update reports: ``max |grad U|`` at the returned mode and the Newton iterations taken."""

    grad_norm: Array
    newton_iterations: Array


def modified_cholesky(hess: Array, log_concave: bool) -> Array:
    """Lower factor ``L`` with ``L L^T = H + tau I``: ``tau = 0`` when ``H`` is positive definite.

    For a model that is not log-concave, the shift is the first of
    ``tau_0 = max(0, beta - min_i H_ii)``, ``tau_{k+1} = max(2 tau_k, beta)``
    (``beta = 1e-3 ||H||_F``) for which the Cholesky factorisation exists
    (Nocedal and Wright 2006, Algorithm 3.3); a log-concave model takes
    ``tau = 0`` directly.
    """
    hess = 0.5 * (hess + hess.T)
    chol = jnp.linalg.cholesky(hess)
    if log_concave:
        return chol
    eye = jnp.eye(hess.shape[0], dtype=hess.dtype)
    beta = 1e-3 * jnp.linalg.norm(hess)
    min_diag = jnp.min(jnp.diag(hess))
    tau0 = jnp.where(min_diag > 0, 0.0, beta - min_diag)

    def failed(carry):
        chol, _, it = carry
        return jnp.any(~jnp.isfinite(chol)) & (it < 64)

    def retry(carry):
        _, tau, it = carry
        tau = jnp.where(it == 0, tau0, jnp.maximum(2.0 * tau, beta))
        return jnp.linalg.cholesky(hess + tau * eye), tau, it + 1

    chol, _, _ = jax.lax.while_loop(failed, retry, (chol, jnp.zeros((), hess.dtype), jnp.asarray(0)))
    return chol


def softmax_hessian(flat: FlatModel, history: History):
    r"""``theta -> Hessian of U`` for a model with the paper's Gaussian prior over the softmax ``Theta``.

    The likelihood depends on ``theta`` only through the logits
    ``z_n = Phi_n^T theta`` (``Phi_n = x~_n (kron) I_F``), so its Hessian is

    .. math::

        \nabla^2 U(\theta) = \nabla^2 U_0
          + \sum_{n \in D_k} (\tilde x_n \tilde x_n^T) \otimes \big(\operatorname{diag}(p_n) - p_n p_n^T\big),
        \qquad p_n = \operatorname{softmax}(z_n),

    one ``(C + 1)^2 x F^2`` product per update instead of the D forward passes
    of ``jax.hessian``. ``nabla^2 U_0`` is the prior's Hessian, constant for a
    Gaussian prior; it is read from the program itself (``jax.hessian`` of its
    potential on a history with no row in use). The tests check the sum against
    ``jax.hessian`` of the program's potential.
    """
    n_aug = history.contexts.shape[-1] + 1
    n_outcomes = flat.dim // n_aug
    empty = History(history.contexts[:1], history.outcomes[:1], jnp.zeros((1,), bool), jnp.zeros((), jnp.int32))
    prior_hessian = jax.hessian(lambda th: flat.potential(th, empty))(jnp.zeros(flat.dim, history.contexts.dtype))
    x_aug = augment(history.contexts)
    weights = history.mask[:, None, None] * x_aug[:, :, None] * x_aug[:, None, :]  # (N, C + 1, C + 1)

    def hessian(theta: Array) -> Array:
        p = jax.nn.softmax(x_aug @ jnp.reshape(theta, (n_aug, n_outcomes)), axis=-1)  # (N, F)
        curvature = jax.vmap(jnp.diag)(p) - p[:, :, None] * p[:, None, :]  # (N, F, F)
        blocks = jnp.tensordot(weights, curvature, axes=([0], [0]))  # (C + 1, C + 1, F, F)
        return prior_hessian + jnp.reshape(jnp.transpose(blocks, (0, 2, 1, 3)), (flat.dim, flat.dim))

    return hessian


def newton_map(flat: FlatModel, history: History, start: Array, *, tol: float, max_iter: int, hessian=None):
    """Damped Newton for the MAP of ``U``; returns ``(theta, chol(Hessian), max |grad|, iterations)``.

    ``hessian`` (``theta -> nabla^2 U``) replaces ``jax.hessian`` of the potential when given.
    """
    potential = lambda th: flat.potential(th, history)  # noqa: E731
    grad_fn = jax.grad(potential)
    hess_fn = jax.hessian(potential) if hessian is None else hessian
    factor = lambda h: modified_cholesky(h, flat.log_concave)  # noqa: E731

    def cond(carry):
        _, grad, it = carry
        return (jnp.max(jnp.abs(grad)) > tol) & (it < max_iter)

    def body(carry):
        theta, grad, it = carry
        chol = factor(hess_fn(theta))
        direction = -cho_solve((chol, True), grad)
        steps = _STEPS.astype(theta.dtype)
        values = jax.vmap(lambda t: potential(theta + t * direction))(steps)
        value = potential(theta)
        decrease = jnp.dot(grad, direction)  # predicted change of U for the full step (negative)
        ok = values <= value + 1e-4 * steps * decrease
        # Within round-off of the minimum U cannot tell steps apart: take the full step
        # (otherwise the smallest step is taken again and again and Newton crawls).
        roundoff = -decrease <= _ROUNDOFF * jnp.finfo(theta.dtype).eps * (1.0 + jnp.abs(value))
        ok = ok.at[0].set(ok[0] | roundoff)
        t = jnp.where(jnp.any(ok), steps[jnp.argmax(ok)], steps[-1])
        new = theta + t * direction
        return new, grad_fn(new), it + 1

    theta, grad, n_iter = jax.lax.while_loop(cond, body, (start, grad_fn(start), jnp.asarray(0)))
    return theta, factor(hess_fn(theta)), jnp.max(jnp.abs(grad)), n_iter


def warm_start(flat: FlatModel, history: History, mean: Array, cov: Array) -> Array:
    r"""Start of Newton after one new row: a step with the previous inverse Hessian, kept if it lowers ``U``.

    The previous MAP ``mu`` has ``grad U_old(mu) = 0`` and ``Sigma = H_old^{-1}``,
    so ``mu - Sigma grad U_new(mu)`` is Newton's step on the new potential with
    the old curvature: one gradient and one product, and usually within a
    Newton iteration or two of the new MAP. It is taken only when it lowers
    ``U_new``; Newton then converges to the same MAP from either point.
    """
    potential = lambda th: flat.potential(th, history)  # noqa: E731
    value, grad = jax.value_and_grad(potential)(mean)
    step = mean - cov @ grad
    return jnp.where(potential(step) < value, step, mean)


def batch_laplace(spec, *, tol: float | None = None, max_iter: int = 50) -> Backend:
    """The batch Laplace back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end: the arm program as a
        :class:`~inference.model_density.FlatModel`, its capacity and C; any
        model (a model without ``log_concave`` gets the modified Cholesky).
    tol : float, optional
        Stop Newton when ``max |grad U| < tol`` (1e-9 in float64, 1e-4 in float32).
    max_iter : int
        Upper bound on Newton iterations per update.

    Raises
    ------
    ValueError
        For a spec without a history (:func:`~inference.backends.base.history_sizes`) or ``max_iter < 1``.
    """
    flat, capacity, n_features = history_sizes(spec, "laplace-batch")
    check_counts("laplace-batch", max_iter=max_iter)
    if tol is not None:
        check_positive_real(tol, "laplace-batch: tol")  # a tol <= 0 never stops the Newton loop before max_iter

    def init(key, prior: GaussianBelief) -> BatchLaplaceState:
        del key
        hist = empty_history(capacity, n_features, prior.mean.dtype, pooled=flat.pooled)
        return BatchLaplaceState(hist, prior.mean, prior.cov)

    def update(key, state: BatchLaplaceState, context: Array, outcome: Array, arm: Array | None = None):
        del key
        hist = append(state.history, context, outcome, arm)
        dtype = state.mean.dtype
        tolerance = (1e-9 if jnp.finfo(dtype).bits >= 64 else 1e-4) if tol is None else tol
        start = warm_start(flat, hist, state.mean, state.cov)
        hessian = softmax_hessian(flat, hist) if spec.model.gaussian_prior else None
        theta, chol, grad_norm, n_iter = newton_map(flat, hist, start, tol=tolerance, max_iter=max_iter, hessian=hessian)
        chol_inv = solve_triangular(chol, jnp.eye(theta.shape[0], dtype=dtype), lower=True)
        cov = chol_inv.T @ chol_inv  # H^{-1} = L^{-T} L^{-1}: one triangular solve, then a product
        info = BatchLaplaceInfo(grad_norm, n_iter.astype(jnp.int32))
        return BatchLaplaceState(hist, theta, 0.5 * (cov + cov.T)), info

    def belief(state: BatchLaplaceState) -> GaussianBelief:
        return GaussianBelief(state.mean, state.cov)

    return Backend(init, update, belief)
