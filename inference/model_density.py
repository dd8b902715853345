"""The log density of an arm's latent parameter, read from its NumPyro program.

The batch back-ends (batch Laplace, NUTS, SVI) never write a likelihood by
hand: they evaluate the NumPyro program of :mod:`models` on the arm's
:class:`~inference.history.History` with
:func:`numpyro.infer.util.potential_energy` (the negative log joint in the
unconstrained space of the latent site). The latent is handled as a flat
vector, flattened row-major as in :mod:`models.layout`.
"""

from typing import Callable, NamedTuple

import jax.numpy as jnp
from jax import Array
from jax.flatten_util import ravel_pytree
from numpyro.infer.util import potential_energy

from inference.history import History


class FlatModel(NamedTuple):
    """A NumPyro arm program seen as a function of a flat latent vector.

    Attributes
    ----------
    model : the program with its hyperparameters bound: ``model(contexts, outcomes, mask=mask)``.
    latent : name of the latent sample site.
    unravel : flat (D,) -> ``{latent: array}``.
    dim : D.
    """

    model: Callable
    latent: str
    unravel: Callable[[Array], dict]
    dim: int

    def potential(self, theta: Array, history: History) -> Array:
        """``-log p(theta, outcomes | contexts)`` over the rows of ``history`` in use."""
        return potential_energy(
            self.model, (history.contexts, history.outcomes), {"mask": history.mask}, self.unravel(theta)
        )


def flat_model(model: Callable, model_kwargs: dict, latent_shape: tuple[int, ...], latent: str = "theta", dtype=None) -> FlatModel:
    """Bind ``model_kwargs`` to ``model`` and flatten its latent site of shape ``latent_shape``."""

    def bound(contexts, outcomes=None, mask=None):
        return model(contexts, outcomes, mask=mask, **model_kwargs)

    dtype = dtype or jnp.result_type(float)
    flat, unravel = ravel_pytree({latent: jnp.zeros(latent_shape, dtype)})
    return FlatModel(bound, latent, unravel, int(flat.shape[0]))

