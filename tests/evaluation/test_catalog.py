"""The CLI's JAX-free tables say what the registries hold, and refuse a wrong name with the registry's own message."""

import pytest

from bandits.environment import MODES
from bandits.policies import parse_policies
from bandits.scene.default import INSTANCE_NAMES
from evaluation.cli import catalog, main
from evaluation.cli.catalog import BUILTIN_MODELS, ModelInfo, check_model_name, model_catalog
from evaluation.scenarios import get_scenario, packaged_scenario_names, scenario_policy_labels
from inference.outcome_integrals import APPROXIMATIONS, get_integrals
from models import MODELS, SOFTMAX_ARM, get_model, register_model
from models.registry import _UNCHECKED


def test_the_catalogue_equals_the_registered_models():
    """Every field the CLI prints is the ArmModel's own, and no built-in is missing or extra.

    A built-in is a model whose program lives in the ``models`` package: one left out of the catalogue would be
    refused by ``aif-cmab run --model`` before the registry loads, so the two sets must be equal (models registered
    by tests live elsewhere and are not counted).
    """
    assert set(BUILTIN_MODELS) <= set(MODELS)
    builtins = {name for name, model in MODELS.items() if model.program.__module__.split(".")[0] == "models"}
    assert builtins == set(BUILTIN_MODELS), builtins ^ set(BUILTIN_MODELS)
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


def test_the_name_tables_are_the_registries():
    assert catalog.MODES == tuple(MODES)
    assert catalog.INSTANCE_NAMES == tuple(INSTANCE_NAMES)


def _message(fn, *args, **kwargs) -> str:
    with pytest.raises(ValueError) as err:
        fn(*args, **kwargs)
    return str(err.value)


@pytest.mark.parametrize(
    "cheap, registry",
    [
        (lambda: check_model_name("softmax"), lambda: get_model("softmax")),
        (lambda: catalog.check_approximation_name("MC"), lambda: get_integrals("MC")),
        (
            lambda: catalog.check_policy_names("aif, thompson", extra=("egreedy (running)",)),
            lambda: parse_policies("aif, thompson", extra=("egreedy (running)",)),
        ),
    ],
)
def test_a_wrong_name_gets_the_registry_message(cheap, registry):
    """The early check and the registry's own check say the same thing."""
    assert _message(cheap) == _message(registry)


def test_valid_names_pass_and_a_missing_instance_file_is_named(tmp_path):
    for name in APPROXIMATIONS:
        catalog.check_approximation_name(name)
    for mode in MODES:
        catalog.check_mode(mode)
    catalog.check_policy_names("aif,ts, egreedy (running)", extra=("egreedy (running)",))
    (tmp_path / "mine.nc").write_bytes(b"")
    for spec in (*INSTANCE_NAMES, str(tmp_path / "mine.nc")):
        catalog.check_instance_spec(spec)
    missing = tmp_path / "nowhere.nc"
    assert _message(catalog.check_instance_spec, str(missing)) == f"no such instance file: {missing} (or give one of cuprite, gaussian)"
    assert _message(catalog.check_mode, "labels") == "unknown mode 'labels'; choose one of label, model"


def test_the_policy_labels_read_from_the_toml_are_the_loaded_scenarios():
    """``scenario_policy_labels`` reads the TOML alone; the loaded scenario has the same labels, in order."""
    for name in packaged_scenario_names():
        assert scenario_policy_labels(name) == tuple(get_scenario(name).policies), name
    assert "egreedy (running)" in scenario_policy_labels("dynamic")
