"""The back-end contract, after BlackJAX's ``SamplingAlgorithm`` and Optax's ``GradientTransformation``.

A back-end is a NamedTuple of three pure functions:

- ``init(prior) -> state``: from a prior :class:`~inference.belief.GaussianBelief`;
- ``update(key, state, context, outcome) -> state``: one arm's measurement update;
- ``belief(state) -> Belief``: what the predictive interface and the policies see.

Every function jits and vmaps; states are pytrees. Back-ends are selected by
name through :func:`get_backend`.
"""

from typing import Any, Callable, NamedTuple


class Backend(NamedTuple):
    """Three pure functions: ``init``, ``update``, ``belief`` (see module docstring)."""

    init: Callable[[Any], Any]
    update: Callable[[Any, Any, Any, Any], Any]
    belief: Callable[[Any], Any]


def _registry() -> dict[str, Callable[[], Backend]]:
    from inference.laplace import online_laplace

    return {"laplace": online_laplace}


def available_backends() -> tuple[str, ...]:
    """Names accepted by :func:`get_backend`."""
    return tuple(_registry())


def get_backend(name: str) -> Backend:
    """Build the back-end called ``name``.

    Raises
    ------
    ValueError
        For an unknown name; the message lists the known ones.
    """
    registry = _registry()
    if name not in registry:
        raise ValueError(f"unknown back-end {name!r}; choose one of {', '.join(registry)}")
    return registry[name]()
