r"""Each run's own posterior of the choice model, by its own NUTS chains, all runs in one program.

With ``runs="each"`` every run of a log has its own ``gamma`` and preference
(:mod:`evaluation.logs.inverse_aif`), so the posterior factorises over runs:

.. math::

    p(\gamma_{1:R}, p_{1:R} \mid a) = \prod_{r=1}^R p(\gamma_r, p_r \mid a_r).

One NUTS over the product shares one step size and one trajectory length
across the runs, so the hardest run sets them for all: on 16 simulated logs
of 60 steps it took 51 leapfrog steps per iteration on average, against 6-7
for each run alone. Here each run has its own chains
(:func:`inference.backends.nuts.run_nuts`, NumPyro's NUTS kernel with its own
step-size and diagonal mass adaptation, the chains vectorised), and the runs
follow one another in one compiled ``lax.map``. Vectorising the runs too was
slower: vectorised lanes move in lockstep, so every iteration waits for the
deepest tree of all of them (20 s against 1.7 s for those 16 logs).

The runs' segments are padded to the most of any run. A padded segment has
no decision, so under the ``"target"`` prior its term ``logsumexp_j 0 - log F``
is exactly 0, and under ``"dirichlet"`` its preference is drawn from its
prior; either way it changes nothing of the run's posterior, and its draws are
dropped (:func:`unpad_segments`).
"""

from collections import OrderedDict

import jax
import jax.numpy as jnp
import numpy as np
from numpyro.infer.util import constrain_fn, initialize_model, potential_energy

from inference.backends.nuts import run_nuts
from inference.memo import Same, frozen, remember


def per_run_segments(segment: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each decision's segment within its run (R, T), and each run's number of segments (R,).

    :func:`~evaluation.logs.inverse_aif.segments` numbers a run's segments
    consecutively (``runs="each"``), from the run's first.
    """
    first = segment.min(axis=1, keepdims=True)
    return segment - first, segment.max(axis=1) - first[:, 0] + 1


def fit_each_run(
    model, data: tuple, n_segments: np.ndarray, kwargs: dict, *, num_warmup: int, num_samples: int, num_chains: int, seed: int
):
    """NUTS per run of ``model(offset, q, choice, segment, group, 1, **kwargs)``.

    Parameters
    ----------
    model : the choice model (:func:`~evaluation.logs.inverse_aif.choice_model`).
    data : (offset (R, T, K), q (R, T, K, F), choice (R, T), segment within the run (R, T)).
    n_segments : (R,) each run's number of segments.

    Returns
    -------
    samples : dict of the constrained sites and deterministics, (chain, draw, run, ...), segments padded
    stats : dict ``diverging``, ``acceptance_rate``, each (chain, draw, run)
    """
    first_run = tuple(a[0] for a in data)
    sizes = (int(n_segments.max()), num_warmup, num_samples, num_chains)
    signature = (Same(model), frozen(kwargs), *sizes, tuple((a.shape, str(a.dtype)) for a in first_run))
    sampler = remember(_SAMPLERS, MAX_SAMPLERS, signature, lambda: _build_sampler(model, kwargs, *sizes, first_run))
    key = jax.random.PRNGKey(seed)
    samples, diverging, accept = sampler(jax.random.split(key, data[0].shape[0]), *data)
    chain_first = lambda a: np.moveaxis(np.asarray(a), 0, 2)  # noqa: E731  (run, chain, draw, ...) -> (chain, draw, run, ...)
    stats = {"diverging": chain_first(diverging), "acceptance_rate": chain_first(accept)}
    return {name: chain_first(v) for name, v in samples.items()}, stats


#: The compiled samplers, by model, prior, sizes and data shapes (:func:`inference.memo.remember`).
_SAMPLERS: OrderedDict = OrderedDict()
MAX_SAMPLERS = 8


def _build_sampler(model, kwargs, max_segments, num_warmup, num_samples, num_chains, first_run):
    """The compiled ``(run keys, *data) -> (samples, diverging, accept)``.

    ``first_run`` (one run's data) gives the latent sites' shapes; its values are not kept.
    """
    group = jnp.zeros(max_segments, dtype=jnp.int32)
    dtype = first_run[0].dtype

    def args(run_data):
        return (*run_data, group, 1)

    def potential(u, *run_data):
        return potential_energy(model, args(run_data), kwargs, u)

    shapes = initialize_model(jax.random.PRNGKey(0), model, model_args=args(first_run), model_kwargs=kwargs)[0].z

    def chain(chain_key, *run_data):
        k_init, k_run = jax.random.split(chain_key)
        leaves, tree = jax.tree.flatten(shapes)
        inits = jax.random.split(k_init, len(leaves))
        start = tree.unflatten([jax.random.uniform(k, x.shape, dtype, -2.0, 2.0) for k, x in zip(inits, leaves)])  # init_to_uniform
        draws, diverging, accept, _, _, _ = run_nuts(
            potential, k_run, run_data, start, jnp.asarray(1.0, dtype), None,
            num_warmup=num_warmup, num_samples=num_samples, max_tree_depth=10,
        )  # fmt: skip
        constrained = jax.vmap(lambda u: constrain_fn(model, args(run_data), kwargs, u, return_deterministic=True))(draws)
        return constrained, diverging, accept

    def run(inputs):  # one run's chains, vectorised
        run_key, *run_data = inputs
        return jax.vmap(lambda k: chain(k, *run_data))(jax.random.split(run_key, num_chains))

    return jax.jit(lambda keys, *data: jax.lax.map(run, (keys, *data)))


def unpad_segments(values: np.ndarray, n_segments: np.ndarray) -> np.ndarray:
    """(chain, draw, run, max segments, F) -> (chain, draw, segment, F): each run's own segments, in the log's order."""
    return np.concatenate([values[:, :, r, :n] for r, n in enumerate(n_segments)], axis=2)
