r"""NUTS back-end: posterior draws over the arm's whole history, warm-started step to step.

After each observation NumPyro's NUTS (Hoffman and Gelman 2014, with
NumPyro's multinomial sampling and dual-averaging step-size and diagonal mass
adaptation) samples ``p(theta | D_k) ∝ exp(-U(theta))``, ``U`` the NumPyro
program's potential energy on the arm's fixed-capacity history
(:mod:`inference.model_density`). The functional kernel
(``numpyro.infer.hmc.hmc``) runs inside one ``lax.scan``, so the back-end
jits, vmaps over runs and compiles once per experiment.

Warm start: each update begins at the last draw of the previous one, with its
adapted step size and inverse mass matrix, and runs ``num_warmup`` adaptation
steps then ``num_samples`` kept draws. The belief is a
:class:`~inference.belief.SampleBelief` of those draws. Divergent transitions
are counted, not raised: the runner records them per step.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from numpyro.infer.hmc import hmc

from inference.backends.base import Backend, history_sizes
from inference.belief import GaussianBelief, SampleBelief
from inference.history import History, append, empty_history
from inference.model_density import FlatModel


class NutsState(NamedTuple):
    """State of one arm: history, draws, and the sampler's warm start."""

    history: History
    draws: Array  # (S, D)
    position: Array  # (D,)
    step_size: Array  # ()
    inverse_mass: Array  # (D,)


class NutsInfo(NamedTuple):
    """What one update reports about its kept draws."""

    divergences: Array  # () divergent transitions
    accept_prob: Array  # () mean acceptance probability
    leapfrog_steps: Array  # () mean leapfrog steps per draw


def run_nuts(
    flat: FlatModel,
    key: Array,
    history: History,
    position,
    step_size,
    inverse_mass,
    *,
    num_warmup: int,
    num_samples: int,
    max_tree_depth: int,
    target_accept_prob: float = 0.8,
):
    """Run NUTS on ``history`` from ``position``; return the kept states' fields and the adapted sampler."""

    def potential_fn_gen(*fields):
        return lambda theta: flat.potential(theta, History(*fields))

    init_kernel, sample_kernel = hmc(potential_fn_gen=potential_fn_gen, algo="NUTS")
    args = tuple(history)
    state = init_kernel(
        position,
        num_warmup,
        step_size=step_size,
        inverse_mass_matrix=inverse_mass,
        adapt_step_size=True,
        adapt_mass_matrix=True,
        dense_mass=False,
        target_accept_prob=target_accept_prob,
        max_tree_depth=max_tree_depth,
        model_args=args,
        rng_key=key,
    )

    def step(s, _):
        s = sample_kernel(s, model_args=args)
        return s, (s.z, s.diverging, s.accept_prob, s.num_steps)

    state, _ = jax.lax.scan(step, state, None, length=num_warmup)
    adapted_step, adapted_mass = state.adapt_state.step_size, state.adapt_state.inverse_mass_matrix
    state, (draws, diverging, accept, steps) = jax.lax.scan(step, state, None, length=num_samples)
    return draws, diverging, accept, steps, adapted_step, adapted_mass


def nuts(
    spec,
    *,
    num_warmup: int = 50,
    num_samples: int = 100,
    max_tree_depth: int = 5,
    initial_step_size: float = 0.1,
) -> Backend:
    """The NUTS back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end (any model: NUTS needs only the potential).
    num_warmup, num_samples : int
        Adaptation steps and kept draws per update.
    max_tree_depth : int
        At most ``2^max_tree_depth - 1`` leapfrog steps per draw (vmapped runs wait for the longest). The
        default 5 (31 steps) halves the cost of 100 vmapped runs against 6 (the longest tree sets each
        transition's time while the mean is about 13 steps either way) with the same accuracy against a
        long NUTS run at the default sizes, C = 8, F = 14, D = 126 (README, back-ends).
    initial_step_size : float
        Step size of the first update (adapted from then on).

    Raises
    ------
    ValueError
        If a count is not positive, or the spec has no history.
    """
    flat, capacity, n_features = history_sizes(spec, "nuts")
    if min(num_warmup, num_samples, max_tree_depth) < 1:
        raise ValueError("num_warmup, num_samples and max_tree_depth must be positive")

    def init(key, prior: GaussianBelief) -> NutsState:
        dtype = prior.mean.dtype
        # Draws of the prior (from ``key``) stand in until the first observation (the belief is the prior).
        normal = jax.random.normal(key, (num_samples, prior.mean.shape[0]), dtype)
        draws = prior.mean + normal @ jnp.linalg.cholesky(prior.cov).T
        return NutsState(
            empty_history(capacity, n_features, dtype, pooled=flat.pooled),
            draws,
            prior.mean,
            jnp.asarray(initial_step_size, dtype),
            jnp.diag(prior.cov),
        )

    def update(key, state: NutsState, context: Array, outcome: Array, arm: Array | None = None) -> tuple[NutsState, NutsInfo]:
        hist = append(state.history, context, outcome, arm)
        draws, diverging, accept, steps, step_size, mass = run_nuts(
            flat,
            key,
            hist,
            state.position,
            state.step_size,
            state.inverse_mass,
            num_warmup=num_warmup,
            num_samples=num_samples,
            max_tree_depth=max_tree_depth,
        )
        dtype = state.position.dtype
        info = NutsInfo(jnp.sum(diverging).astype(dtype), jnp.mean(accept).astype(dtype), jnp.mean(steps).astype(dtype))
        return NutsState(hist, draws, draws[-1], step_size.astype(dtype), mass.astype(dtype)), info

    def belief(state: NutsState) -> SampleBelief:
        return SampleBelief(state.draws)

    return Backend(init, update, belief)
