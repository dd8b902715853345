"""Online Laplace back-end: one exact logit-space measurement update per observation.

After observing outcome ``o`` at context ``x`` the belief ``N(mu, Sigma)`` on
theta becomes the Laplace approximation of ``N(theta; mu, Sigma) softmax(z)_o``:

.. math::

    \\mu' = \\mu + \\Sigma \\Phi g, \\qquad
    \\Sigma' = \\Sigma - \\Sigma \\Phi \\,(I + H S)^{-1} H \\,\\Phi^T \\Sigma,

with ``g = e_o - softmax(z*)`` and ``H = diag(p*) - p* p*^T`` at the logit mode
``z*`` (see :mod:`inference.laplace_mode`). Only the ``D x F`` block
``Sigma Phi`` is formed: ``O(D^2 F)`` per update. This equals the D-dimensional
Laplace step (mode of the log posterior, covariance the inverse negative
Hessian) to round-off; ``tests/inference/test_laplace.py`` checks it against the NumPyro
program's log density.
"""

import jax
import jax.numpy as jnp
from jax import Array

from inference.backends.base import Backend, NoInfo
from inference.belief import GaussianBelief
from inference.laplace_mode import solve_outcome
from inference.logit_space import project
from inference.validation import check_context, check_outcome
from models.layout import sizes_from_dim


def _update(belief: GaussianBelief, context: Array, outcome: Array) -> GaussianBelief:
    logit, cross = project(belief, context)
    sol = solve_outcome(logit, outcome)
    mean = belief.mean + cross @ sol.g
    cov = belief.cov - cross @ sol.weight @ cross.T
    return GaussianBelief(mean, 0.5 * (cov + cov.T))


def laplace_update(belief: GaussianBelief, context: Array, outcome, *, n_outcomes: int | None = None) -> GaussianBelief:
    """Measurement update of one arm's Gaussian belief after observing ``outcome`` at ``context``.

    Parameters
    ----------
    belief : GaussianBelief with mean (D,) and cov (D, D)
    context : Array, shape (C,)
    outcome : int in ``0..F-1``
    n_outcomes : int, optional
        F; inferred from ``D`` and the context length when omitted.

    Returns
    -------
    GaussianBelief
        The Laplace posterior.

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> from inference import prior_belief, laplace_update
    >>> b = laplace_update(prior_belief(2, 3), jnp.array([0.3, -1.0]), 2)
    >>> b.mean.shape, b.cov.shape
    ((9,), (9, 9))
    """
    context = jnp.asarray(context, dtype=belief.mean.dtype)
    dim = belief.mean.shape[-1]
    if n_outcomes is None:
        n_coef = (context.shape[-1] if context.ndim == 1 else 0) + 1
        if context.ndim != 1 or dim % n_coef:
            raise ValueError(
                f"context of shape {context.shape} does not fit a belief of length D = {dim}; "
                "expected a vector of C entries with D = (C + 1) F"
            )
        n_outcomes = dim // n_coef
    check_context(context, sizes_from_dim(dim, n_outcomes))
    check_outcome(outcome, n_outcomes)
    return _update_program(belief, context, jnp.asarray(outcome))


# laplace_update's computation as one jitted program per sizes (called eagerly, each of its operations was
# dispatched one by one on every call); inside a caller's jit it is inlined as usual.
_update_program = jax.jit(_update)


def online_laplace(spec) -> Backend:
    """The online logit-space Laplace back-end (the paper's measurement update).

    Parameters
    ----------
    spec : BackendSpec
        Its model must have the ``gaussian_prior`` flag (the paper's Gaussian
        prior over the softmax Theta), and no hyperparameters but ``prior_mean``
        and ``prior_var``.

    State is the :class:`GaussianBelief` itself; ``update`` ignores its key and
    reports :class:`~inference.backends.base.NoInfo` (the step is closed-form).

    Raises
    ------
    ValueError
        For a model without the ``gaussian_prior`` flag or with further options.
    """
    if not spec.model.gaussian_prior:
        raise ValueError(
            f"model {spec.model.name!r} has no online update: the online Laplace back-end needs the paper's Gaussian prior "
            "over the softmax Theta (the gaussian_prior flag); use a back-end that keeps a history"
        )
    extra = set(spec.hyperparameters) - {"prior_mean", "prior_var"}
    if extra:
        raise ValueError(f"the online Laplace back-end takes no model options, got {', '.join(sorted(extra))}")

    def init(key, prior: GaussianBelief) -> GaussianBelief:
        del key
        return prior

    def update(key, state: GaussianBelief, context: Array, outcome: Array) -> tuple[GaussianBelief, NoInfo]:
        del key
        return _update(state, context, outcome), NoInfo()

    def belief(state: GaussianBelief) -> GaussianBelief:
        return state

    return Backend(init, update, belief)
