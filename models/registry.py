"""The registry of arm models, by name, as data: one :class:`ModelEntry` per model, its program imported on first use.

Naming, listing and checking models imports no JAX or NumPyro (the CLI's
``aif-cmab models`` and its ``--model`` check read :data:`MODELS` directly).
:func:`get_model` imports the model's module, checks the :class:`~models.contract.ArmModel`
against the contract the first time in a process (tracing takes a few seconds of
JAX warm-up, which naming a model should not pay) and returns it.

A built-in model is its module and one line here; a model from outside the
package is one call of :func:`register_model` (an ``ArmModel`` object, checked
at once) or of :func:`register_model_entry` (an entry naming ``"module:attribute"``).
"""

from typing import NamedTuple

from models._lazy import load, register_entry


class ModelEntry(NamedTuple):
    """A registered arm model.

    Attributes
    ----------
    description : str
        One line for ``aif-cmab models`` and the help texts.
    factory : str or ArmModel
        ``"module:ATTRIBUTE"`` naming the :class:`~models.contract.ArmModel` (imported by
        :func:`get_model`), or the object itself.
    latent : tuple of str
        The program's latent sample sites.
    hyperparameters : dict
        Names and defaults of the program's keyword hyperparameters.
    binary, pooled, softmax_layout : bool
        The ArmModel's own flags (:mod:`models.contract`), here so that listing and
        checking models imports nothing; the conformance suite holds them equal to the model's.
    """

    description: str
    factory: object
    latent: tuple
    hyperparameters: dict
    binary: bool = False
    pooled: bool = False
    softmax_layout: bool = False


#: Name -> model (``aif-cmab run --model NAME``); the first is the default.
MODELS: dict[str, ModelEntry] = {
    "softmax_arm": ModelEntry(
        "the paper's softmax arm over F labels, Gaussian prior on Theta (C + 1, F)",
        "models.softmax_arm:SOFTMAX_ARM",
        ("theta",),
        {"prior_mean": 0.5, "prior_var": 5.0},
        softmax_layout=True,
    ),
    "logistic_arm": ModelEntry(
        "binary hit/miss of the target label, sigmoid(x~ . w) (Wakayama and Ahmed, ICRA 2023)",
        "models.logistic_arm:LOGISTIC_ARM",
        ("w",),
        {"prior_mean": 0.5, "prior_var": 5.0},
        binary=True,
    ),
    "dirichlet_arm": ModelEntry(
        "non-contextual categorical arm with a Dirichlet prior (closed-form posterior and EFE)",
        "models.dirichlet_arm:DIRICHLET_ARM",
        ("probs",),
        {"concentration": 1.0},
    ),
    "hierarchical_softmax": ModelEntry(
        "softmax arms around a shared population mean (partial pooling across sites)",
        "models.hierarchical_softmax:HIERARCHICAL_SOFTMAX",
        ("mean", "tau", "eta"),
        {"prior_mean": 0.5, "prior_var": 5.0, "pool_scale": 1.0},
        pooled=True,
        softmax_layout=True,
    ),
}

#: Name -> the ArmModel that :func:`get_model` loaded and checked in this process.
_CHECKED: dict = {}


def model_entry(model) -> ModelEntry:
    """The entry that describes the ArmModel ``model`` (its own fields, the object as the factory)."""
    return ModelEntry(
        model.description,
        model,
        tuple(model.latent),
        dict(model.hyperparameters),
        bool(model.binary),
        bool(model.pooled),
        bool(model.softmax_layout),
    )


def register_model_entry(name: str, entry: ModelEntry, *, replace: bool = False) -> ModelEntry:
    """Add ``entry`` to :data:`MODELS` under ``name``; its ArmModel is imported and checked on the first :func:`get_model`.

    Raises
    ------
    ValueError
        If ``entry`` is not a :class:`ModelEntry`, or ``name`` is taken and ``replace`` is False.
    """
    entry = register_entry(MODELS, name, entry, "a model", replace=replace)
    _CHECKED.pop(name, None)
    return entry


def register_model(model, *, replace: bool = False, check: bool = True):
    """Check the ArmModel ``model`` against the contract (:func:`models.contract.check_model`) and register it under its name.

    Parameters
    ----------
    model : ArmModel
    replace : bool
        Allow a new model under a registered name.
    check : bool
        Check now (default) or on the first :func:`get_model`.

    Raises
    ------
    ModelContractError
        If the program breaks the contract.
    ValueError
        If the name is taken by another model and ``replace`` is False.
    """
    from models.contract import check_model

    if check:
        check_model(model)
    held = MODELS.get(model.name)
    if held is not None and not replace and load(held.factory) is not model:
        raise ValueError(f"a model called {model.name!r} is registered already (pass replace=True)")
    MODELS[model.name] = model_entry(model)
    _CHECKED.pop(model.name, None)
    if check:
        _CHECKED[model.name] = model
    return model


def unregister_model(name: str) -> None:
    """Remove the model ``name`` (a no-op for a name not registered)."""
    MODELS.pop(name, None)
    _CHECKED.pop(name, None)


def available_models() -> tuple[str, ...]:
    """Names accepted by :func:`get_model`."""
    return tuple(MODELS)


#: The hyperparameters a program with the paper's Gaussian prior takes from the prior's own arguments
#: (``prior_mean=``, ``prior_var=``: a scenario's ``[prior]`` table), never from the model options.
PRIOR_ARGUMENTS = ("prior_mean", "prior_var")


def check_model_options(model_options) -> None:
    """Refuse ``prior_mean`` or ``prior_var`` among the model options.

    They are the prior's own arguments. As a model option a batch back-end's program took the value while the
    online Laplace back-end kept the prior argument's, so that two back-ends of one analysis compared different
    priors without a word.
    """
    given = sorted(set(model_options or {}) & set(PRIOR_ARGUMENTS))
    if given:
        raise ValueError(
            f"{', '.join(given)} is the prior's own argument, not a model option: give it as {given[0]}= "
            "(arm_beliefs, the Agent) or in a scenario file's [prior] table (aif-cmab run or analyze-efe --scenario FILE)"
        )


def check_model_name(name: str | None) -> None:
    """Raise ``ValueError`` naming the registered models when ``name`` is not one (``None``, the default model, passes)."""
    if name is not None and name not in MODELS:
        raise ValueError(f"unknown model {name!r}; registered: {', '.join(MODELS)}")


def get_model(model=None):
    """The ArmModel called ``model`` (an :class:`ArmModel` is checked and returned; ``None`` is the first registered).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the registered ones).
    ModelContractError
        For an unregistered ArmModel, or a registered one on its first use, that breaks the contract.
    """
    from models.contract import ArmModel, check_model

    if model is None:
        model = next(iter(MODELS))
    if isinstance(model, ArmModel):
        held = MODELS.get(model.name)
        if held is None or load(held.factory) is not model:
            check_model(model)
            return model
        model = model.name
    check_model_name(model)
    if model not in _CHECKED:
        loaded = load(MODELS[model].factory)
        if not isinstance(loaded, ArmModel):
            raise ValueError(f"model {model!r}: {MODELS[model].factory!r} is a {type(loaded).__name__}, not an ArmModel")
        check_model(loaded)
        _CHECKED[model] = loaded
    return _CHECKED[model]
