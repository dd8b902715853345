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

The registry :data:`APPROXIMATIONS` is data: each entry names its factory as
``"module:function"``, imported when an approximation is built, with its
description and the options it takes. Importing this package therefore loads
no JAX, so the CLI's help and early checks read the same table the library
builds from. Adding an approximation is its module and one entry
(:func:`register_approximation` from outside the package). The other public
names (:class:`~inference.outcome_integrals.base.OutcomeIntegrals`, ...) are
imported from their modules on first use.
"""

import functools
import inspect
from collections.abc import Callable
from typing import NamedTuple

from models._lazy import lazy_exports, load, register_entry


class ApproximationEntry(NamedTuple):
    """A registered EFE approximation.

    Attributes
    ----------
    description : str
        One line, shown by the CLI's help.
    factory : str or callable
        ``"module:function"`` (imported when needed) or the factory itself; it
        returns an :class:`~inference.outcome_integrals.base.OutcomeIntegrals`.
    options : tuple of str
        The keyword options the factory takes (``n_samples``, ``kappa``); the
        conformance suite checks them against the factory's signature.
    """

    description: str
    factory: str | Callable
    options: tuple[str, ...] = ()


#: Name -> approximation.
APPROXIMATIONS: dict[str, ApproximationEntry] = {
    "laplace": ApproximationEntry("the paper's Laplace evidence and KL per outcome", "inference.outcome_integrals.laplace:laplace"),
    "mc": ApproximationEntry(
        "Monte Carlo over logit draws (or a sample belief's own draws)",
        "inference.outcome_integrals.monte_carlo:monte_carlo",
        ("n_samples",),
    ),
    "unscented": ApproximationEntry("2F + 1 sigma points in logit space", "inference.outcome_integrals.unscented:unscented", ("kappa",)),
    "probit": ApproximationEntry("MacKay's probit predictive, delta-method ambiguity", "inference.outcome_integrals.probit:probit"),
    "laplace-bridge": ApproximationEntry(
        "Dirichlet matching of the logit Gaussian, closed-form ambiguity", "inference.outcome_integrals.laplace_bridge:laplace_bridge"
    ),
}


def register_approximation(name: str, entry: ApproximationEntry, *, replace: bool = False) -> ApproximationEntry:
    """Add ``entry`` to :data:`APPROXIMATIONS` under ``name`` (``replace=True`` to change a registered one).

    Raises
    ------
    ValueError
        If ``name`` is taken and ``replace`` is False, or ``entry`` is not an :class:`ApproximationEntry`.
    """
    return register_entry(APPROXIMATIONS, name, entry, "an EFE approximation", replace=replace)


def approximation_factory(name: str) -> Callable:
    """The factory of the approximation ``name``, its module imported now."""
    _check_name(name)
    return load(APPROXIMATIONS[name].factory)


def approximation_options(name: str) -> tuple[str, ...]:
    """The options the approximation ``name`` takes (``n_samples`` for ``mc``, ``kappa`` for ``unscented``)."""
    _check_name(name)
    return tuple(APPROXIMATIONS[name].options)


def factory_options(name: str) -> tuple[str, ...]:
    """The keyword parameters of the factory of ``name``, read from its signature (what ``options`` must declare)."""
    return tuple(inspect.signature(approximation_factory(name)).parameters)


def sample_count(name: str, n_samples: int) -> dict:
    """``{"n_samples": n_samples}`` when the approximation ``name`` draws samples (``mc``), else ``{}``.

    For a caller with one sample count for whichever approximation it is given
    (the ``aif`` policy, the EFE analysis); :func:`get_integrals` itself refuses
    an option the named approximation does not take.
    """
    return {"n_samples": n_samples} if "n_samples" in approximation_options(name) else {}


def get_integrals(name: str, **options):
    """Build the approximation called ``name``: an :class:`~inference.outcome_integrals.base.OutcomeIntegrals`.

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
    key = (approximation_factory(name), tuple(sorted(options.items())))
    try:
        hash(key)
    except TypeError:  # an option that cannot be hashed: built anew
        return key[0](**options)
    return _built(*key)


@functools.lru_cache(maxsize=64)
def _built(factory, options: tuple):
    """One object per (factory, options): a policy holding it is then equal, as a pytree, to another made the same
    way, so both share one compiled loop (:mod:`evaluation.compiled_programs`). The integrals are pure functions."""
    return factory(**dict(options))


def _check_name(name: str) -> None:
    if name not in APPROXIMATIONS:
        raise ValueError(f"unknown EFE approximation {name!r}; choose one of {', '.join(APPROXIMATIONS)}")


#: Public name -> the module that defines it (imported on first use: :mod:`models._lazy`). The factories
#: themselves are reached through their modules (``inference.outcome_integrals.laplace.laplace``), whose names
#: they share, or through :func:`approximation_factory`.
_EXPORTS = {
    "OutcomeIntegrals": "inference.outcome_integrals.base",
    "OutcomeMoments": "inference.outcome_integrals.base",
    "entropy": "inference.outcome_integrals.base",
    "laplace_moments": "inference.outcome_integrals.laplace",
    "dirichlet_alpha": "inference.outcome_integrals.laplace_bridge",
    "moments_from_draws": "inference.outcome_integrals.monte_carlo",
}

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)

__all__ = [
    "APPROXIMATIONS",
    "ApproximationEntry",
    "approximation_factory",
    "approximation_options",
    "factory_options",
    "get_integrals",
    "register_approximation",
    "sample_count",
    *_EXPORTS,
]
