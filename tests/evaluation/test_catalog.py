"""The CLI's JAX-free tables say what the registries hold, and refuse a wrong name with the registry's own message."""

import json
import subprocess
import sys

import pytest
import xarray as xr

from bandits.outcome_modes import MODES
from bandits.policies import parse_policies
from bandits.scene.default import INSTANCE_NAMES
from evaluation.cli import catalog, main
from evaluation.cli.catalog import check_model_name
from evaluation.scenarios import get_scenario, packaged_scenario_names, scenario_policy_labels
from inference.outcome_integrals import APPROXIMATIONS, get_integrals
from models import MODELS, SOFTMAX_ARM, ModelEntry, get_model, register_model, register_model_entry, unregister_model
from models.registry import model_entry


@pytest.mark.parametrize("name", list(MODELS))
def test_every_model_entry_is_its_arm_models_own(name):
    """What the CLI prints and checks without JAX (the entry) is the ArmModel's own: name, fields and flags."""
    model = get_model(name)
    assert model.name == name
    assert MODELS[name]._replace(factory=None) == model_entry(model)._replace(factory=None)


def test_naming_listing_and_checking_models_modes_and_instances_imports_no_jax():
    code = (
        "import sys; from evaluation.cli import catalog; import models; from models import MODELS;"
        "catalog.check_model_name('dirichlet_arm'); catalog.check_mode('model'); catalog.check_instance_spec('gaussian');"
        "from evaluation.cli.common import model_help, model_option_help, mode_help, backend_option_help;"
        "model_help(); model_option_help(); mode_help(); backend_option_help(); print(len(MODELS), 'jax' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == [str(len(MODELS)), "False"]


@pytest.fixture
def outside_model():
    """The one registry line a model from outside the package needs, its module named, not imported."""
    entry = ModelEntry(
        "the softmax arm under a Student-t prior (a test's model from outside the package)",
        "helpers.outside_arm:STUDENT_T_ARM",
        ("theta",),
        {"df": 4.0, "scale": 2.0},
        softmax_layout=True,
    )
    yield register_model_entry("student_t_arm", entry)
    unregister_model("student_t_arm")


def test_a_model_registered_from_outside_is_listed_checked_and_runs(outside_model, capsys, tmp_path):
    check_model_name("student_t_arm")
    assert main(["models"]) == 0
    assert "student_t_arm: the softmax arm under a Student-t prior" in capsys.readouterr().out
    sub = next(a for a in catalog_parser()._actions if a.__class__.__name__ == "_SubParsersAction")
    assert "student_t_arm: the softmax arm under a Student-t prior" in " ".join(sub.choices["run"].format_help().split())
    model = get_model("student_t_arm")  # imported and checked against the contract now
    assert MODELS["student_t_arm"]._replace(factory=None) == model_entry(model)._replace(factory=None)
    out = tmp_path / "t.nc"
    argv = ["run", "--runs", "2", "--steps", "5", "--policies", "ts", "--model", "student_t_arm", "--backend", "laplace-batch"]
    argv += ["--model-option", "df=3", "--instance", "gaussian", "--out", str(out), "--quiet"]
    assert main(argv) == 0
    with xr.open_dataset(out) as ds:
        config = json.loads(ds.attrs["config"])
        assert (config["model"], config["model_options"]) == ("student_t_arm", {"df": 3}) and ds["choice"].shape[-1] == 5


def catalog_parser():
    from evaluation.cli.main import build_parser

    return build_parser()


def test_a_model_registered_in_this_process_is_listed_and_accepted(capsys):
    """A model registered by the caller as an ArmModel is a valid --model, and is gone once unregistered."""
    mine = SOFTMAX_ARM._replace(name="my_softmax", description="a copy of the softmax arm")
    register_model(mine, check=False)
    try:
        check_model_name("my_softmax")
        assert main(["models"]) == 0
        assert "my_softmax: a copy of the softmax arm" in capsys.readouterr().out
        assert get_model("my_softmax") is mine
    finally:
        unregister_model("my_softmax")
    with pytest.raises(ValueError, match="unknown model 'my_softmax'; registered: softmax_arm, logistic_arm"):
        check_model_name("my_softmax")
    with pytest.raises(ValueError, match="registered already"):
        register_model(SOFTMAX_ARM._replace(description="another"), check=False)
    with pytest.raises(ValueError, match="ModelEntry"):
        register_model_entry("plain", SOFTMAX_ARM)


def test_the_listing_prints_each_model_with_its_hyperparameters(capsys):
    assert main(["models"]) == 0
    out = capsys.readouterr().out
    assert "softmax_arm: the paper's softmax arm" in out
    assert "latent mean, tau, eta; hyperparameters prior_mean=0.5, prior_var=5.0, pool_scale=1.0; pooled, softmax layout" in out
    assert out.count("\n    latent ") == len(MODELS)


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
    assert _message(catalog.check_mode, "labels") == "unknown outcome mode 'labels'; choose one of label, model"


def test_the_policy_labels_read_from_the_toml_are_the_loaded_scenarios():
    """``scenario_policy_labels`` reads the TOML alone; the loaded scenario has the same labels, in order."""
    for name in packaged_scenario_names():
        assert scenario_policy_labels(name) == tuple(get_scenario(name).policies), name
    assert "egreedy (running)" in scenario_policy_labels("dynamic")
