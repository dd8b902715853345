"""Input checks that give clear errors and stay out of the way under ``jit``.

Shape checks always run (shapes are static). Value checks (NaN, range) run
only on concrete arrays: inside a traced function the values are unknown.
"""

from __future__ import annotations

import functools
import math
import numbers
import sys
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from jax import Array


def is_concrete(x) -> bool:
    """True when ``x`` holds values now (not a tracer inside jit/vmap/scan).

    Without JAX loaded nothing can be a tracer, so this module imports no JAX:
    the CLI checks its arguments with it before JAX loads.
    """
    jax = sys.modules.get("jax")
    return jax is None or not isinstance(x, jax.core.Tracer)


def check_context(context: Array, n_features: int, *, name: str = "context", batch_shape=None) -> None:
    """Raise ``ValueError`` if ``context`` has the wrong shape or non-finite entries."""
    expected = (n_features,) if batch_shape is None else tuple(batch_shape) + (n_features,)
    shape = tuple(np.shape(context))
    if shape != expected:
        raise ValueError(f"{name} must have shape {expected} (C = {n_features} features), got {shape}")
    if is_concrete(context) and not np.all(np.isfinite(np.asarray(context))):
        raise ValueError(f"{name} contains NaN or infinite values")


def repeated(values) -> list:
    """The values that occur more than once in ``values``, each once, in the order they first appear."""
    values = list(values)
    return [v for i, v in enumerate(values) if values.count(v) > 1 and values.index(v) == i]


def check_positive_real(value, name: str) -> float:
    """``value`` as a float when it is a real number (not a bool), positive and finite; else a ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0 < value < math.inf:
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return float(value)


def check_count(value, name: str, *, minimum: int = 1) -> int:
    """``value`` as an int when it is an integer (not a bool) of at least ``minimum``; else a ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        kind = "a positive integer" if minimum == 1 else f"an integer >= {minimum}"
        raise ValueError(f"{name} must be {kind}, got {value!r}")
    return int(value)


def check_outcome(outcome, n_outcomes: int) -> None:
    """Raise ``ValueError`` if ``outcome`` is not an integer label in ``0..F-1``."""
    if np.ndim(outcome) != 0:
        raise ValueError(f"outcome must be a scalar label, got shape {np.shape(outcome)}")
    if is_concrete(outcome):
        value = np.asarray(outcome)
        if not np.issubdtype(value.dtype, np.integer) or not 0 <= int(value) < n_outcomes:
            raise ValueError(f"outcome must be an integer in 0..{n_outcomes - 1}, got {value!r}")


def check_index(value, size: int, name: str) -> int:
    """``value`` as an int when it is a scalar integer (Python, NumPy or a 0-d integer array; not a bool) in ``0..size-1``.

    Raises
    ------
    ValueError
        Naming ``name`` for a float (even ``2.0``), a string, a bool, an array
        with more than one value or an integer out of range.
    """
    if isinstance(value, (bool, np.bool_, str, bytes)) or np.ndim(value) != 0:
        raise ValueError(f"{name} must be an integer in 0..{size - 1}, got {value!r}")
    array = np.asarray(value)
    if not np.issubdtype(array.dtype, np.integer) or not 0 <= int(array) < size:
        raise ValueError(f"{name} must be an integer in 0..{size - 1}, got {value!r}")
    return int(array)


#: Seeds are drawn into 64-bit integers (``jax.random.PRNGKey``, NumPy generators).
MAX_SEED = 2**63 - 1


def check_seed(value, name: str = "seed") -> int:
    """``value`` as an int when it is an integer in ``0..2^63 - 1``; else a ``ValueError`` naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value <= MAX_SEED:
        raise ValueError(f"{name} must be an integer in 0..2**63 - 1, got {value!r}")
    return int(value)


def check_counts(what: str, **counts) -> None:
    """Refuse options that must be integers >= 1 (a bool, ``2.5`` and ``0`` included), in one line naming them all.

    ``check_counts("smc", num_particles=128, num_moves=True)`` raises
    "smc: num_particles and num_moves must be positive integers, got 128, True".
    """
    if any(isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1 for v in counts.values()):
        names = list(counts)
        listed = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
        kind = "a positive integer" if len(names) == 1 else "positive integers"
        raise ValueError(f"{what}: {listed} must be {kind}, got {', '.join(repr(v) for v in counts.values())}")


@functools.lru_cache
def _raw_key_shape(impl: str) -> tuple:
    """The shape of one raw key of the PRNG implementation ``impl`` (``(2,)`` for threefry), traced once."""
    import jax

    return jax.eval_shape(lambda: jax.random.key_data(jax.random.key(0))).shape


def check_key(key, name: str = "key"):
    """``key`` when it is one JAX PRNG key: a typed key of shape () (``jax.random.key``) or the raw uint32 data of
    one key of the default implementation (``jax.random.PRNGKey``); else a ``ValueError`` naming it.

    JAX's own error for a seed given where a key belongs (``decide(0, ...)``) speaks of "invalid PRNG key data".
    """
    import jax
    import jax.numpy as jnp

    if isinstance(key, jax.Array) and jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if key.shape == ():
            return key
    elif isinstance(key, jax.Array | np.ndarray) and key.dtype == np.uint32:
        if key.shape == _raw_key_shape(jax.config.jax_default_prng_impl):
            return key
    shown = f"an array of shape {key.shape} and dtype {key.dtype}" if hasattr(key, "shape") and hasattr(key, "dtype") else repr(key)
    raise ValueError(f"{name} must be one JAX PRNG key (jax.random.key(seed) or jax.random.PRNGKey(seed)), got {shown}")


#: An environment variable that caps the memory aif-cmab may plan to use, in bytes (for a shared machine, and for tests).
MEMORY_LIMIT_ENV = "AIF_CMAB_MEMORY_LIMIT"


def available_memory() -> int | None:
    """Bytes this process may plan to use: ``$AIF_CMAB_MEMORY_LIMIT``, else the machine's available memory (None if unknown)."""
    import os

    limit = os.environ.get(MEMORY_LIMIT_ENV)
    if limit:
        try:
            return int(float(limit))
        except ValueError:
            raise ValueError(f"${MEMORY_LIMIT_ENV} must be a number of bytes, got {limit!r}") from None
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _gib(nbytes: float) -> str:
    return f"{nbytes / 2**30:.3g} GiB" if nbytes >= 2**27 else f"{nbytes / 2**20:.3g} MiB"


def check_memory(nbytes: float, what: str, *, hint: str = "") -> None:
    """Refuse, before allocating, work whose arrays need more than 80 % of :func:`available_memory`.

    Raises
    ------
    ValueError
        With the estimate, the limit and ``hint`` (what to make smaller).
    """
    available = available_memory()
    if available is not None and nbytes > 0.8 * available:
        raise ValueError(
            f"{what} needs about {_gib(nbytes)} of memory, more than the {_gib(0.8 * available)} it may use "
            f"(80 % of the {_gib(available)} available{'; ' + hint if hint else ''})"
        )
