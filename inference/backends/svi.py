r"""Variational back-end: NumPyro SVI with an autoguide, warm-started from the previous guide.

After each observation the guide ``q_phi(theta)`` is fitted to the arm's
whole history by stochastic gradient ascent on the ELBO,

.. math::

    \mathcal{L}(\phi) = \mathbb{E}_{q_\phi}\big[\log p(\theta, o_{1:n} \mid x_{1:n}) - \log q_\phi(\theta)\big],

(NumPyro ``SVI`` with ``Trace_ELBO(num_particles)`` and optax Adam), starting
from the previous update's parameters (the first from the prior). The
program's log joint is the NumPyro model on the fixed-capacity history
(:mod:`inference.model_density`). Guides:

- ``"multivariate"``: ``AutoMultivariateNormal`` (full covariance, the default);
- ``"normal"``: ``AutoNormal`` (mean field);
- ``"lowrank"``: ``AutoLowRankMultivariateNormal`` (diagonal plus rank ``rank``).

With the softmax contrasts (``contrast``, the default where the model allows
them; :mod:`inference.coordinates`) the guide is fitted to the posterior of
the contrasts :math:`\eta` alone, a NumPyro program with one site ``eta``
whose log density is the arm program's, ``-U(embed(eta))``; the class means'
exact Gaussian is added to the guide's when the belief is read, so the belief
is still a Gaussian over the flat latent (rank-deficient nowhere: the class
means have variance ``prior_var / F``).

Start (``start``): ``"previous"`` fits from the previous update's guide;
``"laplace"`` first takes the Laplace approximation of the same posterior in
the same coordinates (damped Newton from the previous guide's mean with the
structured Hessian, :func:`inference.backends.batch_laplace.newton_map`) and
starts the guide there: mean at the MAP, scale from the Cholesky factor of the
inverse Hessian (the diagonal for the mean-field guide; for the low-rank guide
the previous factor, with the diagonal making up the Laplace variances). The
ELBO's gradient steps then move it from the batch Laplace's answer.

The belief is the guide's Gaussian. The guide is created inside the traced
update, as NumPyro autoguides cache the values they are traced with.
"""

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpyro
import numpyro.distributions as dist
import optax
from jax import Array
from jax.flatten_util import ravel_pytree
from jax.scipy.linalg import solve_triangular
from numpyro.infer import SVI, Trace_ELBO
from numpyro.infer.autoguide import AutoLowRankMultivariateNormal, AutoMultivariateNormal, AutoNormal
from numpyro.optim import optax_to_numpyro

from inference.backends.base import Backend, history_sizes
from inference.backends.batch_laplace import newton_map
from inference.belief import GaussianBelief
from inference.coordinates import Coordinates, coordinates
from inference.history import History, append, empty_history
from inference.validation import check_counts, check_positive_real

GUIDES = ("multivariate", "normal", "lowrank")
#: Where each update's fit starts (:func:`svi`'s ``start``).
STARTS = ("laplace", "previous")


class SviState(NamedTuple):
    """State of one arm: history and guide parameters."""

    history: History
    params: dict


class SviInfo(NamedTuple):
    """What one update reports: the mean ELBO loss of its last 10 Adam steps."""

    elbo_loss: Array


class GuideTarget(NamedTuple):
    """What a guide is fitted to: a NumPyro program, its latent sites, and flat -> ``{site: value}``.

    A :class:`~inference.model_density.FlatModel` is one (the arm program itself); :func:`contrast_target` another.
    """

    model: Callable
    latent: tuple
    unravel: Callable


def contrast_target(coords: Coordinates) -> GuideTarget:
    """The posterior of the contrasts as a NumPyro program: one site ``eta`` with log density ``-U(embed(eta))``.

    ``eta`` has a flat (improper) base measure; the arm program's potential, prior included, is the factor.
    """

    def program(contexts, outcomes, *, mask, arms=None):
        eta = numpyro.sample("eta", dist.ImproperUniform(dist.constraints.real_vector, (), (coords.dim,)))
        history = History(contexts, outcomes, mask, jnp.sum(mask).astype(jnp.int32), arms)
        with numpyro.handlers.block():  # the arm program's own sites stay out of the guide's handlers
            potential = coords.potential(eta, history)
        numpyro.factor("arm_program", -potential)

    return GuideTarget(program, ("eta",), lambda flat: {"eta": flat})


def _make_guide(kind: str, model, rank: int):
    if kind == "multivariate":
        return AutoMultivariateNormal(model)
    if kind == "normal":
        return AutoNormal(model)
    return AutoLowRankMultivariateNormal(model, rank=rank)


def prior_params(key: Array, kind: str, flat: GuideTarget, prior: GaussianBelief, rank: int) -> dict:
    """Guide parameters that make the guide equal to the (diagonal) prior.

    The low-rank guide cannot start at a zero factor ``W`` (the ELBO's
    gradient in ``W`` vanishes there, so it would stay diagonal): ``W`` starts
    at 1 % of the prior sd times normal draws from ``key``, and the diagonal is
    reduced so that the variances still equal the prior's.
    """
    sd = jnp.sqrt(jnp.diag(prior.cov))
    if kind == "multivariate":
        return {"auto_loc": prior.mean, "auto_scale_tril": jnp.linalg.cholesky(prior.cov)}
    if kind == "lowrank":
        draws = jax.random.normal(key, (prior.mean.shape[0], rank), prior.mean.dtype)
        factor = 0.01 * sd[:, None] * draws / jnp.sqrt(rank)
        return {"auto_loc": prior.mean, "auto_cov_factor": factor, "auto_scale": jnp.sqrt(sd**2 - jnp.sum(factor**2, axis=1))}
    locs, scales = flat.unravel(prior.mean), flat.unravel(sd)
    return {**{f"{k}_auto_loc": v for k, v in locs.items()}, **{f"{k}_auto_scale": v for k, v in scales.items()}}


def laplace_params(kind: str, flat: GuideTarget, laplace: GaussianBelief, previous: dict) -> dict:
    """Guide parameters at a Laplace approximation ``laplace`` (mean at the MAP; see the module docstring)."""
    if kind == "multivariate":
        return {"auto_loc": laplace.mean, "auto_scale_tril": jnp.linalg.cholesky(laplace.cov)}
    variance = jnp.diag(laplace.cov)
    if kind == "lowrank":
        factor = previous["auto_cov_factor"]
        rest = jnp.maximum(variance - jnp.sum(factor**2, axis=1), 0.01 * variance)
        return {"auto_loc": laplace.mean, "auto_cov_factor": factor, "auto_scale": jnp.sqrt(rest)}
    locs, scales = flat.unravel(laplace.mean), flat.unravel(jnp.sqrt(variance))
    return {**{f"{k}_auto_loc": v for k, v in locs.items()}, **{f"{k}_auto_scale": v for k, v in scales.items()}}


def guide_gaussian(kind: str, flat: GuideTarget, params: dict) -> GaussianBelief:
    """The guide's Gaussian over the flat latent."""
    if kind == "multivariate":
        tril = params["auto_scale_tril"]
        return GaussianBelief(params["auto_loc"], tril @ tril.T)
    if kind == "lowrank":
        w, d = params["auto_cov_factor"], params["auto_scale"]
        return GaussianBelief(params["auto_loc"], w @ w.T + jnp.diag(d**2))
    loc = ravel_pytree({k: params[f"{k}_auto_loc"] for k in flat.latent})[0]
    scale = ravel_pytree({k: params[f"{k}_auto_scale"] for k in flat.latent})[0]
    return GaussianBelief(loc, jnp.diag(scale**2))


def fit_guide(
    flat: GuideTarget,
    kind: str,
    key: Array,
    history: History,
    params: dict,
    *,
    num_steps: int,
    num_particles: int,
    learning_rate: float,
    rank: int = 4,
    scale_learning_rate: float | None = None,
):
    """``num_steps`` SVI steps on ``history`` from ``params``; returns the new parameters and the losses.

    The guide's location parameters (``*_loc``) take Adam at ``learning_rate``, its scale parameters (the
    Cholesky factor, the scales, the low-rank factor) at ``scale_learning_rate`` (None: the same; 0: held where
    they start, optax's ``set_to_zero``), by ``optax.multi_transform``.
    """
    guide = _make_guide(kind, flat.model, rank)
    svi = SVI(
        flat.model, guide, optax_to_numpyro(guide_optimizer(learning_rate, scale_learning_rate)), Trace_ELBO(num_particles=num_particles)
    )
    args, kwargs = (history.contexts, history.outcomes), {"mask": history.mask, "arms": history.arms}
    state = svi.init(key, *args, init_params=params, **kwargs)
    state, losses = jax.lax.scan(lambda s, _: svi.update(s, *args, **kwargs), state, None, length=num_steps)
    return svi.get_params(state), losses


def guide_optimizer(learning_rate: float, scale_learning_rate: float | None = None):
    """Adam at ``learning_rate`` for the guide's locations and at ``scale_learning_rate`` for its scales (see :func:`fit_guide`)."""
    if scale_learning_rate is None or scale_learning_rate == learning_rate:
        return optax.adam(learning_rate)
    scale = optax.set_to_zero() if scale_learning_rate == 0 else optax.adam(scale_learning_rate)

    def labels(params):
        return {name: "loc" if name.endswith("_loc") else "scale" for name in params}

    return optax.multi_transform({"loc": optax.adam(learning_rate), "scale": scale}, labels)


def svi(
    spec,
    *,
    guide: str = "multivariate",
    num_steps: int = 100,
    num_particles: int = 4,
    learning_rate: float = 0.02,
    rank: int = 4,
    contrast: bool | None = None,
    start: str = "laplace",
    scale_learning_rate: float | None = None,
) -> Backend:
    """The SVI back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end (any model: the autoguide covers its flat latent).
    guide : {"multivariate", "normal", "lowrank"}
    num_steps : int
        Adam steps per update (warm-started).
    num_particles : int
        ELBO particles per step.
    learning_rate : float
    rank : int
        Rank of the low-rank guide.
    contrast : bool, optional
        Fit the guide to the softmax contrasts and add the class means' exact law
        (:mod:`inference.coordinates`); the default takes them where the model allows.
    start : {"laplace", "previous"}
        Where each update's fit starts: the Laplace approximation of the same posterior, or the previous guide.
    scale_learning_rate : float, optional
        Adam's learning rate for the guide's scale parameters; 0 holds them where each fit starts. The default
        (None) is 0 for the multivariate guide with ``start="laplace"`` in the softmax contrasts (the covariance
        is the Laplace's of the same posterior and only the mean is fitted: set by the accuracy benchmark, where
        fitting the 117 x 117 factor with a 4-particle ELBO tripled the covariance error and did not improve the
        mean), else ``learning_rate``: the other guides' Laplace starts are projections, ``start="previous"``
        would keep the prior's scales, and for another model (raw coordinates, e.g. the Dirichlet arm's
        stick-breaking latent, where the Laplace covariance is further from the posterior's) fitting them was
        better in the oracle test.

    Raises
    ------
    ValueError
        For an unknown guide or start, a count that is not positive, a spec without a history, or
        ``contrast=True`` on a model without the softmax layout and the paper's prior.
    """
    flat, capacity, n_features = history_sizes(spec, "vi")
    if guide not in GUIDES:
        raise ValueError(f"unknown guide {guide!r}; choose one of {', '.join(GUIDES)}")
    check_counts("vi", num_steps=num_steps, num_particles=num_particles, rank=rank)
    check_positive_real(learning_rate, "vi: learning_rate")
    if scale_learning_rate is not None and not scale_learning_rate >= 0:
        raise ValueError(f"vi: scale_learning_rate must be >= 0 (0 holds the scales), got {scale_learning_rate}")
    if start == "previous" and scale_learning_rate == 0:
        raise ValueError("vi: scale_learning_rate=0 with start='previous' would hold the scales at the prior's; give a rate > 0")
    if start not in STARTS:
        raise ValueError(f"vi: unknown start {start!r}; choose one of {', '.join(STARTS)}")
    coords = coordinates(spec, contrast, "vi")
    target = flat if coords.name == "raw" else contrast_target(coords)
    if scale_learning_rate is None:  # held where the benchmark measured it: the paper's arm in its contrasts
        benchmarked = (start, guide) == ("laplace", "multivariate") and coords.name != "raw"
        scale_learning_rate = 0.0 if benchmarked else learning_rate

    def laplace_start(params: dict, hist: History) -> dict:
        current = guide_gaussian(guide, target, params)
        dtype = current.mean.dtype
        tolerance = 1e-9 if jnp.finfo(dtype).bits >= 64 else 1e-4
        mode, chol, _, _ = newton_map(coords, hist, current.mean, tol=tolerance, max_iter=50, hessian=coords.hessian(hist))
        chol_inv = solve_triangular(chol, jnp.eye(mode.shape[0], dtype=dtype), lower=True)
        cov = chol_inv.T @ chol_inv
        return laplace_params(guide, target, GaussianBelief(mode, 0.5 * (cov + cov.T)), params)

    def init(key, prior: GaussianBelief) -> SviState:
        dtype = prior.mean.dtype
        params = prior_params(key, guide, target, coords.gaussian_from_flat(prior), rank)
        return SviState(empty_history(capacity, n_features, dtype, pooled=flat.pooled), params)

    def update(key, state: SviState, context: Array, outcome: Array, arm: Array | None = None) -> tuple[SviState, SviInfo]:
        hist = append(state.history, context, outcome, arm)
        params = laplace_start(state.params, hist) if start == "laplace" else state.params
        params, losses = fit_guide(
            target,
            guide,
            key,
            hist,
            params,
            num_steps=num_steps,
            num_particles=num_particles,
            learning_rate=learning_rate,
            rank=rank,
            scale_learning_rate=scale_learning_rate,
        )
        params = jax.tree.map(lambda new, old: new.astype(old.dtype), params, state.params)
        return SviState(hist, params), SviInfo(jnp.mean(losses[-10:]).astype(state.history.contexts.dtype))

    def belief(state: SviState) -> GaussianBelief:
        return coords.gaussian_to_flat(guide_gaussian(guide, target, state.params))

    return Backend(init, update, belief)
