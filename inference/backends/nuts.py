r"""NUTS back-end: posterior draws over the arm's whole history, warm-started step to step.

After each observation NumPyro's NUTS (Hoffman and Gelman 2014, with
NumPyro's multinomial sampling and dual-averaging step-size and diagonal mass
adaptation) samples ``p(u | D_k) ∝ exp(-U(u))``, ``U`` the NumPyro
program's potential energy on the arm's fixed-capacity history
(:mod:`inference.model_density`), in the back-end's coordinates
(:mod:`inference.coordinates`: the softmax contrasts, with the class means
drawn exactly, where the model allows them). The functional kernel
(``numpyro.infer.hmc.hmc``) runs inside one ``lax.scan``, so the back-end
jits, vmaps over runs and compiles once per experiment.

Dense metric (``dense_metric=True``; off by default, see :func:`nuts`): before each update the
Hessian of ``U`` on the new history is taken at the mean of the previous
update's draws, :math:`\nabla^2 U(\bar u) = L L^T` (the logit-space sum for the
paper's arm), and NUTS runs in the whitened coordinates
:math:`z = L^T (u - \bar u)`; a Gaussian posterior is then a standard normal
there, and the trees are short. NumPyro's diagonal adaptation still runs on
top, starting from the previous update's.

Warm start: each update begins at the last draw of the previous one, with its
adapted step size and inverse mass matrix, and runs ``num_warmup`` adaptation
steps then ``num_samples`` kept draws. The belief is a
:class:`~inference.belief.SampleBelief` of those draws (of the flat latent).
Divergent transitions are counted, not raised: the runner records them per step.
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array
from jax.scipy.linalg import solve_triangular
from numpyro.infer.hmc import hmc

from inference.backends.base import Backend, history_sizes
from inference.backends.batch_laplace import modified_cholesky
from inference.belief import GaussianBelief, SampleBelief
from inference.coordinates import coordinates
from inference.history import History, append, empty_history
from inference.validation import check_counts


class NutsState(NamedTuple):
    """State of one arm: history, draws, and the sampler's warm start."""

    history: History
    draws: Array  # (S, D) of the flat latent
    position: Array  # (dim,) the last draw, in the back-end's coordinates
    step_size: Array  # ()
    inverse_mass: Array  # (dim,) NumPyro's adapted diagonal, in the whitened coordinates
    centre: Array  # (dim,) the previous draws' mean: where the next update's metric is taken


class NutsInfo(NamedTuple):
    """What one update reports about its kept draws."""

    divergences: Array  # () divergent transitions
    accept_prob: Array  # () mean acceptance probability
    leapfrog_steps: Array  # () mean leapfrog steps per draw


def run_nuts(
    potential,
    key: Array,
    args: tuple,
    position,
    step_size,
    inverse_mass,
    *,
    num_warmup: int,
    num_samples: int,
    max_tree_depth: int,
    target_accept_prob: float = 0.8,
):
    """Run NUTS on ``potential(z, *args)`` from ``position``; return the kept states' fields and the adapted sampler.

    ``args`` are arrays (NumPyro's ``model_args``), e.g. the fields of a :class:`~inference.history.History`.
    """

    def potential_fn_gen(*fields):
        return lambda z: potential(z, *fields)

    init_kernel, sample_kernel = hmc(potential_fn_gen=potential_fn_gen, algo="NUTS")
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


def whitened_potential(coords):
    r"""``(z, *history fields, centre, L^{-1}) -> U(centre + L^{-T} z)``: the potential in the coordinates whitened by ``L L^T``.

    Row-wise ``u = centre + z @ L^{-1}``: the inverse is formed once per update, so a gradient costs a product,
    not a triangular solve (which XLA runs one lane at a time under ``vmap``).
    """

    def potential(z, *fields):
        *hist, centre, unwhiten = fields
        return coords.potential(centre + z @ unwhiten, History(*hist))

    return potential


def nuts(
    spec,
    *,
    num_warmup: int = 50,
    num_samples: int = 100,
    max_tree_depth: int = 5,
    initial_step_size: float = 0.1,
    contrast: bool | None = None,
    dense_metric: bool = False,
) -> Backend:
    """The NUTS back-end over ``spec.flat`` with room for ``spec.capacity`` observations per arm.

    Parameters
    ----------
    spec : BackendSpec
        Resolved for a history back-end (any model: NUTS needs only the potential).
    num_warmup, num_samples : int
        Adaptation steps and kept draws per update.
    max_tree_depth : int
        At most ``2^max_tree_depth - 1`` leapfrog steps per draw (vmapped runs wait for the longest).
    initial_step_size : float
        Step size of the first update (adapted from then on).
    contrast : bool, optional
        Sample the softmax contrasts and draw the class means exactly (:mod:`inference.coordinates`);
        the default takes them where the model allows.
    dense_metric : bool
        Whiten by the Hessian at the previous draws' mean before each update (the module docstring). Off by
        default: at the default instance's sizes the trees still reach the depth limit (the posterior of a
        vague prior cut by a few observations is closer to a truncated Gaussian than to one Gaussian), and the
        D x D product in every gradient made an update 2.5 times as expensive (8.0 s against 3.2 s for 100
        runs at a 32-row buffer, 2 cores).

    Raises
    ------
    ValueError
        If a count is not positive, the spec has no history, or ``contrast=True`` is asked of a model
        without the softmax layout and the paper's prior.
    """
    flat, capacity, n_features = history_sizes(spec, "nuts")
    check_counts("nuts", num_warmup=num_warmup, num_samples=num_samples, max_tree_depth=max_tree_depth)
    if not isinstance(dense_metric, bool):
        raise ValueError(f"nuts: dense_metric must be true or false, got {dense_metric!r}")
    coords = coordinates(spec, contrast, "nuts")
    whitened = whitened_potential(coords)

    def plain(u, *fields):
        return coords.potential(u, History(*fields))

    def init(key, prior: GaussianBelief) -> NutsState:
        dtype = prior.mean.dtype
        # Draws of the prior (from ``key``) stand in until the first observation (the belief is the prior).
        normal = jax.random.normal(key, (num_samples, prior.mean.shape[0]), dtype)
        draws = prior.mean + normal @ jnp.linalg.cholesky(prior.cov).T
        start = coords.gaussian_from_flat(prior)
        return NutsState(
            empty_history(capacity, n_features, dtype, pooled=flat.pooled),
            draws,
            start.mean,
            jnp.asarray(initial_step_size, dtype),
            jnp.diag(start.cov) if not dense_metric else jnp.ones(coords.dim, dtype),
            start.mean,
        )

    def update(key, state: NutsState, context: Array, outcome: Array, arm: Array | None = None) -> tuple[NutsState, NutsInfo]:
        dtype = state.position.dtype
        # Raw coordinates draw nothing exactly, so the sampler keeps the whole key: the same draws as before
        # the contrasts existed, for every model without them.
        k_run, k_exact = jax.random.split(key) if coords.exact_dim else (key, key)
        hist = append(state.history, context, outcome, arm)
        centre = state.centre
        if dense_metric:  # NUTS in z = L^T (u - centre), L L^T the Hessian at the previous draws' mean
            chol = modified_cholesky(coords.hessian(hist)(centre), flat.log_concave)
            unwhiten = solve_triangular(chol, jnp.eye(coords.dim, dtype=dtype), lower=True)  # L^{-1}
            potential, args, start = whitened, (*tuple(hist), centre, unwhiten), (state.position - centre) @ chol
        else:  # NUTS in u itself: no D x D product in the gradients
            potential, args, start = plain, tuple(hist), state.position
        z, diverging, accept, steps, step_size, mass = run_nuts(
            potential,
            k_run,
            args,
            start,
            state.step_size,
            state.inverse_mass,
            num_warmup=num_warmup,
            num_samples=num_samples,
            max_tree_depth=max_tree_depth,
        )
        u = centre + z @ unwhiten if dense_metric else z
        draws = coords.to_flat(u, coords.draw_exact(k_exact, num_samples, dtype))
        info = NutsInfo(jnp.sum(diverging).astype(dtype), jnp.mean(accept).astype(dtype), jnp.mean(steps).astype(dtype))
        new_centre = jnp.mean(u, axis=0) if dense_metric else centre
        return NutsState(hist, draws, u[-1], step_size.astype(dtype), mass.astype(dtype), new_centre), info

    def belief(state: NutsState) -> SampleBelief:
        return SampleBelief(state.draws)

    return Backend(init, update, belief)
