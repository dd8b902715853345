"""Floating-point precision as an argument, never a global switch made at import.

Biases near -20 and the paper's wide prior N(0.5, 5 I) need double precision
(docs/design.md, section 2), so the public entry points (``Agent``,
``run_scenario``, ``run_experiment``, ``analyze_efe``, ``build_instance``, the
CLI, the bench) take ``precision="float64"`` by default and compute inside
:func:`computing_in`, JAX's thread-local ``enable_x64`` context. Importing
any package of the project changes no JAX setting. Below the entry points
every function follows the dtype of the arrays it is given, so a user who
calls them directly chooses with JAX's own switch
(``jax.config.update("jax_enable_x64", True)``) or with :func:`computing_in`.
"""

import contextlib
import functools
import inspect

import jax

#: Precision name -> whether it needs JAX's 64-bit mode.
PRECISIONS = {"float64": True, "float32": False}


def check_precision(precision: str) -> str:
    """Return ``precision`` if it is one of :data:`PRECISIONS`; raise ``ValueError`` naming them otherwise."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; choose one of {', '.join(PRECISIONS)}")
    return precision


@contextlib.contextmanager
def computing_in(precision: str = "float64"):
    """Context in which JAX makes and computes arrays at ``precision`` (``jax.enable_x64``, thread-local).

    Examples
    --------
    >>> import jax.numpy as jnp
    >>> with computing_in("float64"):
    ...     print(jnp.zeros(1).dtype)
    float64
    """
    with jax.enable_x64(PRECISIONS[check_precision(precision)]):
        yield


def with_precision(function):
    """Decorator: run ``function`` inside :func:`computing_in` of its ``precision`` keyword (float64 by default).

    The wrapped function must have a ``precision`` parameter; a method may
    instead read ``self.precision`` (set it before the first decorated call).
    """
    signature = inspect.signature(function)
    parameters = signature.parameters
    if "precision" not in parameters and "self" not in parameters:
        raise TypeError(f"{function.__qualname__} has no precision parameter")

    @functools.wraps(function)
    def wrapped(*args, **kwargs):
        if "precision" in parameters:
            bound = signature.bind_partial(*args, **kwargs)
            precision = bound.arguments.get("precision", parameters["precision"].default)
        else:
            precision = getattr(args[0], "precision", "float64")
        with computing_in(precision):
            return function(*args, **kwargs)

    return wrapped
