"""The back-end contract, after BlackJAX's ``SamplingAlgorithm`` and Optax's ``GradientTransformation``.

A back-end is a NamedTuple of three pure functions:

- ``init(key, prior) -> state``: from a prior :class:`~inference.belief.GaussianBelief`
  (the key seeds whatever the back-end draws at the start);
- ``update(key, state, context, outcome) -> (state, info)``: one arm's
  measurement update (a pooled model's joint back-end also takes the ``arm``,
  :mod:`inference.arms`). ``state`` is what the next update needs and nothing
  more; ``info`` is a NamedTuple of scalars about this update (NUTS
  divergences, a Newton residual, an ELBO), which the runner records per step
  and the next update never reads, as BlackJAX's kernels return
  ``(state, info)``;
- ``belief(state) -> Belief``: what the predictive interface and the policies see.

A back-end that conditions on a history (its registry entry says
``history=True``) keeps the arm's observations in the field ``history`` of
its state, an :class:`~inference.history.History`: the runner and the Agent
resize that buffer (:func:`inference.history.fit_histories`), and
:func:`with_history` gives a state a stored history, so that one update of
a back-end that is not sequential (``sequential=False``: its belief is a
function of the whole history) conditions on all of it; the EFE analysis
builds beliefs on stored histories so.

All three act on one arm; the runner vmaps them over arms and runs. Every
function jits and vmaps; states and infos are pytrees. Back-ends are built by
name through :func:`inference.backends.get_backend`. This module imports
nothing from the project, so the back-end modules and the registry import it
without a circle.
"""

from collections.abc import Callable
from typing import Any, NamedTuple


class Backend(NamedTuple):
    """Three pure functions: ``init``, ``update`` and ``belief`` (see the module docstring)."""

    init: Callable[[Any], Any]
    update: Callable[..., tuple[Any, NamedTuple]]
    belief: Callable[[Any], Any]


class NoInfo(NamedTuple):
    """The ``info`` of an update that reports nothing (the online Laplace step is closed-form)."""


def info_dict(info: NamedTuple) -> dict:
    """``info`` as ``{field: value}``, the form the runner records (``backend_<field>`` in the results)."""
    return dict(info._asdict())


def history_sizes(spec, name: str) -> tuple[Any, int, int]:
    """``(flat, capacity, n_features)`` of a :class:`~inference.backends.BackendSpec` for a back-end that keeps a history.

    Raises
    ------
    ValueError
        If the spec has no flat model (it was resolved for an online back-end) or its capacity is not positive.
    """
    if spec.flat is None or spec.capacity is None or spec.n_features is None:
        raise ValueError(f"back-end {name!r} conditions on a history: resolve its spec with n_features, n_outcomes and capacity")
    if int(spec.capacity) < 1:
        raise ValueError(f"back-end {name!r}: capacity must be positive, got {spec.capacity}")
    return spec.flat, int(spec.capacity), int(spec.n_features)


def with_history(state, history):
    """``state`` of a back-end that keeps a history, with ``history`` in place of its own (the contract above).

    Raises
    ------
    ValueError
        If the state has no ``history`` field (a back-end that keeps no history, or one that breaks the contract).
    """
    if "history" not in getattr(state, "_fields", ()):
        raise ValueError(f"a back-end that keeps a history holds it in its state's 'history' field; a {type(state).__name__} has none")
    return state._replace(history=history)
