"""The back-end contract, after BlackJAX's ``SamplingAlgorithm`` and Optax's ``GradientTransformation``.

A back-end is a NamedTuple of three pure functions:

- ``init(prior) -> state``: from a prior :class:`~inference.belief.GaussianBelief`;
- ``update(key, state, context, outcome) -> state``: one arm's measurement update;
- ``belief(state) -> Belief``: what the predictive interface and the policies see
  (all three act on one arm; the runner vmaps them over arms and runs);
- ``diagnostics(state) -> dict``: scalars about the last update (NUTS
  divergences, a Newton residual), recorded by the runner; empty by default.

Every function jits and vmaps; states are pytrees. Back-ends are selected by
name through :func:`get_backend`.
"""

from typing import Any, Callable, NamedTuple


class Backend(NamedTuple):
    """Three pure functions: ``init``, ``update``, ``belief`` (see module docstring)."""

    init: Callable[[Any], Any]
    update: Callable[[Any, Any, Any, Any], Any]
    belief: Callable[[Any], Any]
    diagnostics: Callable[[Any], dict] = lambda state: {}


#: Back-end names and what they are.
BACKENDS = {
    "laplace": "online logit-space Laplace (the paper's; softmax arm only)",
    "laplace-batch": "MAP and Hessian over the arm's whole history, from the NumPyro program",
    "nuts": "NumPyro NUTS over the arm's whole history, warm-started",
    "vi": "NumPyro SVI with an autoguide (multivariate, normal or lowrank), warm-started",
}

#: Back-ends that condition on a fixed-capacity history (need ``capacity``).
BATCH_BACKENDS = ("laplace-batch", "nuts", "vi")


def available_backends() -> tuple[str, ...]:
    """Names accepted by :func:`get_backend`."""
    return tuple(BACKENDS)


def check_backend(name: str) -> None:
    """Raise ``ValueError`` for an unknown back-end name (the message lists the known ones)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown back-end {name!r}; choose one of {', '.join(BACKENDS)}")


def get_backend(
    name: str,
    *,
    n_features: int | None = None,
    n_outcomes: int | None = None,
    capacity: int | None = None,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    model=None,
    **options,
) -> Backend:
    """Build the back-end called ``name``.

    Parameters
    ----------
    name : str
        One of :data:`BACKENDS`.
    n_features, n_outcomes : int
        C and F; required by the batch back-ends.
    capacity : int
        Most observations one arm can get (the runner passes the number of
        steps); required by the batch back-ends.
    prior_mean, prior_var : float
        The prior of the NumPyro program (the batch back-ends' log density).
    model : callable, optional
        The NumPyro arm program, :func:`models.softmax_arm` by default.
    **options
        Options of the back-end: ``num_warmup, num_samples, max_tree_depth``
        (nuts); ``guide, num_steps, num_particles, learning_rate, rank`` (vi);
        ``tol, max_iter`` (laplace-batch).

    Raises
    ------
    ValueError
        For an unknown name, a missing size, or an option the back-end does not take.
    """
    check_backend(name)
    from models import softmax_arm

    model = softmax_arm if model is None else model
    if name == "laplace":
        if model is not softmax_arm:
            raise ValueError("the online 'laplace' back-end is specific to the softmax arm; use a batch back-end")
        if options:
            raise ValueError(f"back-end 'laplace' takes no options, got {', '.join(options)}")
        from inference.laplace import online_laplace

        return online_laplace()
    if n_features is None or n_outcomes is None or capacity is None:
        raise ValueError(f"back-end {name!r} needs n_features, n_outcomes and capacity (the longest history of one arm)")
    from inference.model_density import flat_model

    flat = flat_model(model, {"n_outcomes": n_outcomes, "prior_mean": prior_mean, "prior_var": prior_var},
                      (n_features + 1, n_outcomes))
    if name == "laplace-batch":
        from inference.laplace_batch import batch_laplace as factory
    elif name == "nuts":
        from inference.nuts import nuts as factory
    else:
        from inference.svi import svi as factory
    try:
        return factory(flat, capacity, n_features, **options)
    except TypeError as err:
        raise ValueError(f"bad option for back-end {name!r}: {err}") from None
