"""A fixed-capacity history of one arm's observations, for the batch back-ends.

NUTS, SVI and the batch Laplace condition on an arm's whole history. To keep
shapes static, the history is a buffer of ``capacity`` rows with a mask; the
NumPyro program gives masked rows exactly zero log-likelihood
(``numpyro.handlers.mask``), so the rows in use alone decide the posterior.

An update costs in proportion to the buffer's length, not to the rows in use.
The runner and the Agent therefore grow the buffer in buckets (:func:`fit_histories`): a few lengths, doubling, each compiled once, so an
update costs about what the arm's data costs.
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


#: The smallest history buffer of a batch back-end; buffers double from it as histories grow.
DEFAULT_BUCKET = 16


def bucket_capacity(needed: int, *, smallest: int, largest: int) -> int:
    """The bucket for ``needed`` rows: ``smallest * 2^j`` (the least that holds them), at most ``largest``.

    Raises
    ------
    ValueError
        If ``smallest`` is not positive or ``needed`` exceeds ``largest``.
    """
    if int(smallest) < 1:
        raise ValueError(f"the smallest history bucket must be positive, got {smallest}")
    if needed > largest:
        raise ValueError(f"{needed} rows do not fit a history capacity of {largest}")
    size = int(smallest)
    while size < needed:
        size *= 2
    return min(size, int(largest))


def history_length(state) -> int | None:
    """Rows of the (first) history buffer inside a back-end state; ``None`` when it holds none."""
    histories = [h for h in jax.tree.leaves(state, is_leaf=_is_history) if isinstance(h, History)]
    return int(histories[0].mask.shape[-1]) if histories else None


def resize_histories(state, capacity: int):
    """``state`` with every :class:`History` in it padded (or cut) to ``capacity`` rows.

    The buffers may carry leading batch axes (runs, arms). Padding adds masked
    rows, which add exactly nothing to the log density, so the back-end's
    belief is unchanged. Cutting keeps the first ``capacity`` rows and is only
    valid when no history holds more (not checked here, as the counts may be traced).
    """

    def resize(leaf):
        if not isinstance(leaf, History):
            return leaf
        rows = leaf.mask.shape[-1]

        def fit(a, axis):
            if capacity <= rows:
                return jax.lax.slice_in_dim(a, 0, capacity, axis=axis)
            widths = [(0, 0)] * a.ndim
            widths[axis % a.ndim] = (0, capacity - rows)
            return jnp.pad(a, widths)

        arms = None if leaf.arms is None else fit(leaf.arms, -1)
        return History(fit(leaf.contexts, -2), fit(leaf.outcomes, -1), fit(leaf.mask, -1), leaf.count, arms)

    return jax.tree.map(resize, state, is_leaf=_is_history)


def fit_histories(state, needed: int, *, smallest: int, largest: int):
    """``state`` with its history buffers at :func:`bucket_capacity` of ``needed`` rows (unchanged when already so).

    ``needed`` must cover the most rows any buffer in ``state`` holds, since a
    smaller bucket cuts rows off (:func:`resize_histories`).
    """
    size = bucket_capacity(needed, smallest=smallest, largest=largest)
    return state if size == history_length(state) else resize_histories(state, size)


def _is_history(node) -> bool:
    return isinstance(node, History)
