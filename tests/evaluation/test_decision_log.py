"""The decision log: built from a run or a CSV, checked against its invariants, written and read back."""

import numpy as np
import pytest
import xarray as xr

from bandits.decision_log import log_file_name
from bandits.instance import synthetic_instance
from bandits.policies import ActiveInference, EpsilonGreedy, ThompsonSampling
from bandits.preferences import StationaryPreference
from evaluation.logs import logs_from_experiment, make_log, read_log, write_log
from evaluation.logs.csv_log import log_from_csv, log_to_csv
from evaluation.runner import ExperimentConfig, run_experiment


@pytest.fixture(scope="module")
def logs():
    instance = synthetic_instance(1, n_arms=4, n_features=2, n_outcomes=4, n_pixels=50)
    preferences, targets = StationaryPreference(2, 4).table(12)
    policies = {"aif": ActiveInference(gamma=10.0), "egreedy (running)": EpsilonGreedy(statistics="running"), "ts": ThompsonSampling()}
    draws, results = run_experiment(instance, policies, preferences, targets, ExperimentConfig(n_runs=3, n_steps=12), progress=False)
    return instance, draws, results, logs_from_experiment(instance, draws, results, preferences, targets)


def test_a_run_gives_one_log_per_policy_with_its_propensities(logs):
    instance, draws, results, out = logs
    log = out["aif"]
    assert log.sizes == {"run": 3, "step": 12, "arm": 4, "feature": 2, "outcome": 4}
    np.testing.assert_array_equal(log["choice"].values, results["aif"].choice)
    np.testing.assert_array_equal(log["contexts"].values, np.asarray(draws.contexts))
    np.testing.assert_allclose(log["propensity"].values, results["aif"].info.action_probs)
    assert log.attrs["has_propensity"] == 1 and out["egreedy (running)"].attrs["has_propensity"] == 1
    assert out["ts"].attrs["has_propensity"] == 0 and np.all(np.isnan(out["ts"]["propensity"].values))
    # the reward is a hit of the target in force, and the chosen site's counterfactual outcome is the observed one
    np.testing.assert_array_equal(log["reward"].values, results["aif"].reward)
    chosen = np.take_along_axis(log["counterfactual_outcome"].values, log["choice"].values[..., None], -1)[..., 0]
    np.testing.assert_array_equal(chosen, log["observed"].values)
    assert log_file_name("egreedy (running)") == "egreedy-running.nc"


def test_a_log_round_trips_through_netcdf_and_csv(logs, tmp_path):
    log = logs[3]["aif"]
    back = read_log(write_log(log, tmp_path / "aif.nc"))
    xr.testing.assert_identical(back.drop_attrs(), log.drop_attrs())
    log_to_csv(log, tmp_path / "aif.csv")
    csv = log_from_csv(tmp_path / "aif.csv", labels=list(log["outcome"].values))
    for name in ("contexts", "choice", "observed", "target", "propensity"):
        np.testing.assert_allclose(csv[name].values, log[name].values, err_msg=name)
    assert list(csv["arm"].values) == list(log["arm"].values)


def _valid(**overrides):
    rng = np.random.default_rng(0)
    args = {
        "contexts": rng.normal(size=(2, 5, 3, 2)),
        "choice": rng.integers(0, 3, size=(2, 5)),
        "observed": rng.integers(0, 2, size=(2, 5)),
        "preference": np.tile([0.8, 0.2], (5, 1)),
        "label_names": ["a", "b"],
        "propensity": np.full((2, 5, 3), 1 / 3),
    }
    args.update(overrides)
    contexts, choice, observed, preference = (args.pop(k) for k in ("contexts", "choice", "observed", "preference"))
    return make_log(contexts, choice, observed, preference, **args)


@pytest.mark.parametrize(
    "overrides, message",
    [
        ({"contexts": np.zeros((5, 3, 2))}, "contexts must be"),
        ({"contexts": np.full((2, 5, 3, 2), np.nan)}, "contexts must be finite"),
        ({"choice": np.full((2, 5), 3)}, "choice must be site indices in 0..2"),
        ({"choice": np.full((2, 5), 0.5)}, "choice must hold integer"),
        ({"observed": np.zeros((2, 4), int)}, "observed must be"),
        ({"preference": np.tile([0.7, 0.2], (5, 1))}, "preference must sum to 1"),
        ({"preference": np.tile([1.0, 0.0], (5, 1))}, "preference must be positive"),
        ({"preference": np.tile([0.5, 0.5, 0.0], (5, 1))}, "preference must be"),
        ({"propensity": np.full((2, 5, 3), 0.3)}, "propensity must sum to 1"),
        ({"propensity": np.tile([1.0, 0.0, 0.0], (2, 5, 1)), "choice": np.ones((2, 5), int)}, "propensity of the chosen site is zero"),
        ({"propensity": np.full((2, 5), 0.3)}, "propensity must be"),
        ({"label_names": ["a", "a"]}, "label names must be unique"),
        ({"arm_names": ["x", "y"]}, "2 arm names for 3 arms"),
        ({"psi": np.full((2, 5, 3), 1.5)}, "psi must be probabilities"),
    ],
)
def test_a_bad_log_is_refused_in_one_line(overrides, message):
    with pytest.raises(ValueError, match=message):
        _valid(**overrides)


def test_a_file_that_is_not_a_log_or_of_another_version_is_refused(tmp_path, logs):
    path = tmp_path / "other.nc"
    xr.Dataset({"x": ("a", [1.0])}).to_netcdf(path)
    with pytest.raises(ValueError, match="marked as a results file|not log|no variable"):
        read_log(path)
    log = logs[3]["aif"].copy()
    log.attrs["aif_cmab_format"] = "log/9"
    log.to_netcdf(tmp_path / "future.nc")
    with pytest.raises(ValueError, match="log format 9"):
        read_log(tmp_path / "future.nc")
    with pytest.raises(ValueError, match="no such decision log"):
        read_log(tmp_path / "missing.nc")


def _csv(tmp_path, text):
    path = tmp_path / "log.csv"
    path.write_text(text)
    return path


GOOD = """step,site,chosen,outcome,target,x0,x1
0,north,1,b,b,0.1,0.2
0,south,0,,b,0.3,0.4
1,north,0,,b,0.5,0.6
1,south,1,a,b,0.7,0.8
"""


def test_a_csv_log_by_site_names(tmp_path):
    log = log_from_csv(_csv(tmp_path, GOOD), labels=["a", "b"])
    assert list(log["arm"].values) == ["north", "south"] and log["choice"].values.tolist() == [[0, 1]]
    assert log["observed"].values.tolist() == [[1, 0]] and log["reward"].values.tolist() == [[1, 0]]
    np.testing.assert_allclose(log["contexts"].values[0, 1, 1], [0.7, 0.8])
    assert log.attrs["has_propensity"] == 0


@pytest.mark.parametrize(
    "text, message",
    [
        (GOOD.replace("chosen", "picked"), "missing column"),
        (GOOD.replace(",x0,x1", ",a0,a1"), "no context column"),
        (GOOD.replace("1,south,1,a", "1,south,0,a"), "exactly one chosen site"),
        (GOOD.replace("1,south,1,a,b,0.7,0.8\n", ""), "exactly once"),
        (GOOD.replace("0,north,1,b", "0,north,1,z"), "unknown label 'z'"),
        (GOOD.replace(",target", "").replace(",b,0.", ",0.").replace(",,b,0.", ",,0."), "no target"),
        # a glitched or hand-edited file: one line naming the line of the file and the cell
        (GOOD.replace("0.3,0.4", "nan,0.4"), r"line 3: context x0 is empty \(or nan\)"),
        (GOOD.replace("0.3,0.4", "inf,0.4"), "line 3: context x0 is 'inf', not a finite number"),
        (GOOD.replace("0.3,0.4", "abc,0.4"), "line 3: context x0 is 'abc'"),
        (GOOD.replace("0,south,0,,b,0.3,0.4", "0,south,0,,b,0.3"), "line 3: context x1 is empty"),
        (GOOD.replace("1,north,0", "1.5,north,0"), "line 4: step '1.5' is not an integer"),
        (GOOD.replace("0,north,1", "2,north,1").replace("0,south,0", "2,south,0"), r"steps must run 0, 1, \.\.\., 1 .* found \[1, 2\]"),
        (GOOD.replace("0,north,1", "0,north,2"), "'chosen' must be 0 or 1"),
        (GOOD.replace("0,south,0,,", "0,south,0,a,"), "line 3: the row gives an outcome at a site not chosen"),
        (GOOD.replace("0,north,1,b", "0,north,1,"), "line 2: the row has no outcome at the chosen site"),
        (GOOD.replace("0,north,1,b", "0,north,1,7"), "observed must be label indices in 0..1"),
        (GOOD.replace("0,south,0,,b", "0,south,0,,a"), "the target differs between the rows of run 0, step 0"),
        (GOOD.split("\n")[0] + "\n", "a header but no rows"),
        ("", "not a readable CSV"),
    ],
)
def test_a_bad_csv_is_refused_in_one_line(tmp_path, text, message):
    with pytest.raises(ValueError, match=message) as err:
        log_from_csv(_csv(tmp_path, text), labels=["a", "b"])
    assert "\n" not in str(err.value)


def test_a_csv_of_binary_garbage_is_refused_in_one_line(tmp_path):
    path = tmp_path / "log.csv"
    path.write_bytes(bytes(range(128, 256)) * 3)
    with pytest.raises(ValueError, match="is not a readable CSV"):
        log_from_csv(path, labels=["a", "b"])
