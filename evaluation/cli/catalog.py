"""The names the CLI checks before any work, without importing JAX, NumPyro or xarray.

``aif-cmab models`` and a wrong ``--model``, ``--efe``, ``--mode``,
``--policies`` or ``--instance`` answer from these tables in a
fraction of a second. The registries that are data import no JAX, and the
checks read them: the policies (:data:`bandits.policies.POLICIES`), the EFE
approximations (:data:`inference.outcome_integrals.APPROXIMATIONS`) and the
back-ends. The others would load JAX and NumPyro first (one to several
seconds), so their names are repeated here (:data:`models.MODELS`,
:data:`bandits.environment.MODES`, the instance names of
:mod:`bandits.scene.default`), with the same error messages;
``tests/evaluation/test_catalog.py`` checks that they agree, so a registry
changed without its table here fails the suite.

A model registered in this process (:func:`models.register_model`, for a
programmatic ``main([...])`` call) is seen as well: once ``models.registry``
is loaded, the registry itself is the catalogue.
"""

import sys
from typing import NamedTuple

from bandits.policies import POLICIES
from inference.outcome_integrals import APPROXIMATIONS

#: The outcome modes of the environment (:data:`bandits.environment.MODES`).
MODES = ("label", "model")
#: The instances known by name (:data:`bandits.scene.default.INSTANCE_NAMES`).
INSTANCE_NAMES = ("cuprite", "gaussian")


class ModelInfo(NamedTuple):
    """What the CLI prints about a model: its latent sites, hyperparameters with defaults and kind flags."""

    description: str
    latent: tuple
    hyperparameters: dict
    binary: bool = False
    pooled: bool = False
    softmax_layout: bool = False


#: Name -> :class:`ModelInfo` of the models that ``import models`` registers.
BUILTIN_MODELS = {
    "softmax_arm": ModelInfo(
        "the paper's softmax arm over F labels, Gaussian prior on Theta (C + 1, F)",
        ("theta",),
        {"prior_mean": 0.5, "prior_var": 5.0},
        softmax_layout=True,
    ),
    "logistic_arm": ModelInfo(
        "binary hit/miss of the target label, sigmoid(x~ . w) (Wakayama and Ahmed, ICRA 2023)",
        ("w",),
        {"prior_mean": 0.5, "prior_var": 5.0},
        binary=True,
    ),
    "dirichlet_arm": ModelInfo(
        "non-contextual categorical arm with a Dirichlet prior (closed-form posterior and EFE)",
        ("probs",),
        {"concentration": 1.0},
    ),
    "hierarchical_softmax": ModelInfo(
        "softmax arms around a shared population mean (partial pooling across sites)",
        ("mean", "tau", "eta"),
        {"prior_mean": 0.5, "prior_var": 5.0, "pool_scale": 1.0},
        pooled=True,
        softmax_layout=True,
    ),
}


def model_catalog() -> dict:
    """Name -> model info (a :class:`ModelInfo` or a registered :class:`models.ArmModel`: the same fields)."""
    registry = sys.modules.get("models.registry")
    return dict(registry.MODELS) if registry is not None else dict(BUILTIN_MODELS)


def check_model_name(name: str | None) -> None:
    """Raise ``ValueError`` naming the models when ``name`` is not one (``None``: the default model, accepted).

    The same message as :func:`models.get_model` gives for an unknown name.
    """
    catalog = model_catalog()
    if name is not None and name not in catalog:
        raise ValueError(f"unknown model {name!r}; registered: {', '.join(catalog)}")


def check_approximation_name(name: str | None) -> None:
    """Raise ``ValueError`` for an unknown EFE approximation (``None`` accepted), as
    :func:`inference.outcome_integrals.get_integrals` does."""
    if name is not None and name not in APPROXIMATIONS:
        raise ValueError(f"unknown EFE approximation {name!r}; choose one of {', '.join(APPROXIMATIONS)}")


def check_mode(mode: str | None) -> None:
    """Raise ``ValueError`` for an unknown outcome mode (``None`` accepted)."""
    if mode is not None and mode not in MODES:
        raise ValueError(f"unknown mode {mode!r}; choose one of {', '.join(MODES)}")


def check_policy_names(spec: str, extra=()) -> None:
    """Raise ``ValueError`` for a name in the comma-separated ``spec`` that is neither a policy nor in ``extra``.

    The cheap half of :func:`bandits.policies.parse_policies` (which also refuses an empty or repeated list).
    """
    known = list(POLICIES) + [n for n in extra if n not in POLICIES]
    for name in (s.strip() for s in spec.split(",")):
        if name and name not in known:
            raise ValueError(f"unknown policy {name!r}; choose from {', '.join(known)}")


def check_instance_spec(spec: str) -> None:
    """Raise ``ValueError`` when ``spec`` is neither an instance name nor an existing file (:func:`bandits.scene.default.instance_path`)."""
    from pathlib import Path

    if str(spec) not in INSTANCE_NAMES and not Path(spec).exists():
        raise ValueError(f"no such instance file: {Path(spec)} (or give one of {', '.join(INSTANCE_NAMES)})")
