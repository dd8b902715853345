"""Scenarios as TOML files: the paper's values, user files by path or folder, clear errors."""

import pytest

from evaluation.scenarios import SCENARIOS, get_scenario, load_scenario

STATIONARY = """
name = "mine"
n_steps = 12
n_runs = 3
[preference]
targets = ["kaolinite", "mica"]
period = 4
p_target = 0.6
[policies.aif]
gamma = 10.0
[policies.oracle]
"""


def test_packaged_scenarios_are_the_papers():
    s, d = SCENARIOS["stationary"], SCENARIOS["dynamic"]
    assert (s.n_steps, s.n_runs, s.targets, s.p_target) == (100, 100, ("pyrophyllite",), 0.8)
    assert (d.n_steps, d.period, d.targets) == (150, 20, ("pyrophyllite", "kaolinite", "mica", "smectite"))
    for spec in (s, d):
        assert (spec.backend, spec.mode, spec.prior_mean, spec.prior_var) == ("laplace", "label", 0.5, 5.0)
        policies = spec.make_policies()
        paper = ["aif", "ts", "ids", "bayes-ucb", "ucb", "egreedy", "softmax"]
        running = ["ucb (running)", "egreedy (running)", "softmax (running)"] if spec is d else []
        assert list(policies) == [*paper, *running, "oracle"]
        assert (policies["aif"].gamma, policies["ucb"].c, policies["egreedy"].epsilon, policies["softmax"].tau) == (30.0, 0.8, 0.3, 0.1)
        assert all(policies[n].statistics == "target" for n in ("ucb", "egreedy", "softmax"))
        assert (policies["bayes-ucb"].c, policies["ids"].n_samples) == (0.0, 512)
    for name in ("ucb", "egreedy", "softmax"):  # the running variants: the same hyperparameters, running statistics
        variant = d.make_policies()[f"{name} (running)"]
        assert type(variant) is type(d.make_policies()[name]) and variant.statistics == "running"
        assert variant == d.make_policies()[name].__class__(**{**vars(d.make_policies()[name]), "statistics": "running"})


def test_default_instance_targets_are_the_packaged_scenarios_targets():
    from bandits.scene.default import DEFAULT_TARGETS
    from evaluation.scenarios import packaged_targets

    assert DEFAULT_TARGETS == packaged_targets()


def test_a_user_scenario_by_path_and_by_folder(tmp_path, monkeypatch):
    path = tmp_path / "mine.toml"
    path.write_text(STATIONARY)
    spec = get_scenario(str(path))
    assert spec.name == "mine" and spec.period == 4 and list(spec.policies) == ["aif", "oracle"]
    assert spec.make_policies()["aif"].gamma == 10.0
    monkeypatch.setenv("AIF_CMAB_SCENARIOS", str(tmp_path))
    assert get_scenario("mine").targets == ("kaolinite", "mica")


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: "horizon = 3\n" + t, "unknown key\\(s\\) horizon"),
        (lambda t: t.replace("p_target = 0.6", "p_target = 1.5"), "p_target must lie in"),
        (lambda t: t.replace("[policies.oracle]", "[policies.greedy]"), "unknown policy 'greedy'"),
        (lambda t: t.replace("gamma = 10.0", "beta = 10.0"), "policy aif: .*beta"),
        (lambda t: t.replace("n_steps = 12", ""), "missing key n_steps"),
        (lambda t: t.replace('targets = ["kaolinite", "mica"]', "targets = []"), "preference.targets"),
        (lambda t: t + "\n[broken\n", "mine.toml: "),
        (lambda t: 'model = "gaussian_process"\n' + t, "mine.toml: unknown model 'gaussian_process'"),
        (lambda t: 'model = "dirichlet_arm"\n' + t + "[model_options]\nalpha = 2.0\n", "no hyperparameter alpha"),
        (lambda t: 'backend = "hmc"\n' + t, "unknown back-end 'hmc'"),
        # the prior as a model option reached a batch back-end's program but not the online Laplace's prior
        (lambda t: t + "[model_options]\nprior_var = 2.0\n", "mine.toml: prior_var is the prior's own argument"),
        (
            lambda t: t.replace("[policies.oracle]", '[policies."ucb (x)"]\npolicy = "ucb"\nstatistics = "mean"'),
            "policy ucb: statistics must be one of 'target', 'running'",
        ),
        (lambda t: t.replace("[policies.oracle]", '[policies."mine"]\npolicy = "bogus"'), "unknown policy 'bogus'"),
    ],
)
def test_bad_scenario_files_are_refused(tmp_path, edit, message):
    path = tmp_path / "mine.toml"
    path.write_text(edit(STATIONARY))
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_unknown_scenario_lists_the_known_ones():
    with pytest.raises(ValueError, match="unknown scenario 'chaotic'; choose one of .*stationary"):
        get_scenario("chaotic")
    with pytest.raises(ValueError, match="no such scenario file"):
        get_scenario("missing.toml")


@pytest.mark.slow
def test_a_scenario_sets_the_model_and_the_backend_options(tmp_path):
    """``model``, ``[model_options]`` and ``[backend_options]`` reach the experiment's config."""
    import json

    from bandits.instance import synthetic_instance
    from evaluation.experiment import run_scenario

    tables = "[model_options]\nconcentration = 2.0\n[backend_options]\nnum_steps = 5\n"
    path = tmp_path / "mine.toml"
    body = STATIONARY.replace("[policies.oracle]\n", "").replace('"kaolinite", "mica"', '"label1"')
    path.write_text('model = "dirichlet_arm"\nbackend = "vi"\n' + body + tables)
    spec = load_scenario(path)
    assert (spec.model, spec.model_options, spec.backend_options) == ("dirichlet_arm", {"concentration": 2.0}, {"num_steps": 5})
    ds = run_scenario(
        spec, n_runs=1, n_steps=2, instance=synthetic_instance(0, n_arms=2, n_features=1, n_outcomes=3, n_pixels=20), progress=False
    )
    config = json.loads(ds.attrs["config"])
    assert (config["model"], config["model_options"], config["backend_options"]) == (
        "dirichlet_arm",
        {"concentration": 2.0},
        {"num_steps": 5},
    )


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: p.mkdir(), "scenario file .*mine.toml is a folder, not a TOML file"),
        (lambda p: p.write_bytes(b"\x89HDF\r\n\x1a\n\x00\xff"), "scenario file .*mine.toml is not a text file"),
    ],
    ids=["folder", "binary"],
)
def test_a_scenario_path_that_is_no_text_file_is_refused_by_name(tmp_path, make, message):
    """A folder was '[Errno 21] Is a directory', a netCDF file given as a trials grid 'utf-8 codec can't decode byte 0x89'."""
    path = tmp_path / "mine.toml"
    make(path)
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_policies_as_a_list_of_names_mean_the_comma_separated_string():
    """A list was "'list' object has no attribute 'items'"; anything else that is not names or a dict is refused by name."""
    from bandits.instance import synthetic_instance
    from evaluation.experiment import resolve_experiment

    instance = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=4, n_pixels=20, present=(1, 2))
    as_list = resolve_experiment("stationary", policies=["aif", "ts"], instance=instance, n_runs=2)
    as_text = resolve_experiment("stationary", policies="aif,ts", instance=instance, n_runs=2)
    assert list(as_list.policies) == list(as_text.policies) == ["aif", "ts"]
    assert as_list.policies == as_text.policies
    with pytest.raises(ValueError, match="policies must be names .* or a dict name -> policy, got 3"):
        resolve_experiment("stationary", policies=3, instance=instance)
