"""What each policy of a results file is, as coordinates (evaluation.results.policy_coordinates), and readers that use them."""

import numpy as np

from bandits import make_policy, synthetic_instance
from bandits.policies import POLICIES
from evaluation.paper_claims import RUNNING_KNOWS, knowledge
from evaluation.plots import policy_style
from evaluation.results import policy_facts, to_dataset
from evaluation.runner import ExperimentConfig, run_experiment
from evaluation.scenarios import get_scenario


def _results(policies):
    instance = synthetic_instance(3, n_arms=3, n_features=2, n_pixels=30)
    prefs, targets = get_scenario("stationary").schedule(instance, 4)
    config = ExperimentConfig(n_runs=2, n_steps=4, seed=1)
    draws, results = run_experiment(instance, policies, prefs, targets, config, progress=False)
    return to_dataset(instance, draws, results, prefs, targets, config, policies=policies)


def test_labels_that_do_not_say_what_a_policy_is_are_read_from_its_coordinates():
    policies = {
        "greedy-old": make_policy("egreedy", statistics="running"),
        "aif (mine)": make_policy("aif", method="mc", n_samples=16),
        "plain": make_policy("ucb"),
        "ts": make_policy("ts"),
    }
    ds = _results(policies)
    assert ds["policy_kind"].values.tolist() == ["egreedy", "aif", "ucb", "ts"]
    assert ds["policy_statistics"].values.tolist() == ["running", "", "target", ""]
    assert ds["policy_backend"].values.tolist() == ["", "laplace", "", "laplace"]
    assert ds["policy_approximation"].values.tolist() == ["", "mc", "", ""]
    assert knowledge("greedy-old", ds) == RUNNING_KNOWS
    assert knowledge("aif (mine)", ds) == POLICIES["aif"].knows + " (back-end `laplace`, EFE `mc`)"
    assert knowledge("plain", ds) == POLICIES["ucb"].knows
    assert policy_style("greedy-old", ds)["ls"] == "--" and policy_style("plain", ds)["ls"] == "-"
    assert policy_style("aif (mine)", ds)["color"] == policy_style("aif")["color"] is not None


def test_a_file_written_before_the_coordinates_is_read_from_its_labels_and_config():
    policies = {"egreedy (running)": make_policy("egreedy", statistics="running"), "aif": make_policy("aif")}
    ds = _results(policies)
    old = ds.drop_vars([v for v in ds.coords if str(v).startswith("policy_")])
    for name in policies:
        new_facts, old_facts = policy_facts(ds, name), policy_facts(old, name)
        assert {k: old_facts[k] for k in ("kind", "statistics", "backend")} == {k: new_facts[k] for k in ("kind", "statistics", "backend")}
    assert policy_facts(old, "aif")["approximation"] == ""  # not recorded then
    assert policy_facts(ds, "aif")["approximation"] == "laplace"
    assert np.array_equal(ds["choice"].values, old["choice"].values)
