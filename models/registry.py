"""The registry of arm models, by name; every model is checked against the contract before it is used.

:func:`register_model` checks a model at once. The built-in models are
registered with ``check=False`` and checked on their first :func:`get_model`
in a process (tracing takes a few seconds of JAX warm-up, which ``import
models`` should not pay).
"""

from models.contract import ArmModel, check_model

MODELS: dict[str, ArmModel] = {}
_UNCHECKED: set[str] = set()


def register_model(model: ArmModel, *, replace: bool = False, check: bool = True) -> ArmModel:
    """Check ``model`` against the contract (:func:`models.contract.check_model`) and register it under its name.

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
        If the name is taken and ``replace`` is False.
    """
    if check:
        check_model(model)
    if model.name in MODELS and not replace and MODELS[model.name] is not model:
        raise ValueError(f"a model called {model.name!r} is registered already (pass replace=True)")
    MODELS[model.name] = model
    (_UNCHECKED.add if not check else _UNCHECKED.discard)(model.name)
    return model


def available_models() -> tuple[str, ...]:
    """Names accepted by :func:`get_model`."""
    return tuple(MODELS)


def get_model(model: str | ArmModel | None) -> ArmModel:
    """The model called ``model`` (an :class:`ArmModel` is checked and returned; ``None`` is the softmax arm).

    Raises
    ------
    ValueError
        For an unknown name (the message lists the registered ones).
    ModelContractError
        For an unregistered ArmModel that breaks the contract.
    """
    if model is None:
        model = "softmax_arm"
    if isinstance(model, ArmModel):
        if MODELS.get(model.name) is not model:
            check_model(model)
            return model
        model = model.name
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}; registered: {', '.join(MODELS)}")
    if model in _UNCHECKED:
        check_model(MODELS[model])
        _UNCHECKED.discard(model)
    return MODELS[model]
