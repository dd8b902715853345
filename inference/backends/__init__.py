"""Back-ends by name: the registry :data:`BACKENDS` and :func:`get_backend` (the contract is :mod:`inference.backends.base`).

Adding a back-end is one module with its factory and one line in
:data:`BACKENDS`. An entry names its factory as ``"module:function"``; the
module is imported when the back-end is built, so naming and checking
back-ends (``--help``, the CLI's early checks) imports no implementation.
"""

import inspect
from collections.abc import Callable
from typing import Any, NamedTuple

from inference.backends.base import Backend
from models._lazy import load


class BackendEntry(NamedTuple):
    """A registered back-end.

    Attributes
    ----------
    description : str
    factory : str or callable
        ``"module:function"`` (imported when needed) or the factory itself.
    history : bool
        The back-end conditions on a history buffer: :func:`backend_spec` then
        builds the :class:`~inference.model_density.FlatModel` it works on and
        requires a capacity. Otherwise it is an online update of the exact
        Gaussian belief. Either way the factory is ``factory(spec, **options)``
        with a :class:`BackendSpec`, and checks the model's flags itself.
    sequential : bool
        The belief is built observation by observation and depends on all of
        them through the state (the online Laplace, SMC's particles), so a
        belief from a stored history replays the updates in order
        (:func:`evaluation.efe_analysis.fit_beliefs`). Otherwise one update
        conditions on the whole history buffer.
    smoke_options : dict
        The smallest options that still run every part of the algorithm (a
        few warmup steps, draws, particles): what the registry-driven
        conformance suite (``tests/inference/test_backend_conformance.py``)
        builds it with, so a new entry is tested without editing a test.
    options : tuple of str
        The factory's keyword options, for the CLI's help (naming them
        imports no JAX); the conformance suite holds them equal to the
        factory's signature.
    color : str, optional
        Its colour in the EFE analysis' figures (a Matplotlib colour); ``None`` takes the next of the cycle.
    """

    description: str
    factory: str | Callable
    history: bool
    sequential: bool = False
    smoke_options: dict = {}
    options: tuple = ()
    color: str | None = None


#: Name -> back-end.
BACKENDS: dict[str, BackendEntry] = {
    "laplace": BackendEntry(
        "online logit-space Laplace (the paper's; models with the paper's Gaussian prior)",
        "inference.backends.online_laplace:online_laplace",
        history=False,
        sequential=True,
        color="tab:orange",
    ),
    "laplace-batch": BackendEntry(
        "MAP and Hessian over the arm's whole history, from the NumPyro program",
        "inference.backends.batch_laplace:batch_laplace",
        history=True,
        options=("tol", "max_iter"),
        color="tab:red",
    ),
    "nuts": BackendEntry(
        "NumPyro NUTS over the arm's whole history, warm-started",
        "inference.backends.nuts:nuts",
        history=True,
        smoke_options={"num_warmup": 20, "num_samples": 20, "max_tree_depth": 3},
        options=("num_warmup", "num_samples", "max_tree_depth", "initial_step_size", "contrast", "dense_metric"),
        color="tab:blue",
    ),
    "vi": BackendEntry(
        "NumPyro SVI with an autoguide (multivariate, normal or lowrank), warm-started",
        "inference.backends.svi:svi",
        history=True,
        smoke_options={"num_steps": 20},
        options=("guide", "num_steps", "num_particles", "learning_rate", "rank", "contrast", "start", "scale_learning_rate"),
        color="tab:green",
    ),
    "smc": BackendEntry(
        "sequential Monte Carlo: particles reweighted per observation, resampled when their ESS falls, moved by HMC at every update",
        "inference.backends.smc:smc",
        history=True,
        sequential=True,
        smoke_options={"num_particles": 32},
        options=(
            "num_particles",
            "ess_threshold",
            "num_moves",
            "num_leapfrog",
            "initial_step_size",
            "target_accept_prob",
            "step_jitter",
            "contrast",
            "metric",
        ),
        color="tab:purple",
    ),
}


def batch_backends() -> tuple[str, ...]:
    """The registered back-ends that condition on a history buffer (need ``capacity``)."""
    return tuple(name for name, entry in BACKENDS.items() if entry.history)


def keeps_history(name: str) -> bool:
    """Whether the back-end ``name`` conditions on a history buffer."""
    check_backend(name)
    return BACKENDS[name].history


def is_sequential(name: str) -> bool:
    """Whether the belief of back-end ``name`` is built by replaying every observation in order (see :class:`BackendEntry`)."""
    check_backend(name)
    return BACKENDS[name].sequential


def _factory(name: str) -> Callable:
    return load(BACKENDS[name].factory)


def factory_options(name: str) -> tuple[str, ...]:
    """The keyword options of back-end ``name``'s factory, read from its signature (what ``options`` must declare)."""
    import inspect

    check_backend(name)
    return tuple(p.name for p in inspect.signature(_factory(name)).parameters.values() if p.kind is p.KEYWORD_ONLY)


def available_backends() -> tuple[str, ...]:
    """Names accepted by :func:`get_backend`."""
    return tuple(BACKENDS)


def check_backend(name: str) -> None:
    """Raise ``ValueError`` for an unknown back-end name (the message lists the known ones)."""
    if name not in BACKENDS:
        raise ValueError(f"unknown back-end {name!r}; choose one of {', '.join(BACKENDS)}")


class BackendSpec(NamedTuple):
    """What a back-end's factory builds over: the resolved model, its hyperparameters and the sizes.

    Made by :func:`backend_spec`, the one place where a model name becomes an
    :class:`~models.contract.ArmModel`, the hyperparameters are merged and the
    :class:`~inference.model_density.FlatModel` is built.

    Attributes
    ----------
    model : ArmModel
    hyperparameters : dict
        The program's (``prior_mean``, ``prior_var`` where it has them, then the model options).
    n_features : int or None
        C.
    n_outcomes : int or None
        Outcomes the program sees (2 for a binary model).
    capacity : int or None
        Longest history of one arm (of all arms for a pooled model).
    flat : FlatModel or None
        The program as a density over one flat latent vector; built for the back-ends that keep a history.
    """

    model: Any
    hyperparameters: dict
    n_features: int | None
    n_outcomes: int | None
    capacity: int | None
    flat: Any


def backend_spec(
    name: str,
    *,
    model=None,
    n_features: int | None = None,
    n_outcomes: int | None = None,
    capacity: int | None = None,
    prior_mean: float = 0.5,
    prior_var: float = 5.0,
    n_arms: int | None = None,
    model_options: dict | None = None,
    dtype=None,
) -> BackendSpec:
    """Resolve what back-end ``name`` is built over (see :class:`BackendSpec`).

    Parameters
    ----------
    name : str
        One of :data:`BACKENDS`.
    model : ArmModel or str, optional
        A registered arm model (:mod:`models.registry`), the softmax arm by default.
    n_features, n_outcomes : int
        C and the number of outcomes the program sees; required by the back-ends that keep a history.
    capacity : int
        Most observations one arm can get (the runner passes the number of steps).
    prior_mean, prior_var : float
        The Gaussian prior's hyperparameters, passed to the program when it has them.
    n_arms : int, optional
        K, for a pooled model.
    model_options : dict, optional
        Further hyperparameters of the program (``concentration``, ``pool_scale``).
    dtype : optional
        Floating type of the flat model's arrays (the default float type otherwise).

    Raises
    ------
    ValueError
        For an unknown back-end or model, or a history back-end without its sizes.
    """
    check_backend(name)
    from models import get_model

    arm_model = get_model(model)
    hyper = model_hyperparameters(arm_model, prior_mean, prior_var, model_options)
    flat = None
    if BACKENDS[name].history:
        if n_features is None or n_outcomes is None or capacity is None:
            raise ValueError(f"back-end {name!r} needs n_features, n_outcomes and capacity (the longest history of one arm)")
        from inference.model_density import flat_model

        flat = flat_model(arm_model, n_features, n_outcomes, n_arms=n_arms if arm_model.pooled else None, dtype=dtype, **hyper)
    return BackendSpec(arm_model, hyper, n_features, n_outcomes, capacity, flat)


def build_backend(name: str, spec: BackendSpec, **options) -> Backend:
    """The back-end ``name`` over ``spec``: its factory, ``factory(spec, **options)``, which checks the model's flags itself.

    Raises
    ------
    ValueError
        For an unknown name, an option the back-end does not take, or a model the back-end cannot serve.
    """
    check_backend(name)
    factory = _factory(name)
    accepted = inspect.signature(factory).parameters
    unknown = sorted(set(options) - set(accepted) - {"spec"})
    if unknown and not any(p.kind is p.VAR_KEYWORD for p in accepted.values()):
        raise ValueError(f"bad option(s) {', '.join(unknown)} for back-end {name!r}; it takes {', '.join(list(accepted)[1:]) or 'none'}")
    return factory(spec, **options)


def get_backend(name: str, **kwargs) -> Backend:
    """Build the back-end called ``name`` over one arm (over all arms for a pooled model).

    ``build_backend(name, backend_spec(name, **sizes and model), **options)``: the
    keywords of :func:`backend_spec` go there, every other keyword is an option of
    the back-end: ``num_warmup, num_samples, max_tree_depth, initial_step_size``
    (nuts); ``guide, num_steps, num_particles, learning_rate, rank`` (vi);
    ``tol, max_iter`` (laplace-batch).

    Raises
    ------
    ValueError
        For an unknown name, a missing size, an option the back-end does not
        take, or an online back-end with a model without the ``gaussian_prior`` flag.
    """
    spec_keys = set(inspect.signature(backend_spec).parameters) - {"name"}
    spec = backend_spec(name, **{k: v for k, v in kwargs.items() if k in spec_keys})
    return build_backend(name, spec, **{k: v for k, v in kwargs.items() if k not in spec_keys})


def model_hyperparameters(model, prior_mean: float, prior_var: float, model_options: dict | None) -> dict:
    """The program's hyperparameters: ``prior_mean`` and ``prior_var`` where it has them, then ``model_options``."""
    hyper = {k: v for k, v in (("prior_mean", prior_mean), ("prior_var", prior_var)) if k in model.hyperparameters}
    return {**hyper, **dict(model_options or {})}


def fallback_backend(model, *, stacklevel: int = 3) -> str:
    """The back-end to use when none is named: :func:`default_backend`, with a warning when it is not the online one.

    The one place the fallback of a model without an online update is decided and announced
    (the ``Agent`` and ``run_scenario`` both come here).
    """
    import warnings

    from models import get_model

    backend = default_backend(model)
    if keeps_history(backend):
        warnings.warn(f"model {get_model(model).name!r} has no online update; using back-end {backend!r}", stacklevel=stacklevel)
    return backend


def default_backend(model) -> str:
    """``laplace`` for a model with the paper's Gaussian prior (the fast online path), ``laplace-batch`` for any other.

    ``model`` is an :class:`~models.contract.ArmModel`, a registered name, or None (the softmax arm).
    """
    from models import get_model

    return "laplace" if get_model(model).gaussian_prior else "laplace-batch"


__all__ = [
    "BACKENDS",
    "BackendEntry",
    "BackendSpec",
    "available_backends",
    "backend_spec",
    "batch_backends",
    "build_backend",
    "check_backend",
    "default_backend",
    "fallback_backend",
    "get_backend",
    "is_sequential",
    "keeps_history",
    "model_hyperparameters",
]
