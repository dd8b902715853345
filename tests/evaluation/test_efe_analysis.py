"""The EFE approximation analysis: its dataset, metrics recomputed by hand, the batch refit, netCDF and ArviZ."""

import jax
import numpy as np
import pytest

from bandits import ActiveInference, synthetic_instance
from evaluation.efe_analysis import (
    AnalysisConfig,
    analyze_efe,
    collect_states,
    fit_beliefs,
    open_analysis,
    require_groups,
    summary_markdown,
    write_analysis,
)
from evaluation.efe_plots import plot_all
from evaluation.results import open_results, write_netcdf
from evaluation.scenarios import get_scenario
from inference import get_backend, prior_belief

pytestmark = pytest.mark.slow  # long runs: make test runs them, make test-fast skips them

CONFIG = AnalysisConfig(
    n_runs=1,
    state_steps=(3, 8),
    backends=("laplace", "nuts", "smc"),
    approximations=("laplace", "mc"),
    reference_warmup=150,
    reference_draws=300,
    regret_runs=0,
    backend_options={"nuts": {"num_warmup": 100, "num_samples": 300}},
)


@pytest.fixture(scope="module")
def small():
    return synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)


@pytest.fixture(scope="module")
def analysis(small):
    return analyze_efe(small, CONFIG, progress=False)


def test_dataset_dims_and_reference_convergence(analysis):
    ds = analysis
    assert ds["G"].dims == ("state", "arm", "backend", "approximation")
    assert dict(ds.sizes)["state"] == 2 and list(ds["backend"].values) == ["laplace", "nuts", "smc"]
    assert np.all(np.isfinite(ds["G"].values)) and np.all(np.isfinite(ds["G_ref"].values))
    assert float(ds["reference_rhat"].max(skipna=False)) < 1.1  # a NaN (a chain that never moved) fails too
    assert np.all(np.isnan(ds["final_regret"].values))  # regret_runs = 0: skipped


def test_regret_of_a_pair_is_its_experiment_and_resumes_from_its_checkpoint(small, tmp_path):
    """A pair's regret is run_scenario's final cumulative regret; a second analysis reads every stage back from the checkpoint.

    A corrupt pair file, and a file whose key inside is not the key of its
    name, are recomputed with a warning, to the same numbers; analyses of
    other options share the folder, each reusing the stages that do not
    read the options they differ in.
    """
    import dataclasses
    import json
    import warnings

    from evaluation.analysis_checkpoint import NAME_DIGITS, grid_key, regret_key
    from evaluation.experiment import run_scenario

    config = AnalysisConfig(
        n_runs=1,
        state_steps=(2,),
        backends=("laplace-batch",),
        approximations=("unscented", "laplace"),
        reference_warmup=20,
        reference_draws=20,
        regret_runs=2,
        regret_steps=4,
    )
    folder = tmp_path / "checkpoint"
    ds = analyze_efe(small, config, progress=False, checkpoint=folder)
    direct = run_scenario(
        "dynamic",
        policies={"aif": ActiveInference(30.0, method="unscented")},
        n_runs=2,
        n_steps=4,
        backend="laplace-batch",
        instance=small,
        progress=False,
    )
    np.testing.assert_allclose(ds["final_regret"].values[0, 0], direct["cumulative_regret"].isel(step=-1).sel(policy="aif").values)
    assert json.loads(ds.attrs["reused_checkpoints"]) == []

    def names(cfg):  # the files of cfg's stages: the first NAME_DIGITS hex digits of each key in the name
        grid = f"grid-{grid_key(cfg, small, 'float64')[:NAME_DIGITS]}.nc"
        keys = {a: regret_key(cfg, small, "float64", "laplace-batch", a)[:NAME_DIGITS] for a in cfg.approximations}
        return grid, [f"regret_laplace-batch_{a}-{keys[a]}.json" for a in cfg.approximations]

    grid, pairs = names(config)
    assert sorted(p.name for p in folder.iterdir()) == sorted([grid, *pairs])

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a matching checkpoint is read back without a warning
        again = analyze_efe(small, config, progress=False, checkpoint=folder)
    assert json.loads(again.attrs["reused_checkpoints"]) == [grid, *pairs]
    for name in ("G", "G_ref", "relative_error", "action_kl", "final_regret", "history_context"):
        np.testing.assert_array_equal(again[name].values, ds[name].values)

    (folder / pairs[1]).write_text("{not json")
    with pytest.warns(UserWarning, match="not a regret checkpoint"):
        mended = analyze_efe(small, config, progress=False, checkpoint=folder)
    np.testing.assert_allclose(mended["final_regret"].values, ds["final_regret"].values, rtol=1e-12)
    assert json.loads(mended.attrs["reused_checkpoints"]) == [grid, pairs[0]]

    (folder / pairs[1]).write_bytes((folder / pairs[0]).read_bytes())  # another pair's result under this pair's name
    with pytest.warns(UserWarning, match="not the key of its name"):
        mended = analyze_efe(small, config, progress=False, checkpoint=folder)
    np.testing.assert_allclose(mended["final_regret"].values, ds["final_regret"].values, rtol=1e-12)

    other = dataclasses.replace(config, keep_draws=5)  # another grid (same shapes: no compilation); the same pairs
    longer = dataclasses.replace(config, regret_steps=6)  # the same grid; other pairs
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message="ignoring checkpoint")  # another analysis in the same folder is no fault
        fresh = analyze_efe(small, other, progress=False, checkpoint=folder)
        assert json.loads(fresh.attrs["reused_checkpoints"]) == pairs
        np.testing.assert_array_equal(fresh["final_regret"].values, ds["final_regret"].values)
        horizon = analyze_efe(small, longer, progress=False, checkpoint=folder)
        assert json.loads(horizon.attrs["reused_checkpoints"]) == [grid]
    assert names(longer)[0] == grid and not set(names(longer)[1]) & set(pairs)
    assert sorted(p.name for p in folder.iterdir()) == sorted({grid, names(other)[0], *pairs, *names(longer)[1]})
    np.testing.assert_array_equal(horizon["G"].values, ds["G"].values)


def test_paired_regret_difference_by_hand():
    """Mean and standard error of the run-by-run difference against nuts + mc, recomputed in NumPy; NaN without that pair."""
    import xarray as xr

    from evaluation.efe_analysis import paired_regret_difference

    rng = np.random.default_rng(0)
    regret = rng.gamma(3.0, 2.0, (2, 3, 7))
    ds = xr.Dataset(
        {"final_regret": (("backend", "approximation", "regret_run"), regret)},
        coords={"backend": ["laplace", "nuts"], "approximation": ["laplace", "mc", "probit"]},
    )
    out = paired_regret_difference(ds)
    d = regret - regret[1, 1]
    np.testing.assert_allclose(out["regret_difference"].values, d.mean(-1), rtol=1e-12)
    np.testing.assert_allclose(out["regret_difference_se"].values, d.std(-1, ddof=1) / np.sqrt(7), rtol=1e-12)
    assert out["regret_difference"].sel(backend="nuts", approximation="mc") == 0.0
    none = paired_regret_difference(ds.sel(backend=["laplace"]))
    assert np.all(np.isnan(none["regret_difference"].values)) and none["regret_difference"].dims == ("backend", "approximation")


def test_metrics_recomputed_in_numpy(analysis):
    """Relative error, chosen-arm agreement and the KL of softmax(-gamma G) from the stored G, by hand."""
    ds = analysis
    g, ref = ds["G"].values, ds["G_ref"].values[..., None, None]
    np.testing.assert_allclose(ds["relative_error"].values, (g - ref) / np.abs(ref), rtol=1e-12)
    agree = np.argmin(g, axis=1) == np.argmin(ds["G_ref"].values, axis=1)[:, None, None]
    np.testing.assert_array_equal(ds["choice_agreement"].values, agree.astype(float))
    gamma = CONFIG.gamma

    def log_softmax(x):
        x = x - x.max(-1, keepdims=True)
        return x - np.log(np.exp(x).sum(-1, keepdims=True))

    lp = log_softmax(-gamma * ds["G_ref"].values)[:, None, None, :]
    lq = log_softmax(-gamma * np.moveaxis(g, 1, -1))
    np.testing.assert_allclose(ds["action_kl"].values, np.sum(np.exp(lp) * (lp - lq), -1), rtol=1e-8, atol=1e-12)


def test_nuts_with_mc_is_near_the_reference_and_laplace_overestimates(analysis):
    """Same posterior, same estimator as the reference: error near MC noise; the Laplace G is far above (docs/design.md, section 3)."""
    err = np.abs(analysis["relative_error"]).mean(("state", "arm"))
    assert float(err.sel(backend="nuts", approximation="mc")) < 0.15
    # SMC's belief replays every row of the history (a sequential back-end): measured 0.028; one update with
    # the last row from the prior (the refit path of the other history back-ends) gives 0.061
    assert float(err.sel(backend="smc", approximation="mc")) < 0.045
    laplace = analysis["relative_error"].sel(backend="laplace", approximation="laplace")
    assert float(laplace.mean()) > 0.1  # measured 0.158: above the reference on average
    assert float(np.abs(laplace).mean()) > 2 * float(err.sel(backend="nuts", approximation="mc"))


def test_batch_refit_equals_the_sequential_batch_laplace(small):
    """One update on the whole history from the prior = the runner's update after update (the MAP does not depend on the path)."""
    states = collect_states(small, get_scenario("dynamic"), CONFIG)
    prior = prior_belief(small.n_features, small.n_outcomes)
    beliefs = fit_beliefs("laplace-batch", states.histories, prior, jax.random.PRNGKey(0))
    s, k = 1, int(np.argmax(np.asarray(states.histories.count[1])))
    n = int(states.histories.count[s, k])
    backend = get_backend("laplace-batch", n_features=small.n_features, n_outcomes=small.n_outcomes, capacity=8)
    state = backend.init(None, prior)
    for i in range(n):
        state, _ = backend.update(None, state, states.histories.contexts[s, k, i], states.histories.outcomes[s, k, i])
    np.testing.assert_allclose(beliefs.mean[s, k], state.mean, atol=1e-8)
    np.testing.assert_allclose(beliefs.cov[s, k], state.cov, atol=1e-8)


def test_netcdf_arviz_figures_and_summary(analysis, tmp_path):
    path = write_analysis(analysis, tmp_path / "efe.nc")
    back = open_analysis(path)
    for name in ("G", "q", "relative_error", "action_kl", "history_context", "ref_theta", "ref_accept_prob"):
        np.testing.assert_allclose(back[name].values, analysis[name].values)
    for fig in plot_all(analysis, tmp_path):
        assert fig.stat().st_size > 10_000
    text = summary_markdown(analysis)
    assert "| nuts | mc |" in text and "r_hat" in text and "Δ regret vs nuts+mc" in text


def test_the_analysis_file_is_an_arviz_posterior(analysis, tmp_path):
    """arviz.from_netcdf gives the groups; az.summary, plot_forest and plot_rank work on the file as it is."""
    import arviz as az
    import matplotlib

    matplotlib.use("Agg")
    path = write_analysis(analysis, tmp_path / "efe_analysis.nc")
    tree = az.from_netcdf(path)
    assert {"posterior", "sample_stats", "efe", "efe_error", "metrics", "states"} <= set(tree.children)
    theta = tree["posterior"]["theta"]
    assert theta.dims == ("chain", "draw", "state", "arm", "coef", "outcome")
    assert theta.sizes["chain"] == CONFIG.reference_chains and theta.sizes["draw"] == CONFIG.keep_draws
    assert list(tree["posterior"]["coef"].values)[-1] == "bias"
    assert {"diverging", "acceptance_rate", "tree_depth", "step_size"} <= set(tree["sample_stats"].data_vars)
    assert tree["sample_stats"]["acceptance_rate"].dims == ("chain", "draw", "state", "arm")
    summary = az.summary(tree)
    assert len(summary) == theta[0, 0].size and np.all(np.isfinite(summary["r_hat"].astype(float)))
    # the thinned draws' r_hat agrees with the one computed from all draws (both near 1)
    assert float(summary["r_hat"].astype(float).max()) < 1.1 and float(analysis["reference_rhat"].max(skipna=False)) < 1.1
    arm = str(tree["posterior"]["arm"].values[0])
    az.plot_forest(tree, var_names=["theta"], coords={"state": [0], "arm": [arm], "outcome": ["pyrophyllite"]})
    az.plot_rank(tree, var_names=["theta"], coords={"state": [0], "arm": [arm], "coef": ["bias"], "outcome": ["pyrophyllite"]})
    assert tree["efe"]["G"].dims == ("state", "arm", "backend", "approximation")
    assert "relative_error" in tree["efe_error"] and "action_kl" in tree["metrics"] and "history_mask" in tree["states"]


def test_analysis_files_old_new_and_foreign(analysis, small, tmp_path):
    """An older one-group file still opens; a results file is named as such, and an analysis file to open_results too."""
    old = write_netcdf(analysis.drop_vars([v for v in analysis.data_vars if v.startswith("ref_")]), tmp_path / "old.nc")
    np.testing.assert_allclose(open_analysis(old)["G"].values, analysis["G"].values)
    with pytest.raises(ValueError, match="has no group posterior"):
        require_groups(old, ["posterior"])
    from evaluation.experiment import run_scenario

    results = write_netcdf(
        run_scenario("stationary", policies="ts", n_runs=1, n_steps=2, instance=small, progress=False), tmp_path / "results.nc"
    )
    with pytest.raises(ValueError, match="experiment results file"):
        open_analysis(results)
    with pytest.raises(ValueError, match="is an EFE analysis file"):
        open_results(write_analysis(analysis, tmp_path / "efe.nc"))
    with pytest.raises(ValueError, match="no such analysis file"):
        open_analysis(tmp_path / "missing.nc")


def test_bad_analysis_config():
    with pytest.raises(ValueError, match="unknown back-end"):
        AnalysisConfig(backends=("hmc",))
    with pytest.raises(ValueError, match="unknown EFE approximation"):
        AnalysisConfig(approximations=("exact",))
    with pytest.raises(ValueError, match="2 chains"):
        AnalysisConfig(reference_chains=1)
    with pytest.raises(ValueError, match="back-end listed twice: nuts"):
        AnalysisConfig(backends=("nuts", "laplace", "nuts"))
    with pytest.raises(ValueError, match="approximation listed twice: mc"):
        AnalysisConfig(approximations=("mc", "mc"))
    with pytest.raises(ValueError, match="state step listed twice: 5"):
        AnalysisConfig(state_steps=(5, 20, 5))
    with pytest.raises(ValueError, match="prior_var is the prior's own argument"):
        AnalysisConfig(model_options={"prior_var": 2.0})  # the back-ends took it unequally (see check_model_options)
    for bad in (-1, 2.5, True):
        with pytest.raises(ValueError, match="keep_draws must be an integer"):
            AnalysisConfig(keep_draws=bad)


def test_analysis_of_the_dirichlet_arm_has_an_exact_reference(small):
    """With --model dirichlet_arm the reference EFE (MC over long NUTS in stick-breaking space) meets the closed form."""
    import jax.numpy as jnp

    from models.dirichlet_arm import exact_efe

    config = AnalysisConfig(
        n_runs=1,
        state_steps=(10,),
        backends=("laplace-batch",),
        approximations=("laplace", "mc"),
        reference_warmup=200,
        reference_draws=400,
        regret_runs=0,
        model="dirichlet_arm",
    )
    ds = analyze_efe(small, config, progress=False)
    assert np.all(np.isfinite(ds["G"].values)) and ds.sizes["outcome"] == small.n_outcomes
    counts = np.stack(
        [
            [
                np.bincount(ds["history_observed"].values[s, k][ds["history_mask"].values[s, k] == 1], minlength=small.n_outcomes)
                for k in range(ds.sizes["arm"])
            ]
            for s in range(ds.sizes["state"])
        ]
    )
    log_pref = np.log(ds["preference"].values)
    exact = np.array(
        [
            [float(exact_efe(jnp.asarray(counts[s, k]), jnp.asarray(log_pref[s]))[0]) for k in range(counts.shape[1])]
            for s in range(counts.shape[0])
        ]
    )
    # the reference's own Monte Carlo error (G_ref_se, iid) and 1 % for the chains' autocorrelation
    gap = np.abs(ds["G_ref"].values - exact)
    assert np.all(gap < 4 * ds["G_ref_se"].values + 0.01 * exact), (gap, ds["G_ref_se"].values)
    with pytest.raises(ValueError, match="no online update"):
        AnalysisConfig(model="dirichlet_arm")
    with pytest.raises(ValueError, match="one joint belief"):
        AnalysisConfig(model="hierarchical_softmax", backends=("nuts",))


def test_a_reference_chain_that_never_moved_is_a_warning_not_hidden_by_the_maximum():
    """ArviZ's r_hat of chains with no variance within them is not finite (or, by round-off, huge), and ``max``
    over (state, arm) skips a NaN, so the non-finite ones are counted apart. Two healthy chains pass; a stuck chain
    beside a moving one, or two stuck ones, are above the limit."""
    import arviz as az
    import xarray as xr

    from evaluation.efe_analysis.reference import RHAT_WARNING, convergence_warning

    draws = np.random.default_rng(0).normal(size=(2, 500, 3))  # chain, draw, (state, arm) pair
    draws[:, :, 1] = [[-0.7], [0.4]]  # pair 1: both chains stuck at their starts (every proposal rejected)
    draws[1, :, 2] = 0.4  # pair 2: the second chain stuck
    rhat = az.rhat(xr.Dataset({"x": (("chain", "draw", "pair"), draws)}))["x"].values
    assert rhat[0] < 1.01 and rhat[1] > 1e6 and 1.5 < rhat[2] < 5, rhat
    assert convergence_warning(rhat[:1]) is None
    assert f"2 have r_hat above {RHAT_WARNING}" in convergence_warning(rhat)
    message = convergence_warning(np.array([[1.001, np.inf], [np.nan, 1.2]]))
    assert "2 of 4 (state, arm) pairs have a chain that never moved" in message
    assert f"1 have r_hat above {RHAT_WARNING} (largest 1.200)" in message
