"""The built-in arm models' names and descriptions, for the CLI, without importing JAX or NumPyro.

``aif-cmab models`` and a wrong ``--model`` answer from this table in a
fraction of a second; ``import models`` would load JAX and NumPyro first
(about a second and a half). The table repeats what the models declare
(:data:`models.MODELS`); ``tests/evaluation/test_model_catalog.py`` checks
that the two agree, so a model changed in ``models/`` fails the suite until
its entry here follows.

A model registered in this process (:func:`models.register_model`, for a
programmatic ``main([...])`` call) is seen as well: once ``models.registry``
is loaded, the registry itself is the catalogue.
"""

import sys
from typing import NamedTuple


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
