"""The Monte Carlo runner and its results: shapes, regret identities, shared draws, netCDF round trip."""

import json

import arviz
import jax
import numpy as np
import pytest
import xarray as xr

from bandits import make_policy, synthetic_instance
from evaluation import ExperimentConfig, open_results, run_experiment, run_scenario, write_netcdf
from evaluation.scenarios import get_scenario

POLICIES = "aif,ts,ucb,egreedy,softmax,oracle"


@pytest.fixture(scope="module")
def small():
    return synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)


@pytest.fixture(scope="module")
def results(small):
    return run_scenario("dynamic", policies=POLICIES, n_runs=4, n_steps=24, instance=small, progress=False, seed=3)


def test_dataset_layout(results):
    ds = results
    assert dict(ds.sizes) == {"policy": 6, "run": 4, "step": 24, "arm": 3, "outcome": 14}
    for name in ("choice", "observed", "reward", "regret", "cumulative_regret", "realized_regret"):
        assert ds[name].dims == ("policy", "run", "step")
    for name in ("efe", "risk", "ambiguity", "action_prob"):
        assert ds[name].dims == ("policy", "run", "step", "arm")
    assert ds["psi"].dims == ("run", "step", "arm") and ds["target"].dims == ("step",)
    assert list(ds["policy"].values) == POLICIES.split(",")
    assert ds["outcome"].values[4] == "pyrophyllite"
    config = json.loads(ds.attrs["config"])
    assert config["n_runs"] == 4 and config["backend"] == "laplace"
    assert "jax" in json.loads(ds.attrs["versions"])


def test_regret_identities(results):
    ds = results
    psi = ds["psi"].values
    choice = ds["choice"].values
    chosen = np.take_along_axis(psi[None], choice[..., None], axis=-1)[..., 0]
    np.testing.assert_allclose(ds["regret"].values, psi.max(-1)[None] - chosen, atol=1e-14)
    np.testing.assert_allclose(ds["cumulative_regret"].values, np.cumsum(ds["regret"].values, -1), atol=1e-12)
    assert np.all(ds["regret"].values >= 0)
    np.testing.assert_allclose(ds["cumulative_regret"].sel(policy="oracle"), 0.0, atol=1e-14)
    np.testing.assert_allclose(ds["realized_regret"].sel(policy="oracle"), 0.0)
    # reward is observed == target, and the target follows the dynamic schedule
    np.testing.assert_array_equal(ds["reward"].values, ds["observed"].values == ds["target"].values)
    assert list(ds["target_name"].values[[0, 20]]) == ["pyrophyllite", "kaolinite"]
    # realised regret: the oracle's hits (read from every site's hit) minus the policy's rewards
    np.testing.assert_array_equal(ds["oracle_reward"].values, ds["reward"].sel(policy="oracle").values)
    np.testing.assert_allclose(
        ds["realized_regret"].values, np.cumsum(ds["oracle_reward"].values[None] - ds["reward"].values, -1), atol=1e-12
    )
    # the reward of each policy is the hit of the site it chose
    hits = np.take_along_axis(ds["hit"].values[None], choice[..., None], axis=-1)[..., 0]
    np.testing.assert_array_equal(hits, ds["reward"].values)
    # site regret: eq. 2 from the site means, independently of evaluation.metrics
    site_psi = ds["site_psi"].values  # (arm, outcome)
    per_step = site_psi[:, ds["target"].values].T  # (step, arm)
    expected = np.cumsum(per_step.max(-1) - np.take_along_axis(per_step[None, None], choice[..., None], -1)[..., 0], -1)
    np.testing.assert_allclose(ds["site_regret"].values, expected, atol=1e-12)
    np.testing.assert_array_equal(ds["best_site"].values, per_step.argmax(-1))


def test_target_statistics_equal_running_ones_until_the_target_changes(small):
    """With one target all the time, a classic policy decides the same on either statistic (same key stream,
    fixed by the policy's name); after a switch of target they part."""
    config = ExperimentConfig(n_runs=3, n_steps=30, seed=1)
    for scenario, same in (("stationary", True), ("dynamic", False)):
        spec = get_scenario(scenario)
        prefs, targets = spec.schedule(small, 30)
        if not same:
            targets[10:], prefs[10:] = targets[20], prefs[20]  # switch at step 10
        choices = []
        for statistics in ("target", "running"):
            policy = make_policy("egreedy", epsilon=0.1, statistics=statistics)
            _, res = run_experiment(small, {"egreedy": policy}, prefs, targets, config, progress=False)
            choices.append(res["egreedy"].choice)
        assert np.array_equal(choices[0], choices[1]) == same
        if not same:
            np.testing.assert_array_equal(choices[0][:, :10], choices[1][:, :10])  # identical before the switch


def test_efe_only_where_computed(results):
    efe = results["efe"]
    assert np.all(np.isfinite(efe.sel(policy="aif")))
    for name in ("ts", "ucb", "egreedy", "softmax", "oracle"):
        assert np.all(np.isnan(efe.sel(policy=name)))
    np.testing.assert_allclose(
        results["efe"].sel(policy="aif"), results["risk"].sel(policy="aif") + results["ambiguity"].sel(policy="aif"), atol=1e-10
    )
    np.testing.assert_allclose(results["action_prob"].sel(policy="aif").sum("arm"), 1.0, atol=1e-12)


def test_observed_outcomes_come_from_the_shared_draws(small):
    """A policy's observed label is the chosen arm's outcome in the one set of draws all policies see."""
    spec = get_scenario("stationary")
    prefs, targets = spec.schedule(small, 10)
    config = ExperimentConfig(n_runs=3, n_steps=10, seed=1)
    draws, res = run_experiment(
        small, {"ucb": make_policy("ucb"), "softmax": make_policy("softmax")}, prefs, targets, config, progress=False
    )
    for r in res.values():
        picked = np.take_along_axis(np.asarray(draws.outcomes), r.choice[..., None], axis=-1)[..., 0]
        np.testing.assert_array_equal(r.outcome, picked)


def test_same_seed_same_results_and_policy_streams_independent_of_order(small):
    a = run_scenario("stationary", policies="ts,ucb", n_runs=2, n_steps=10, instance=small, progress=False, seed=9)
    b = run_scenario("stationary", policies="ucb,ts", n_runs=2, n_steps=10, instance=small, progress=False, seed=9)
    xr.testing.assert_equal(a["choice"].sel(policy=["ts", "ucb"]), b["choice"].sel(policy=["ts", "ucb"]))


def test_one_trace_per_policy_for_the_whole_experiment(small):
    """The decision loop compiles once per experiment, however many chunks of steps it runs."""
    traces = []

    class CountingUCB(type(make_policy("ucb"))):
        def select(self, key, view):
            traces.append(1)
            return super().select(key, view)

    spec = get_scenario("stationary")
    prefs, targets = spec.schedule(small, 40)
    run_experiment(small, {"ucb": CountingUCB()}, prefs, targets, ExperimentConfig(n_runs=2, n_steps=40), progress=False)
    assert len(traces) == 1


def test_netcdf_round_trip_with_xarray_and_arviz(results, tmp_path):
    path = write_netcdf(results, tmp_path / "out" / "r.nc")
    back = open_results(path)
    xr.testing.assert_allclose(back.drop_vars(["compile_seconds", "run_seconds"]), results.drop_vars(["compile_seconds", "run_seconds"]))
    tree = arviz.from_netcdf(path)
    assert isinstance(tree, xr.DataTree)
    np.testing.assert_allclose(tree.to_dataset()["cumulative_regret"].values, results["cumulative_regret"].values)
    tree2 = xr.open_datatree(path, engine="netcdf4")
    assert tree2.to_dataset().sizes["policy"] == 6
    assert not list(tmp_path.joinpath("out").glob("*.tmp"))


def test_bad_experiment_settings(small, tmp_path):
    with pytest.raises(ValueError, match="runs must be a positive integer, got 0"):
        ExperimentConfig(n_runs=0)
    with pytest.raises(ValueError, match="steps must be a positive integer, got -3"):
        ExperimentConfig(n_steps=-3)
    with pytest.raises(ValueError, match="unknown outcome mode"):
        ExperimentConfig(mode="oracle")
    with pytest.raises(ValueError, match="unknown scenario 'chaotic'"):
        run_scenario("chaotic", instance=small)
    with pytest.raises(ValueError, match="unknown policy"):
        run_scenario("stationary", policies="aif,greedy", instance=small)
    with pytest.raises(ValueError, match="not an aif-cmab results file"):
        xr.Dataset({"a": ("x", [1.0])}).to_netcdf(tmp_path / "other.nc")
        open_results(tmp_path / "other.nc")


@pytest.mark.slow
def test_float32_experiment_runs_end_to_end(tmp_path):
    """precision="float32": the whole loop runs in float32 (as on a GPU), in this float64 session, and gives finite results."""
    instance = synthetic_instance(1, n_arms=3, n_features=2, n_pixels=30)
    ds = run_scenario("stationary", policies="aif,ts,oracle", n_runs=3, n_steps=12, instance=instance, progress=False, precision="float32")
    write_netcdf(ds, tmp_path / "f32.nc")
    nuts = run_scenario(
        "stationary",
        policies="aif",
        n_runs=2,
        n_steps=4,
        backend="nuts",
        efe="unscented",
        backend_options={"num_warmup": 5, "num_samples": 10},
        instance=instance,
        progress=False,
        precision="float32",
    )
    ds = xr.open_dataset(tmp_path / "f32.nc")
    assert ds["psi"].dtype == np.float32
    assert np.all(np.isfinite(ds["efe"].sel(policy="aif")))
    assert np.all(ds["regret"].values >= 0)
    assert nuts["psi"].dtype == np.float32 and np.all(np.isfinite(nuts["efe"].values))
    assert jax.config.jax_enable_x64  # the session's setting is back


@pytest.mark.slow
@pytest.mark.parametrize("backend", ["laplace-batch", "nuts", "vi", "smc"])
def test_every_backend_runs_in_the_runner_with_its_diagnostics(small, backend):
    """AIF (under every EFE approximation across the back-ends) and TS on the batch back-ends: finite, recorded."""
    options = {"nuts": {"num_warmup": 10, "num_samples": 20}, "vi": {"num_steps": 20}, "smc": {"num_particles": 32}}.get(backend, {})
    efe = {"laplace-batch": "probit", "nuts": "mc", "vi": "laplace-bridge", "smc": "unscented"}[backend]
    ds = run_scenario(
        "stationary",
        policies="aif,ts,ucb",
        n_runs=2,
        n_steps=6,
        instance=small,
        progress=False,
        backend=backend,
        backend_options=options,
        efe=efe,
    )
    assert np.all(np.isfinite(ds["efe"].sel(policy="aif").values))
    diag = [v for v in ds.data_vars if v.startswith("backend_")]
    assert diag, "no back-end diagnostics recorded"
    belief_policies = ds[diag].sel(policy=["aif", "ts"])
    for name in diag:
        assert np.all(np.isfinite(belief_policies[name].values)), name
    assert np.all(np.isnan(ds[diag[0]].sel(policy="ucb").values))  # ucb keeps no belief
    assert json.loads(ds.attrs["config"])["backend"] == backend
    assert f"method='{efe}'" in json.loads(ds.attrs["policy_params"])["aif"]


def test_efe_without_an_aif_policy_is_an_error(small):
    with pytest.raises(ValueError, match="no aif policy"):
        run_scenario("stationary", policies="ts", n_runs=1, n_steps=2, instance=small, progress=False, efe="mc")
