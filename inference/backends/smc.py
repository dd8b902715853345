r"""SMC back-end: a particle approximation of the arm's posterior, reweighted per observation, rejuvenated when it degenerates.

Iterated batch importance sampling with resample-move (Chopin 2002). The
state holds ``P`` particles :math:`\theta^{(p)}` of the flat unconstrained
latent with normalised log weights :math:`\log w^{(p)}`. An observation
:math:`(x_n, o_n)` multiplies each weight by its likelihood,

.. math::

    \log w^{(p)} \leftarrow \log w^{(p)} + \log p(o_n \mid x_n, \theta^{(p)}) - \log Z,
    \qquad \log p(o_n \mid x_n, \theta) = U(\theta; D_{n-1}) - U(\theta; D_n),

with :math:`U` the NumPyro program's potential energy
(:mod:`inference.model_density`), so the increment is read from the program
alone, for any model. When the effective sample size
:math:`\mathrm{ESS} = 1 / \sum_p (w^{(p)})^2` falls below
``ess_threshold * P``, the particles are resampled (systematic resampling)
and each is moved by ``num_moves`` HMC transitions (NumPyro's ``hmc``
kernel, ``num_leapfrog`` leapfrog steps) that leave
:math:`p(\theta \mid D_n) \propto \exp(-U(\theta; D_n))` invariant. The
moves' inverse mass matrix is the weighted variance of the particles before
resampling, and their step size adapts from update to update,
:math:`\epsilon \leftarrow \epsilon \exp(\bar\alpha - \alpha^*)`, towards the
acceptance :math:`\alpha^* = ` ``target_accept_prob``. The weights start at
:math:`\log p(\theta) - \log q(\theta)` for particles drawn from the starting
Gaussian ``q`` (zero for the softmax arm, whose prior is that Gaussian; the
correction for a model whose starting belief is a moment-matched Gaussian).

Cost per update: two program evaluations per particle for the reweighting,
and, only when the ESS falls, ``num_moves * num_leapfrog`` gradients of
:math:`U` over the history per particle, all particles at once. Under
``vmap`` (the runner's runs) ``lax.cond`` computes both branches, so there
every update pays for the move; a single :class:`~bandits.agent.Agent`
pays only when it moves.

The belief is a :class:`~inference.belief.SampleBelief` of ``P`` equally
weighted draws: a systematic resample of the weighted particles, kept in the
state (the weighted cloud itself goes on unresampled until its ESS falls).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from numpyro.infer.hmc import hmc

from inference.backends.base import Backend, history_sizes
from inference.belief import GaussianBelief, SampleBelief
from inference.history import History, append, empty_history


class SmcState(NamedTuple):
    """State of one arm: history, weighted particles, their equally weighted resample, the moves' step size."""

    history: History
    particles: Array  # (P, D)
    log_weights: Array  # (P,) normalised: logsumexp = 0
    draws: Array  # (P, D) equally weighted, the belief
    step_size: Array  # ()


class SmcInfo(NamedTuple):
    """What one update reports."""

    ess: Array  # () effective sample size after the reweighting, as a fraction of P
    resampled: Array  # () 1 when the update resampled and moved the particles, else 0
    accept_prob: Array  # () mean acceptance of the HMC moves (NaN when none ran)


def systematic_resample(key: Array, log_weights: Array, n: int) -> Array:
    r"""Indices of ``n`` systematic-resampling draws from normalised ``log_weights``.

    One uniform :math:`u`; draw :math:`i` takes the particle whose cumulative
    weight first exceeds :math:`(u + i) / n`, so particle :math:`p` appears
    :math:`\lfloor n w^{(p)} \rfloor` or :math:`\lceil n w^{(p)} \rceil` times.
    """
    cumulative = jnp.cumsum(jnp.exp(log_weights))
    points = (jax.random.uniform(key, (), log_weights.dtype) + jnp.arange(n, dtype=log_weights.dtype)) / n
    return jnp.clip(jnp.searchsorted(cumulative / cumulative[-1], points), 0, log_weights.shape[0] - 1)


def smc(
    spec,
    *,
    num_particles: int = 256,
    ess_threshold: float = 0.5,
    num_moves: int = 2,
    num_leapfrog: int = 3,
    initial_step_size: float = 0.3,
    target_accept_prob: float = 0.65,
) -> Backend:
    """The SMC back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end (any model: SMC needs only the potential).
    num_particles : int
        Particles P (also the belief's draws).
    ess_threshold : float
        Resample and move when the ESS falls below this fraction of P, in (0, 1].
    num_moves, num_leapfrog : int
        HMC transitions per rejuvenation and leapfrog steps per transition.
    initial_step_size : float
        Step size of the first rejuvenation (adapted from then on).
    target_accept_prob : float
        Acceptance the step size adapts towards, in (0, 1).

    Raises
    ------
    ValueError
        If a count is not positive, a fraction is outside its range, or the spec has no history.
    """
    flat, capacity, n_features = history_sizes(spec, "smc")
    if min(num_particles, num_moves, num_leapfrog) < 1:
        raise ValueError("num_particles, num_moves and num_leapfrog must be positive")
    if not 0.0 < ess_threshold <= 1.0 or not 0.0 < target_accept_prob < 1.0 or not initial_step_size > 0.0:
        raise ValueError("need 0 < ess_threshold <= 1, 0 < target_accept_prob < 1 and initial_step_size > 0")

    def potentials(particles: Array, history: History) -> Array:
        return jax.vmap(flat.potential, in_axes=(0, None))(particles, history)

    def init(key, prior: GaussianBelief) -> SmcState:
        dtype = prior.mean.dtype
        k_draw, k_resample = jax.random.split(key)
        chol = jnp.linalg.cholesky(prior.cov)
        normal = jax.random.normal(k_draw, (num_particles, prior.mean.shape[0]), dtype)
        particles = prior.mean + normal @ chol.T
        history = empty_history(capacity, n_features, dtype, pooled=flat.pooled)
        # log p(theta) - log q(theta) up to a constant: -U on the empty history + 1/2 |z|^2 (+ the constant log det).
        log_w = -potentials(particles, history) + 0.5 * jnp.sum(normal**2, axis=1)
        log_w = log_w - jax.nn.logsumexp(log_w)
        draws = particles[systematic_resample(k_resample, log_w, num_particles)]
        return SmcState(history, particles, log_w, draws, jnp.asarray(initial_step_size, dtype))

    def move(key, particles, log_w, step_size, history: History):
        """Resample, then ``num_moves`` HMC transitions per particle on ``history``; new particles and mean acceptance."""
        k_resample, k_move = jax.random.split(key)
        w = jnp.exp(log_w)
        mean = w @ particles
        variance = jnp.maximum(w @ (particles - mean) ** 2, 1e-8)  # the moves' diagonal inverse mass
        start = particles[systematic_resample(k_resample, log_w, num_particles)]
        args = tuple(history)

        def potential_fn_gen(*fields):
            return lambda theta: flat.potential(theta, History(*fields))

        init_kernel, sample_kernel = hmc(potential_fn_gen=potential_fn_gen, algo="HMC")

        def transitions(k, theta):
            state = init_kernel(
                theta,
                0,
                step_size=step_size,
                inverse_mass_matrix=variance,
                adapt_step_size=False,
                adapt_mass_matrix=False,
                num_steps=num_leapfrog,
                trajectory_length=None,  # else NumPyro sets the step size to 2 pi / num_steps
                model_args=args,
                rng_key=k,
            )

            def step(s, _):
                s = sample_kernel(s, model_args=args)
                return s, s.accept_prob

            state, accept = jax.lax.scan(step, state, None, length=num_moves)
            return state.z, jnp.mean(accept)

        moved, accept = jax.vmap(transitions)(jax.random.split(k_move, num_particles), start)
        return moved, jnp.mean(accept)

    def update(key, state: SmcState, context: Array, outcome: Array, arm: Array | None = None) -> tuple[SmcState, SmcInfo]:
        dtype = state.particles.dtype
        k_move, k_resample = jax.random.split(key)
        hist = append(state.history, context, outcome, arm)
        row = empty_history(1, n_features, dtype, pooled=flat.pooled)
        increment = potentials(state.particles, row) - potentials(state.particles, append(row, context, outcome, arm))
        log_w = state.log_weights + increment
        log_w = log_w - jax.nn.logsumexp(log_w)
        ess = 1.0 / jnp.sum(jnp.exp(2.0 * log_w)) / num_particles
        resample = ess < ess_threshold

        def moved(_):
            particles, accept = move(k_move, state.particles, log_w, state.step_size, hist)
            step = jnp.clip(state.step_size * jnp.exp(accept - target_accept_prob), 1e-4, 10.0)
            return particles, jnp.full_like(log_w, -jnp.log(num_particles)), step.astype(dtype), accept.astype(dtype)

        def kept(_):
            return state.particles, log_w, state.step_size, jnp.asarray(jnp.nan, dtype)

        particles, log_w, step_size, accept = jax.lax.cond(resample, moved, kept, None)
        draws = particles[systematic_resample(k_resample, log_w, num_particles)]
        info = SmcInfo(ess.astype(dtype), resample.astype(dtype), accept)
        return SmcState(hist, particles, log_w, draws, step_size), info

    def belief(state: SmcState) -> SampleBelief:
        return SampleBelief(state.draws)

    return Backend(init, update, belief)
