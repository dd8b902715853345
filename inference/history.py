"""A fixed-capacity history of one arm's observations, for the batch back-ends.

NUTS, SVI and the batch Laplace condition on an arm's whole history. To keep
shapes static (one compilation per experiment), the history is a buffer of
``capacity`` rows with a mask; the NumPyro program gives masked rows exactly
zero log-likelihood (``numpyro.handlers.mask``).
"""

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array


class History(NamedTuple):
    """Observations of one arm.

    Attributes
    ----------
    contexts : (N, C) the contexts, zero in unused rows.
    outcomes : (N,) int32 the labels, zero in unused rows.
    mask : (N,) bool, True for the ``count`` rows in use.
    count : () int32, rows in use.
    arms : (N,) int32 the arm of each row, for a pooled model's joint history; ``None`` for one arm.
    """

    contexts: Array
    outcomes: Array
    mask: Array
    count: Array
    arms: Array | None = None


def empty_history(capacity: int, n_features: int, dtype=None, *, pooled: bool = False) -> History:
    """A history with room for ``capacity`` observations (with an ``arms`` column when ``pooled``).

    Raises
    ------
    ValueError
        If ``capacity`` is not positive.
    """
    if int(capacity) < 1:
        raise ValueError(f"history capacity must be positive, got {capacity}")
    dtype = dtype or jnp.result_type(float)
    return History(
        jnp.zeros((int(capacity), n_features), dtype),
        jnp.zeros((int(capacity),), jnp.int32),
        jnp.zeros((int(capacity),), bool),
        jnp.zeros((), jnp.int32),
        jnp.zeros((int(capacity),), jnp.int32) if pooled else None,
    )


def append(history: History, context: Array, outcome: Array, arm: Array | None = None) -> History:
    """Add one observation in the next free row (``arm`` goes in the ``arms`` column of a joint history).

    A full buffer keeps its first ``capacity`` rows (the write is dropped
    under ``jit``); :class:`bandits.agent.Agent` checks the count eagerly and
    raises before that happens.
    """
    index = history.count
    full = index >= history.mask.shape[0]
    contexts = jax.lax.dynamic_update_index_in_dim(history.contexts, context.astype(history.contexts.dtype), index, 0)
    outcomes = jax.lax.dynamic_update_index_in_dim(history.outcomes, jnp.asarray(outcome, jnp.int32), index, 0)
    mask = jax.lax.dynamic_update_index_in_dim(history.mask, jnp.asarray(True), index, 0)
    arms = history.arms
    if arms is not None:
        arms = jax.lax.dynamic_update_index_in_dim(arms, jnp.asarray(0 if arm is None else arm, jnp.int32), index, 0)
    new = History(contexts, outcomes, mask, index + 1, arms)
    return jax.tree.map(lambda old, upd: jnp.where(full, old, upd), history, new)
