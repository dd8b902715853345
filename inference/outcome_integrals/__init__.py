"""Approximations of the outcome integrals ``q(o)`` and ``E H`` that the EFE needs, by name.

====================  ==========================================================
name                  rule
====================  ==========================================================
``laplace``           the paper's: Laplace evidence and KL per outcome
``mc``                Monte Carlo over logit draws (or a sample belief's draws)
``unscented``         ``2F + 1`` sigma points in logit space
``probit``            MacKay's probit predictive, delta-method ambiguity
``laplace-bridge``    Dirichlet matching, closed-form ambiguity
====================  ==========================================================
"""

import functools
import inspect

from inference.outcome_integrals.base import OutcomeIntegrals, OutcomeMoments, entropy
from inference.outcome_integrals.laplace import laplace, laplace_moments
from inference.outcome_integrals.laplace_bridge import dirichlet_alpha, laplace_bridge
from inference.outcome_integrals.monte_carlo import moments_from_draws, monte_carlo
from inference.outcome_integrals.probit import probit
from inference.outcome_integrals.unscented import unscented

#: Name -> factory of an :class:`OutcomeIntegrals`.
APPROXIMATIONS = {
    "laplace": laplace,
    "mc": monte_carlo,
    "unscented": unscented,
    "probit": probit,
    "laplace-bridge": laplace_bridge,
}


def approximation_options(name: str) -> tuple[str, ...]:
    """The options the approximation ``name`` takes (``n_samples`` for ``mc``, ``kappa`` for ``unscented``)."""
    _check_name(name)
    return tuple(inspect.signature(APPROXIMATIONS[name]).parameters)


def sample_count(name: str, n_samples: int) -> dict:
    """``{"n_samples": n_samples}`` when the approximation ``name`` draws samples (``mc``), else ``{}``.

    For a caller with one sample count for whichever approximation it is given
    (the ``aif`` policy, the EFE analysis); :func:`get_integrals` itself refuses
    an option the named approximation does not take.
    """
    return {"n_samples": n_samples} if "n_samples" in approximation_options(name) else {}


def get_integrals(name: str, **options) -> OutcomeIntegrals:
    """Build the approximation called ``name``.

    Parameters
    ----------
    name : str
        One of :data:`APPROXIMATIONS`.
    **options
        Options of that approximation (:func:`approximation_options`):
        ``n_samples`` (``mc``), ``kappa`` (``unscented``); the others take none.

    Raises
    ------
    ValueError
        For an unknown name (the message lists the known ones), an option the
        approximation does not take, or a bad option value.
    """
    accepted = approximation_options(name)
    unknown = sorted(set(options) - set(accepted))
    if unknown:
        raise ValueError(f"unknown option(s) {', '.join(unknown)} for EFE approximation {name!r}; it takes {', '.join(accepted) or 'none'}")
    key = (APPROXIMATIONS[name], tuple(sorted(options.items())))
    try:
        hash(key)
    except TypeError:  # an option that cannot be hashed: built anew
        return APPROXIMATIONS[name](**options)
    return _built(*key)


@functools.lru_cache(maxsize=64)
def _built(factory, options: tuple) -> OutcomeIntegrals:
    """One object per (registry entry, options): a policy holding it is then equal, as a pytree, to another made the same
    way, so both share one compiled loop (:mod:`evaluation.compiled_programs`). The integrals are pure functions."""
    return factory(**dict(options))


def _check_name(name: str) -> None:
    if name not in APPROXIMATIONS:
        raise ValueError(f"unknown EFE approximation {name!r}; choose one of {', '.join(APPROXIMATIONS)}")


__all__ = [
    "APPROXIMATIONS",
    "OutcomeIntegrals",
    "approximation_options",
    "OutcomeMoments",
    "dirichlet_alpha",
    "entropy",
    "get_integrals",
    "laplace",
    "laplace_bridge",
    "laplace_moments",
    "moments_from_draws",
    "sample_count",
    "monte_carlo",
    "probit",
    "unscented",
]
