"""The CLI's JAX-free table of the built-in models says what the models themselves declare."""

import pytest

from evaluation.cli import main
from evaluation.cli.model_catalog import BUILTIN_MODELS, ModelInfo, check_model_name, model_catalog
from models import MODELS, SOFTMAX_ARM, register_model
from models.registry import _UNCHECKED


def test_the_catalogue_equals_the_registered_models():
    """Every field the CLI prints is the ArmModel's own, and no built-in is missing or extra."""
    assert set(BUILTIN_MODELS) <= set(MODELS)
    builtin = {name: MODELS[name] for name in BUILTIN_MODELS}
    assert tuple(BUILTIN_MODELS) == tuple(builtin)  # the listing's order is the registry's
    for name, info in BUILTIN_MODELS.items():
        model = MODELS[name]
        assert info == ModelInfo(*(getattr(model, f) for f in ModelInfo._fields)), name


def test_a_model_registered_in_this_process_is_listed_and_accepted(capsys):
    """Once the registry is loaded it is the catalogue: a model registered by the caller is a valid --model."""
    mine = SOFTMAX_ARM._replace(name="my_softmax", description="a copy of the softmax arm")
    register_model(mine, check=False)
    try:
        assert "my_softmax" in model_catalog()
        check_model_name("my_softmax")
        assert main(["models"]) == 0
        assert "my_softmax: a copy of the softmax arm" in capsys.readouterr().out
    finally:
        MODELS.pop("my_softmax")
        _UNCHECKED.discard("my_softmax")
    with pytest.raises(ValueError, match="unknown model 'my_softmax'; registered: softmax_arm, logistic_arm"):
        check_model_name("my_softmax")


def test_the_listing_prints_each_model_with_its_hyperparameters(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "softmax_arm: the paper's softmax arm" in out
    assert "latent mean, tau, eta; hyperparameters prior_mean=0.5, prior_var=5.0, pool_scale=1.0; pooled, softmax layout" in out
    assert out.count("\n    latent ") == len(MODELS)
