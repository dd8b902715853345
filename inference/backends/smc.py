r"""SMC back-end: particles reweighted per observation, resampled when they degenerate, moved by HMC at every update.

Iterated batch importance sampling with resample-move (Chopin 2002), laid out
for ``vmap``: every update does the same work in every lane. The state holds
``P`` particles :math:`u^{(p)}` in the back-end's coordinates
(:mod:`inference.coordinates`: the softmax contrasts where the model allows
them, else the flat unconstrained latent) with normalised log weights
:math:`\log w^{(p)}`. An observation :math:`(x_n, o_n)`

1. reweights each particle by its likelihood,

   .. math::

       \log w^{(p)} \leftarrow \log w^{(p)} + \log p(o_n \mid x_n, u^{(p)}) - \log Z,
       \qquad \log p(o_n \mid x_n, u) = U(u; \varnothing) - U(u; \{n\}),

   with :math:`U` the NumPyro program's potential (:mod:`inference.model_density`),
   so the increment is read from the program alone, for any model;
2. resamples (systematic) when the effective sample size
   :math:`\mathrm{ESS} = 1 / \sum_p (w^{(p)})^2` falls below ``ess_threshold * P``;
3. moves every particle by ``num_moves`` HMC transitions that leave
   :math:`p(u \mid D_n) \propto \exp(-U(u; D_n))` invariant (BlackJAX's
   HMC kernel, ``blackjax.mcmc.hmc``, with a fixed number of leapfrog steps). Moving weighted particles with an invariant kernel keeps
   the weighted approximation valid, so the move needs no condition, and
   under ``vmap`` (where ``lax.cond`` runs both branches) nothing is paid for
   a move that is then thrown away.

The moves' metric is dense: the inverse Hessian of :math:`U` at the weighted
particle mean :math:`\bar u`. With :math:`\nabla^2 U(\bar u) = L L^T`, the
particles move in whitened coordinates :math:`z = L^T (u - \bar u)` under an
identity mass, which is HMC with inverse mass :math:`(L L^T)^{-1}` in
:math:`u`. For the paper's arm the Hessian is the logit-space sum of
:func:`inference.backends.batch_laplace.softmax_hessian`; for a model that is
not log-concave, :func:`~inference.backends.batch_laplace.modified_cholesky`
shifts it to be positive definite. Every lane takes the same ``num_leapfrog``
steps; its step size is jittered by a uniform factor in
:math:`[1 - j, 1 + j]` at every update (``step_jitter``) and adapted per lane,
:math:`\epsilon \leftarrow \epsilon \exp(\bar\alpha - \alpha^*)`, towards the
acceptance :math:`\alpha^* = ` ``target_accept_prob``.

The weights start at :math:`\log p(u) - \log q(u)` for particles drawn from the
starting Gaussian ``q`` (zero for the softmax arm, whose prior is that
Gaussian). In contrast coordinates the class means are drawn once per
particle slot from their exact law :math:`N(m, v/F)` and never reweighted
(they are independent of the data); the belief pairs them with the contrasts.

Each particle carries its potential and gradient on the history so far;
an observation adds its own term (one program evaluation and gradient on a
one-row history), so a move starts without a gradient over the whole
history. Cost per update: that one-row gradient per particle, one Hessian,
one Cholesky factor and one triangular inverse, and
``num_moves * num_leapfrog`` gradients of :math:`U` over the history per particle.

The belief is a :class:`~inference.belief.SampleBelief` of ``P`` equally
weighted draws of the flat latent: a systematic resample of the weighted
particles, kept in the state.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from blackjax.mcmc.hmc import HMCState
from blackjax.mcmc.hmc import build_kernel as hmc_kernel
from jax import Array
from jax.scipy.linalg import solve_triangular

from inference.backends.base import Backend, history_sizes
from inference.backends.batch_laplace import modified_cholesky
from inference.belief import GaussianBelief, SampleBelief
from inference.coordinates import coordinates
from inference.history import History, append, empty_history
from inference.validation import check_counts

#: The moves' metrics (:func:`smc`'s ``metric``).
METRICS = ("hessian", "particles")


class SmcState(NamedTuple):
    """State of one arm: history, weighted particles (in the back-end's coordinates), their resample, the step size."""

    history: History
    particles: Array  # (P, dim) in the back-end's coordinates
    potentials: Array  # (P,) U of each particle on the history
    gradients: Array  # (P, dim) its gradient in the back-end's coordinates
    log_weights: Array  # (P,) normalised: logsumexp = 0
    exact: Array  # (P, exact_dim) the exactly drawn coordinates (the class means in contrast coordinates)
    draws: Array  # (P, D) equally weighted draws of the flat latent, the belief
    step_size: Array  # () in the whitened coordinates


class SmcInfo(NamedTuple):
    """What one update reports (the runner records each per step, so a collapse of the ESS is seen where it happened)."""

    ess: Array  # () effective sample size after the reweighting, as a fraction of P
    resampled: Array  # () 1 when the update resampled the particles, else 0
    accept_prob: Array  # () mean acceptance of the HMC moves
    step_size: Array  # () the step size the moves used (before the jitter)


def systematic_resample(key: Array, log_weights: Array, n: int) -> Array:
    r"""Indices of ``n`` systematic-resampling draws from normalised ``log_weights``.

    One uniform :math:`u`; draw :math:`i` takes the particle whose cumulative
    weight first exceeds :math:`(u + i) / n`, so particle :math:`p` appears
    :math:`\lfloor n w^{(p)} \rfloor` or :math:`\lceil n w^{(p)} \rceil` times.
    """
    cumulative = jnp.cumsum(jnp.exp(log_weights))
    points = (jax.random.uniform(key, (), log_weights.dtype) + jnp.arange(n, dtype=log_weights.dtype)) / n
    return jnp.clip(jnp.searchsorted(cumulative / cumulative[-1], points), 0, log_weights.shape[0] - 1)


def _check_options(num_particles, num_moves, num_leapfrog, ess_threshold, target_accept_prob, initial_step_size, step_jitter):
    """Refuse counts below 1 and fractions outside their ranges (:func:`smc`'s Raises), before any tracing."""
    check_counts("smc", num_particles=num_particles, num_moves=num_moves, num_leapfrog=num_leapfrog)
    if not 0.0 < ess_threshold <= 1.0 or not 0.0 < target_accept_prob < 1.0 or not initial_step_size > 0.0 or not 0.0 <= step_jitter < 1.0:
        raise ValueError(
            "smc: need 0 < ess_threshold <= 1, 0 < target_accept_prob < 1, initial_step_size > 0 and 0 <= step_jitter < 1, "
            f"got {ess_threshold}, {target_accept_prob}, {initial_step_size}, {step_jitter}"
        )


def _observation_term(model, flat, coords, value_and_grad, n_features):
    """``(particles, context, outcome, arm) -> (-log p(o | x, u), its gradient)`` per particle.

    From the model's ``logits`` (the contract's fact, checked against the program when the model is
    registered) for one arm's model; for a pooled model, from the program on a one-row history.
    """

    def observation_term(particles, context, outcome, arm):
        if model.pooled:
            row = empty_history(1, n_features, particles.dtype, pooled=True)
            with_row, grad_with = value_and_grad(particles, append(row, context, outcome, arm))
            without, grad_without = value_and_grad(particles, row)
            return with_row - without, grad_with - grad_without

        def negative_log_likelihood(u):
            params = model.arm_params(flat.constrain(coords.to_flat(u)))
            return -jax.nn.log_softmax(model.logits(params, context))[outcome]

        return jax.vmap(jax.value_and_grad(negative_log_likelihood))(particles)

    return observation_term


def _mover(coords, log_concave: bool, chosen_metric: str, num_particles: int, num_moves: int, num_leapfrog: int):
    """``move(key, particles, potential, gradient, log_w, step_size, history)``: the HMC moves of :func:`smc`'s update."""
    kernel = hmc_kernel()

    def metric_factors(particles, log_w, mean, history):
        """``(whiten, unwhiten)``, inverse matrices: the moves run in ``z = (u - mean) @ whiten``, ``u = mean + z @ unwhiten``.

        ``"hessian"``: ``L L^T`` the Hessian of ``U`` at the mean, ``whiten = L``, ``unwhiten = L^{-1}``;
        ``"particles"``: ``S S^T`` the particles' weighted covariance, ``whiten = S^{-T}``, ``unwhiten = S^T``.
        """
        eye = jnp.eye(coords.dim, dtype=mean.dtype)
        if chosen_metric == "hessian":
            chol = modified_cholesky(coords.hessian(history)(mean), log_concave)
            return chol, solve_triangular(chol, eye, lower=True)
        centred = particles - mean
        cov = (jnp.exp(log_w)[:, None] * centred).T @ centred
        scale = jnp.linalg.cholesky(cov + 1e-8 * jnp.mean(jnp.diag(cov)) * eye)
        return solve_triangular(scale, eye, lower=True).T, scale.T

    def move(key, particles, potential, gradient, log_w, step_size, history: History):
        """``num_moves`` HMC transitions of every particle on ``history`` in whitened coordinates.

        Returns the moved particles with their potentials and gradients, and the mean acceptance.
        """
        mean = jnp.exp(log_w) @ particles
        whiten, unwhiten = metric_factors(particles, log_w, mean, history)
        logdensity = lambda z: -coords.potential(mean + z @ unwhiten, history)  # noqa: E731
        ones = jnp.ones(coords.dim, mean.dtype)

        def transitions(k, state):
            def step(s, kk):
                s, info = kernel(kk, s, logdensity, step_size, ones, num_leapfrog)
                return s, info.acceptance_rate

            state, accept = jax.lax.scan(step, state, jax.random.split(k, num_moves))
            return state, jnp.mean(accept)

        # u = mean + z @ unwhiten, so dU/dz = unwhiten dU/du: row-wise g_z = g_u @ unwhiten^T, and back g_u = g_z @ whiten^T.
        start = HMCState((particles - mean) @ whiten, -potential, -gradient @ unwhiten.T)
        moved, accept = jax.vmap(transitions)(jax.random.split(key, num_particles), start)
        return mean + moved.position @ unwhiten, -moved.logdensity, -moved.logdensity_grad @ whiten.T, jnp.mean(accept)

    return move


def smc(
    spec,
    *,
    num_particles: int = 128,
    ess_threshold: float = 0.5,
    num_moves: int = 1,
    num_leapfrog: int = 4,
    initial_step_size: float = 0.5,
    target_accept_prob: float = 0.75,
    step_jitter: float = 0.2,
    contrast: bool | None = None,
    metric: str | None = None,
) -> Backend:
    """The SMC back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end (any model: SMC needs only the potential).
    num_particles : int
        Particles P (also the belief's draws).
    ess_threshold : float
        Resample when the ESS falls below this fraction of P, in (0, 1].
    num_moves, num_leapfrog : int
        HMC transitions per update and leapfrog steps per transition (the same in every lane).
    initial_step_size : float
        Step size of the first update, in the whitened coordinates (adapted from then on).
    target_accept_prob : float
        Acceptance the step size adapts towards, in (0, 1).
    step_jitter : float
        Half-width of the uniform factor the step size is jittered by at each update, in [0, 1).
    contrast : bool, optional
        Move in the softmax contrasts and draw the class means exactly (:mod:`inference.coordinates`);
        the default takes them where the model allows.
    metric : {"hessian", "particles"}, optional
        The moves' metric: the inverse Hessian at the particle mean (the default for a model with the paper's
        Gaussian prior, whose Hessian is the logit-space sum), or the particles' weighted covariance (the
        default for any other model: a Hessian at the mean describes a skewed, low-dimensional posterior
        worse than the particles do).

    Raises
    ------
    ValueError
        If a count is not positive, a fraction is outside its range, the spec has no history, or
        ``contrast=True`` is asked of a model without the softmax layout and the paper's prior.
    """
    flat, capacity, n_features = history_sizes(spec, "smc")
    _check_options(num_particles, num_moves, num_leapfrog, ess_threshold, target_accept_prob, initial_step_size, step_jitter)
    coords = coordinates(spec, contrast, "smc")
    chosen_metric = metric or ("hessian" if spec.model.gaussian_prior else "particles")
    if chosen_metric not in METRICS:
        raise ValueError(f"smc: unknown metric {metric!r}; choose one of {', '.join(METRICS)}")

    value_and_grad = jax.vmap(jax.value_and_grad(coords.potential), in_axes=(0, None))
    observation_term = _observation_term(spec.model, flat, coords, value_and_grad, n_features)
    move = _mover(coords, flat.log_concave, chosen_metric, num_particles, num_moves, num_leapfrog)

    def flat_draws(key, particles, log_w, exact):
        return coords.to_flat(particles[systematic_resample(key, log_w, num_particles)], exact)

    def init(key, prior: GaussianBelief) -> SmcState:
        dtype = prior.mean.dtype
        k_draw, k_exact, k_resample = jax.random.split(key, 3)
        start = coords.gaussian_from_flat(prior)
        normal = jax.random.normal(k_draw, (num_particles, coords.dim), dtype)
        particles = start.mean + normal @ jnp.linalg.cholesky(start.cov).T
        history = empty_history(capacity, n_features, dtype, pooled=flat.pooled)
        potential, gradient = value_and_grad(particles, history)
        # log p(u) - log q(u) up to a constant: -U on the empty history + 1/2 |z|^2 (+ the constant log det).
        log_w = -potential + 0.5 * jnp.sum(normal**2, axis=1)
        log_w = log_w - jax.nn.logsumexp(log_w)
        exact = coords.draw_exact(k_exact, num_particles, dtype)
        draws = flat_draws(k_resample, particles, log_w, exact)
        return SmcState(history, particles, potential, gradient, log_w, exact, draws, jnp.asarray(initial_step_size, dtype))

    def update(key, state: SmcState, context: Array, outcome: Array, arm: Array | None = None) -> tuple[SmcState, SmcInfo]:
        dtype = state.particles.dtype
        k_resample, k_jitter, k_move, k_draws = jax.random.split(key, 4)
        hist = append(state.history, context, outcome, arm)
        # The observation's own term: U(u; D_n) - U(u; D_{n-1}) = -log p(o_n | x_n, u), and its gradient.
        term, term_grad = observation_term(state.particles, context, jnp.asarray(outcome, jnp.int32), arm)
        potential = state.potentials + term
        gradient = state.gradients + term_grad
        log_w = state.log_weights - term
        log_w = log_w - jax.nn.logsumexp(log_w)
        ess = 1.0 / jnp.sum(jnp.exp(2.0 * log_w)) / num_particles
        resample = ess < ess_threshold
        index = jnp.where(resample, systematic_resample(k_resample, log_w, num_particles), jnp.arange(num_particles))
        particles, potential, gradient = state.particles[index], potential[index], gradient[index]
        log_w = jnp.where(resample, jnp.full_like(log_w, -jnp.log(num_particles)), log_w)
        jitter = jax.random.uniform(k_jitter, (), dtype, 1.0 - step_jitter, 1.0 + step_jitter)
        particles, potential, gradient, accept = move(k_move, particles, potential, gradient, log_w, state.step_size * jitter, hist)
        step_size = jnp.clip(state.step_size * jnp.exp(accept - target_accept_prob), 1e-3, 10.0).astype(dtype)
        draws = flat_draws(k_draws, particles, log_w, state.exact)
        info = SmcInfo(ess.astype(dtype), resample.astype(dtype), accept.astype(dtype), state.step_size)
        return SmcState(hist, particles, potential, gradient, log_w, state.exact, draws, step_size), info

    def belief(state: SmcState) -> SampleBelief:
        return SampleBelief(state.draws)

    return Backend(init, update, belief)
