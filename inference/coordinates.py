r"""The coordinates a sampling back-end moves in: the flat latent itself, or the softmax contrasts.

The softmax likelihood is unchanged when the same vector is added to every
class's coefficients: with :math:`\Theta \in \mathbb{R}^{(C+1) \times F}` and
:math:`\Theta' = \Theta + c \mathbf{1}^T`, every logit of a context moves by the
same :math:`\tilde x^T c`. Write each row of :math:`\Theta` as

.. math::

    \Theta_r = c_r \mathbf{1} + Q \eta_r, \qquad
    c_r = \tfrac{1}{F} \mathbf{1}^T \Theta_r, \qquad \eta_r = Q^T \Theta_r,

with :math:`Q` an :math:`F \times (F - 1)` orthonormal basis of the vectors that
sum to zero (:math:`Q^T Q = I`, :math:`Q^T \mathbf{1} = 0`; the Helmert basis).
Under the paper's prior :math:`\Theta_{r f} \sim N(m, v)` i.i.d.,
:math:`c_r \sim N(m, v / F)` and :math:`\eta_r \sim N(0, v I)`, independent;
the likelihood depends on :math:`\eta` alone, so a posteriori the class means
:math:`c` stay exactly :math:`N(m, v/F)`, independent of :math:`\eta`, and

.. math::

    p(\eta \mid D) \propto \exp\big(-U(\mathrm{embed}(\eta); D)\big), \qquad
    \mathrm{embed}(\eta)_r = m \mathbf{1} + Q \eta_r,

with :math:`U` the NumPyro program's potential (the prior term
:math:`\tfrac{1}{2v} |\Theta - m|^2 = \tfrac{1}{2v} |\eta|^2` there). A sampler
moves in the :math:`(C + 1)(F - 1)` coordinates :math:`\eta` (117 of the
default instance's 126) and the class means are drawn exactly, so it spends
nothing on the direction the data never inform (docs/design.md, section 7).

:func:`coordinates` gives a back-end either this or the identity over the
flat latent (:func:`raw_coordinates`), behind one :class:`Coordinates`
interface, so its code is the same for both and every consumer still sees
draws (or a Gaussian) of the flat latent.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import Array
from scipy.linalg import helmert

from inference.belief import GaussianBelief
from inference.history import History


class Coordinates(NamedTuple):
    """Where a sampling back-end moves, and the way back to the flat latent ``theta``.

    Attributes
    ----------
    name : ``"raw"`` or ``"contrast"``.
    dim : coordinates sampled (D raw; ``(C + 1)(F - 1)`` contrast).
    exact_dim : coordinates drawn exactly from their known posterior (0 raw; the C + 1 class means).
    potential : ``(u, history) -> U``, the program's potential at ``to_flat(u)`` (up to a constant).
    to_flat : ``(u (..., dim), exact (..., exact_dim)) -> theta (..., D)``.
    from_flat : ``theta (..., D) -> u (..., dim)``.
    draw_exact : ``(key, n, dtype) -> (n, exact_dim)``: draws of the exactly known coordinates.
    gaussian_to_flat : a :class:`GaussianBelief` over ``u`` -> the Gaussian over ``theta`` (the class means' law added).
    gaussian_from_flat : a Gaussian over ``theta`` -> the Gaussian of ``u`` (a linear map of it).
    hessian : ``history -> (u -> Hessian of the potential in u)``, structured where the model allows, else ``jax.hessian``.
    log_concave : whether ``-potential`` is concave (the model's flag; a linear map keeps it), so that
        :func:`~inference.backends.batch_laplace.newton_map` takes the coordinates as it takes a flat model.
    """

    name: str
    dim: int
    exact_dim: int
    potential: Callable[[Array, History], Array]
    to_flat: Callable
    from_flat: Callable
    draw_exact: Callable
    gaussian_to_flat: Callable
    gaussian_from_flat: Callable
    hessian: Callable
    log_concave: bool = False


def supports_contrast(model) -> bool:
    """Whether ``model`` (an :class:`~models.contract.ArmModel`) has the softmax layout and the paper's i.i.d. Gaussian prior."""
    return bool(model.softmax_layout and model.gaussian_prior and not model.pooled)


def resolve_contrast(contrast: bool | None, model, backend: str) -> bool:
    """``contrast`` as asked, ``None`` meaning "where the model allows it".

    Raises
    ------
    ValueError
        If ``contrast`` is not a bool or None, or ``contrast=True`` is asked of a model without the softmax
        layout and the paper's Gaussian prior.
    """
    if contrast is not None and not isinstance(contrast, bool | np.bool_):
        raise ValueError(f"back-end {backend!r}: contrast must be true, false or None (where the model allows), got {contrast!r}")
    if contrast is None:
        return supports_contrast(model)
    if contrast and not supports_contrast(model):
        raise ValueError(
            f"back-end {backend!r}: contrast=True needs a model with the softmax layout and the paper's i.i.d. Gaussian prior; "
            f"model {model.name!r} has not (pass contrast=False)"
        )
    return bool(contrast)


def _program_hessian(flat, model):
    """``history -> (theta -> Hessian of U)``: the logit-space sum for the paper's arm, ``jax.hessian`` for any other."""
    if model.gaussian_prior and model.softmax_layout:
        from inference.backends.batch_laplace import softmax_hessian

        return lambda history: softmax_hessian(flat, history)
    return lambda history: jax.hessian(lambda th: flat.potential(th, history))


def raw_coordinates(flat, model) -> Coordinates:
    """The identity: the sampler moves in the flat unconstrained latent itself."""

    def draw_exact(key, n, dtype):
        del key
        return jnp.zeros((n, 0), dtype)

    return Coordinates(
        "raw",
        flat.dim,
        0,
        flat.potential,
        lambda u, exact=None: u,
        lambda theta: theta,
        draw_exact,
        lambda belief: belief,
        lambda belief: belief,
        _program_hessian(flat, model),
        flat.log_concave,
    )


def contrast_basis(n_outcomes: int) -> np.ndarray:
    """``Q``, ``(F, F - 1)``: orthonormal columns that sum to zero (the transposed Helmert matrix without its first row)."""
    return np.ascontiguousarray(helmert(n_outcomes).T)


def contrast_coordinates(flat, model, n_features: int, prior_mean: float, prior_var: float) -> Coordinates:
    """The softmax contrasts ``eta`` and the exactly drawn class means (see the module docstring)."""
    n_rows = n_features + 1
    n_out = flat.dim // n_rows
    basis_np = contrast_basis(n_out)
    m, v = float(prior_mean), float(prior_var)
    dim = n_rows * (n_out - 1)
    program_hessian = _program_hessian(flat, model)

    def basis(dtype):
        return jnp.asarray(basis_np, dtype)

    def to_flat(u, exact=None):
        q = basis(u.dtype)
        rows = jnp.reshape(u, u.shape[:-1] + (n_rows, n_out - 1)) @ q.T  # (..., C + 1, F)
        means = m if exact is None else exact[..., :, None]
        return jnp.reshape(rows + means, u.shape[:-1] + (n_rows * n_out,))

    def from_flat(theta):
        q = basis(theta.dtype)
        rows = jnp.reshape(theta, theta.shape[:-1] + (n_rows, n_out))
        return jnp.reshape(rows @ q, theta.shape[:-1] + (dim,))

    def potential(u, history):
        return flat.potential(to_flat(u), history)

    def draw_exact(key, n, dtype):
        return m + jnp.sqrt(v / n_out) * jax.random.normal(key, (n, n_rows), dtype)

    def lift(dtype):
        """``A = I_{C+1} kron Q``, ``(D, dim)``: ``theta - m = A eta + (c - m) kron 1``."""
        return jnp.kron(jnp.eye(n_rows, dtype=dtype), basis(dtype))

    def gaussian_to_flat(belief: GaussianBelief) -> GaussianBelief:
        dtype = belief.mean.dtype
        a = lift(dtype)
        class_mean_cov = (v / n_out) * jnp.kron(jnp.eye(n_rows, dtype=dtype), jnp.ones((n_out, n_out), dtype))
        return GaussianBelief(to_flat(belief.mean), a @ belief.cov @ a.T + class_mean_cov)

    def gaussian_from_flat(belief: GaussianBelief) -> GaussianBelief:
        a = lift(belief.mean.dtype)
        return GaussianBelief(from_flat(belief.mean), a.T @ belief.cov @ a)

    def hessian(history):
        full = program_hessian(history)

        def in_contrasts(u):
            h = jnp.reshape(full(to_flat(u)), (n_rows, n_out, n_rows, n_out))
            q = basis(u.dtype)
            return jnp.reshape(jnp.einsum("fi,rfsg,gj->risj", q, h, q), (dim, dim))

        return in_contrasts

    return Coordinates(
        "contrast", dim, n_rows, potential, to_flat, from_flat, draw_exact, gaussian_to_flat, gaussian_from_flat, hessian, flat.log_concave
    )


def coordinates(spec, contrast: bool | None, backend: str) -> Coordinates:
    """The coordinates of back-end ``backend`` over ``spec`` (a :class:`~inference.backends.BackendSpec`).

    ``contrast=None`` takes the contrasts where the model allows them (:func:`supports_contrast`).

    Raises
    ------
    ValueError
        For ``contrast=True`` on a model that does not allow it.
    """
    if resolve_contrast(contrast, spec.model, backend):
        hyper = spec.hyperparameters
        return contrast_coordinates(spec.flat, spec.model, int(spec.n_features), hyper["prior_mean"], hyper["prior_var"])
    return raw_coordinates(spec.flat, spec.model)
