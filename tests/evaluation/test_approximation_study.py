"""The approximation study: the belief / integral split on cases where it is known, calibration, exploration, the gamma
grid, and the study written end to end from a reduced analysis (docs/design.md section 9)."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import xarray as xr
from scipy.stats import norm

from bandits.efe import all_arms_efe
from evaluation.approximation_study.calibration import belief_calibration, predictive_calibration
from evaluation.approximation_study.decomposition import TERMS, decompose, reference_belief_grid, reference_terms
from evaluation.approximation_study.exploration import exploration_measures, segment_starts
from evaluation.approximation_study.gamma_grid import TUNING_SEED_OFFSET, best_gamma, check_gamma_grid, run_gamma_grid
from inference.belief import GaussianBelief, LatentBelief, SampleBelief, moment_belief
from inference.outcome_integrals import get_integrals, sample_count
from models.dirichlet_arm import DIRICHLET_ARM, exact_efe

GAUSSIAN_RULES = ("laplace", "unscented", "probit", "laplace-bridge")


def _study_dataset(pair: dict, reference: dict, on_reference: dict, n_obs, approximations, backends=("b",)) -> xr.Dataset:
    """An analysis-shaped Dataset from arrays: ``pair`` (S, K, B, A), ``reference`` (S, K), ``on_reference`` (S, K, A)."""
    d4, d3 = ("state", "arm", "backend", "approximation"), ("state", "arm", "approximation")
    return xr.Dataset(
        {
            **{v: (d4, pair[v]) for v in ("G", "risk", "ambiguity")},
            "q": (d4 + ("outcome",), pair["q"]),
            **{f"{v}_ref": (("state", "arm"), reference[v]) for v in ("G", "risk", "ambiguity")},
            "q_ref": (("state", "arm", "outcome"), reference["q"]),
            **{f"{v}_refbelief": (d3, on_reference[v]) for v in ("G", "risk", "ambiguity")},
            "q_refbelief": (d3 + ("outcome",), on_reference["q"]),
            "n_obs": (("state", "arm"), np.asarray(n_obs)),
        },
        coords={"backend": list(backends), "approximation": list(approximations)},
    )


def _efe_grid(beliefs, contexts, log_pref, approximations, n_samples, key):
    out = {k: [] for k in ("G", "risk", "ambiguity", "q")}
    for j, name in enumerate(approximations):
        integrals = get_integrals(name, **sample_count(name, n_samples))
        efe = jax.vmap(lambda k, b, x, lp: all_arms_efe(integrals, k, b, x, lp))(
            jax.random.split(jax.random.fold_in(key, j), contexts.shape[0]), beliefs, contexts, log_pref
        )
        for v in out:
            out[v].append(np.asarray(getattr(efe, v)))
    return {v: np.stack(x, axis=2)[:, :, None] for v, x in out.items()}  # (S, K, 1, A, ...)


def test_gaussian_reference_has_no_gaussian_belief_error():
    """Reference draws from a Gaussian and the belief their moment-matched Gaussian: every Gaussian rule's belief error
    is zero (to rounding), mc's is within its Monte Carlo error, and total = belief + integral for every term.

    The reference's G is also checked against an independent estimate: mc with 2^17 draws of the exact Gaussian.
    """
    rng = np.random.default_rng(0)
    n_features, n_out, n_draws = 2, 3, 20000
    dim = (n_features + 1) * n_out
    mean = rng.normal(0.3, 0.8, (1, 2, dim))
    scale = rng.normal(0, 0.35, (1, 2, dim, dim))
    cov = np.einsum("skij,sklj->skil", scale, scale) + 0.05 * np.eye(dim)
    draws = mean[:, :, None] + np.einsum("skij,sknj->skni", np.linalg.cholesky(cov), rng.standard_normal((1, 2, n_draws, dim)))
    contexts = jnp.asarray(rng.normal(0, 1, (1, 2, n_features)))
    log_pref = jnp.log(jnp.asarray([[0.7, 0.2, 0.1]]))
    approximations = (*GAUSSIAN_RULES, "mc")
    key = jax.random.PRNGKey(3)
    ref = reference_terms(jnp.asarray(draws), contexts, log_pref)
    on_ref = reference_belief_grid(jnp.asarray(draws), contexts, log_pref, approximations, 4096, key)
    matched = jax.vmap(jax.vmap(lambda d: moment_belief(SampleBelief(d))))(jnp.asarray(draws))
    pair = _efe_grid(matched, contexts, log_pref, approximations, 4096, key)
    ds = _study_dataset(pair, ref, on_ref, [[3, 5]], approximations)
    parts = decompose(ds)
    for term in TERMS:
        np.testing.assert_allclose(
            parts[f"{term}_total"],
            parts[f"{term}_belief"] + parts[f"{term}_integral"].expand_dims(backend=["b"], axis=2).transpose(*parts[f"{term}_total"].dims),
            atol=1e-12,
        )
        belief = parts[f"{term}_belief"].sel(approximation=list(GAUSSIAN_RULES)).values
        np.testing.assert_allclose(belief, 0.0, atol=1e-9)  # the belief *is* the reference's moment-matched Gaussian
    np.testing.assert_allclose(parts["G_integral"].sel(approximation="mc").values, 0.0, atol=1e-12)  # mc on the reference draws is it
    assert np.all(np.abs(parts["G_belief"].sel(approximation="mc").values) < 0.02)  # 4096 draws of the Gaussian: MC noise
    exact = _efe_grid(GaussianBelief(jnp.asarray(mean), jnp.asarray(cov)), contexts, log_pref, ("mc",), 2**17, jax.random.PRNGKey(11))
    np.testing.assert_allclose(ref["G"], exact["G"][:, :, 0, 0], atol=5 * ref["G_se"].max() + 2e-3)
    np.testing.assert_allclose(ref["G"], ref["risk"] + ref["ambiguity"], rtol=1e-12)


def test_dirichlet_arm_split_against_the_closed_form():
    """A conjugate Dirichlet arm: the reference terms from exact posterior draws agree with the closed form, and the belief
    error of a wrong posterior (Dir(alpha + n / 2)) under mc is the closed-form difference of the two EFEs."""
    rng = np.random.default_rng(1)
    counts = np.array([[[6.0, 1.0, 0.0, 2.0], [0.0, 0.0, 0.0, 0.0]]])  # (S, K, F): a visited arm and the prior
    log_pref = jnp.log(jnp.asarray([[0.6, 0.2, 0.1, 0.1]]))
    n_draws = 40000
    exact_draws = np.stack([[rng.dirichlet(1.0 + c, n_draws) for c in counts[0]]])
    wrong_draws = np.stack([[rng.dirichlet(1.0 + c / 2, n_draws) for c in counts[0]]])
    contexts = jnp.zeros((1, 2, 1))

    def to_belief(belief):
        return LatentBelief(belief.draws, DIRICHLET_ARM.logits)

    approximations = ("mc", "laplace-bridge", "probit")
    ref = reference_terms(jnp.asarray(exact_draws), contexts, log_pref, to_belief)
    closed = [exact_efe(jnp.asarray(c), log_pref[0]) for c in counts[0]]
    closed_wrong = [exact_efe(jnp.asarray(c / 2), log_pref[0]) for c in counts[0]]
    for k in range(2):
        g, q, ambiguity = closed[k]
        assert abs(ref["G"][0, k] - float(g)) < 4 * ref["G_se"][0, k] + 1e-3
        assert abs(ref["ambiguity"][0, k] - float(ambiguity)) < 5e-3
        np.testing.assert_allclose(ref["q"][0, k], np.asarray(q), atol=6e-3)
    on_ref = reference_belief_grid(jnp.asarray(exact_draws), contexts, log_pref, approximations, 1024, jax.random.PRNGKey(0), to_belief)
    wrong = jax.vmap(jax.vmap(lambda d: to_belief(SampleBelief(d))))(jnp.asarray(wrong_draws))
    pair = _efe_grid(wrong, contexts, log_pref, approximations, 1024, jax.random.PRNGKey(0))
    parts = decompose(_study_dataset(pair, ref, on_ref, counts.sum(-1), approximations))
    for k in range(2):
        expected = float(closed_wrong[k][0] - closed[k][0])
        assert abs(float(parts["G_belief"].sel(approximation="mc")[0, k, 0]) - expected) < 0.01
    # the integral error of a Gaussian rule is the rule on the exact draws minus the closed form
    np.testing.assert_allclose(parts["G_integral"].sel(approximation="probit").values[0], on_ref["G"][0, :, 2] - ref["G"][0], rtol=1e-12)


def test_belief_calibration_against_the_normal_distribution():
    """A Gaussian belief equal to the reference's law has sd ratio 1 and covers 0.5 / 0.9; twice as wide it has sd ratio 2
    and covers 2 Phi(0.674 / 2) - 1 = 0.264 and 2 Phi(1.645 / 2) - 1 = 0.589; draws of it give the same to their noise."""
    rng = np.random.default_rng(2)
    n_features, n_out, n = 1, 2, 40000
    dim = (n_features + 1) * n_out
    mean = np.array([0.4, -0.2, 1.0, 0.0])
    sd = np.array([0.5, 1.0, 2.0, 0.7])
    ref = (mean + sd * rng.standard_normal((n, dim)))[None, None]
    contexts = jnp.asarray([[[0.8]]])
    for factor in (1.0, 2.0):
        belief = GaussianBelief(jnp.asarray(mean)[None, None], jnp.diag(jnp.asarray(factor * sd) ** 2)[None, None])
        draws = SampleBelief(jnp.asarray(mean + factor * sd * rng.standard_normal((n, dim)))[None, None])
        expected = [2 * norm.cdf(norm.ppf(0.5 + level / 2) / factor) - 1 for level in (0.5, 0.9)]
        for b, tol in ((belief, 0.01), (draws, 0.015)):
            cal = belief_calibration(b, jnp.asarray(ref), contexts)
            assert abs(cal["sd_ratio_coef"][0, 0] - factor) < 0.02 * factor
            assert abs(cal["sd_ratio_logit"][0, 0] - factor) < 0.02 * factor
            assert abs(cal["coverage_50"][0, 0] - expected[0]) < tol
            assert abs(cal["coverage_90"][0, 0] - expected[1]) < tol


def test_predictive_calibration_by_hand():
    """TV distance and the mass on labels never seen at the arm, on two arms whose histories are written out."""
    q = np.array([[[[[0.5, 0.3, 0.2]]], [[[0.2, 0.2, 0.6]]]]])  # (S=1, K=2, B=1, A=1, F=3)
    q_ref = np.array([[[0.6, 0.3, 0.1], [0.1, 0.1, 0.8]]])
    ds = xr.Dataset(
        {
            "q": (("state", "arm", "backend", "approximation", "outcome"), q),
            "q_ref": (("state", "arm", "outcome"), q_ref),
            "history_observed": (("state", "arm", "row"), np.array([[[0, 1, 2], [2, 0, 0]]])),
            "history_mask": (("state", "arm", "row"), np.array([[[1, 1, 0], [1, 0, 0]]], np.int8)),
        },
        coords={"outcome": ["a", "b", "c"]},
    )
    out = predictive_calibration(ds)
    np.testing.assert_allclose(out["predictive_tv"].values.ravel(), [0.1, 0.2])
    np.testing.assert_allclose(out["unseen_mass"].values.ravel(), [0.2, 0.4])  # arm 0 saw a, b; arm 1 saw c (row 2 masked)
    np.testing.assert_allclose(out["unseen_mass_ref"].values.ravel(), [0.1, 0.2])


def test_exploration_measures_by_hand():
    """Two runs of 6 steps over 3 sites, the target switching at step 3, every measure counted by hand."""
    choice = np.array([[0, 1, 1, 1, 2, 1], [2, 2, 2, 0, 0, 0]])
    targets = np.array([4, 4, 4, 7, 7, 7])
    best = np.array([1, 1, 1, 0, 0, 0])
    probs = np.full((2, 6, 3), 1 / 3)
    probs[1, 4] = [1.0, 0.0, 0.0]
    out = exploration_measures(choice, probs, targets, best)
    assert list(segment_starts(targets)) == [0, 3]
    # run 0: picks 0, 1 new in segment 1; 1, 2 new in segment 2 -> 4; run 1: 2 new, then 0 new -> 2
    np.testing.assert_array_equal(out["new_site_picks"], [4, 2])
    np.testing.assert_allclose(out["best_share"], [2 / 6, 3 / 6])
    # run 0: best 1 first at step 1 (1 step), best 0 never in segment 2 (censored: 3); run 1: never (3), at once (0)
    np.testing.assert_allclose(out["first_best_step"], [2.0, 1.5])
    np.testing.assert_allclose(out["best_rate"], [0, 0.5, 0.5, 0.5, 0.5, 0.5])
    np.testing.assert_allclose(out["action_entropy"], [np.log(3)] * 4 + [np.log(3) / 2, np.log(3)])
    # mass on sites never chosen before t: run 0 before t: {}, {0}, {0,1}, {0,1}, {0,1}, {0,1,2}; run 1: {}, {2}, {2}, {2}, {0,2}...
    unvisited_0 = np.array([3, 2, 1, 1, 1, 0]) / 3
    unvisited_1 = np.array([1, 2 / 3, 2 / 3, 2 / 3, 0.0, 1 / 3])
    np.testing.assert_allclose(out["unvisited_mass"], (unvisited_0 + unvisited_1) / 2)


def test_gamma_grid_tunes_on_other_draws_and_evaluates_on_the_analysis_draws():
    """A fake experiment whose regret is (log gamma - log g*)^2 plus a seed offset: the grid finds g* per pair on the
    tuning seed, reruns it on the analysis seed, and reuses the main record when g* is the main gamma."""
    optimum = {("a", "x"): 10.0, ("a", "y"): 30.0}
    calls = []

    def run_pair(b, a, gamma, seed):
        calls.append((b, a, gamma, seed))
        return {"final_regret": np.full(3, (np.log(gamma) - np.log(optimum[b, a])) ** 2 + seed / 1e4)}

    main = {("a", "x"): {"final_regret": np.full(3, -1.0)}, ("a", "y"): {"final_regret": np.full(3, -2.0)}}
    out = run_gamma_grid(run_pair, ("a",), ("x", "y"), (3.0, 10.0, 30.0), seed=5, main_gamma=30.0, main_records=main)
    np.testing.assert_array_equal(out["best_gamma"], [[10.0, 30.0]])
    assert out["grid_regret"].shape == (1, 2, 3, 3)
    assert all(seed == 5 + TUNING_SEED_OFFSET for *_, seed in calls[:6])
    assert calls[6:] == [("a", "x", 10.0, 5)]  # only the pair whose best is not the main gamma is rerun
    np.testing.assert_allclose(out["best_gamma_regret"][0, 0], 5 / 1e4)
    np.testing.assert_array_equal(out["best_gamma_regret"][0, 1], -2.0)  # the main record, reused
    gammas, index = best_gamma(np.array([[[[2.0, 2.0], [1.0, 1.0], [1.0, 1.0]]]]), (1.0, 2.0, 3.0))
    assert gammas[0, 0] == 2.0 and index[0, 0] == 1  # ties go to the first


@pytest.mark.parametrize(
    "grid, message", [((0.0, 10.0), "finite and > 0"), ((-1.0,), "finite and > 0"), ((np.inf,), "finite"), ((5.0, 5.0), "repeated")]
)
def test_bad_gamma_grid(grid, message):
    with pytest.raises(ValueError, match=message):
        check_gamma_grid(grid)


@pytest.mark.parametrize(
    "argv, message",
    [
        (["analyze-efe", "--gammas", ""], "--gammas is empty"),
        (["analyze-efe", "--gammas", "10,-3"], "finite and > 0"),
        (["analyze-efe", "--gammas", "ten"], "comma-separated numbers"),
        (["analyze-efe", "--tuning-runs", "5"], "give --gammas too"),
        (["analyze-efe", "--gammas", "10,30", "--tuning-runs", "0"], "--tuning-runs must be at least 1"),
    ],
)
def test_bad_gamma_grid_on_the_command_line(argv, message, tmp_path, capsys):
    from evaluation.cli.main import main

    assert main([*argv, "--out", str(tmp_path / "efe")]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "efe").exists()


@pytest.mark.slow
def test_study_end_to_end_from_the_command_line(tmp_path, capsys):
    """The reduced study: analyze-efe with a gamma grid on a small instance, then report --analysis over two folders;
    the tables' numbers are the file's variables, and the bad inputs are refused with nothing written."""
    from evaluation.cli.main import main
    from evaluation.efe_analysis import open_analysis

    out = tmp_path / "study" / "a"
    argv = [
        "analyze-efe",
        "--instance", "gaussian",
        "--backends", "laplace",
        "--approximations", "laplace,mc",
        "--runs", "1",
        "--state-steps", "3,8",
        "--reference-draws", "150",
        "--regret-runs", "3",
        "--regret-steps", "6",
        "--gammas", "10,30",
        "--tuning-runs", "2",
        "--quiet",
        "--out", str(out),
    ]  # fmt: skip
    assert main(argv) == 0
    ds = open_analysis(out / "efe_analysis.nc")
    text = (out / "ANALYSIS.md").read_text()
    for name in ("error_sources", "calibration", "exploration", "regret"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 1000
    regret = ds["final_regret"].sel(backend="laplace", approximation="laplace")
    assert f"{float(regret.mean()):.2f} ± {float(regret.std(ddof=1) / np.sqrt(3)):.2f}" in text
    assert ds["grid_regret"].sizes["tuning_run"] == 2 and ds["best_gamma_regret"].sizes["regret_run"] == 3
    assert "10, 30 (2 tuning runs each)" in text
    parts = decompose(ds)
    visited = ds["n_obs"] > 0
    cell = float(np.abs(parts["G_integral"].sel(approximation="laplace")).where(visited).mean())
    assert f"/ {cell:.3f}" in text
    assert set(np.asarray(ds["best_gamma"]).ravel()) <= {10.0, 30.0}
    assert "## 5. What the numbers support" in text and text.count("*Verdict:*") == 3
    assert json.loads(ds.attrs["config"])["gamma_grid"] == [10.0, 30.0]

    from evaluation.approximation_study.docs_data import strip_for_docs
    from evaluation.approximation_study.study_report import write_study

    stripped = strip_for_docs(out / "efe_analysis.nc", tmp_path / "docs" / "a.nc")  # what docs/study_data holds
    assert stripped.stat().st_size < (out / "efe_analysis.nc").stat().st_size
    assert write_study(stripped, tmp_path / "docs" / "a" / "ANALYSIS.md").read_text() == text

    from evaluation.approximation_study.docs_data import main as study_data

    (tmp_path / "made" / "paper").mkdir(parents=True)  # make study-data with one condition of make analysis done
    (tmp_path / "made" / "paper" / "efe_analysis.nc").write_bytes((out / "efe_analysis.nc").read_bytes())
    data = tmp_path / "study_data"
    capsys.readouterr()
    for argv, message in (
        ([], "no analysis file for gamma, prior1, horizon"),
        (["--conditions", "paper,papr"], "unknown papr"),
        (["--conditions", "paper,paper"], "lists paper twice"),
    ):
        with pytest.raises(SystemExit):
            study_data([str(tmp_path / "made"), str(data), *argv])
        assert message in capsys.readouterr().err
    assert not data.exists()  # nothing written
    assert study_data([str(tmp_path / "made"), str(data), "--conditions", "paper"]) == 0
    assert [p.name for p in data.iterdir()] == ["paper.nc"]
    assert write_study(data / "paper.nc", tmp_path / "docs" / "p" / "ANALYSIS.md").read_text() == text

    second = tmp_path / "study" / "b"
    second.mkdir()
    (second / "efe_analysis.nc").write_bytes((out / "efe_analysis.nc").read_bytes())
    assert main(["report", "--analysis", str(out), str(second)]) == 0
    combined = (tmp_path / "study" / "ANALYSIS.md").read_text()
    assert "[a](a/ANALYSIS.md)" in combined and "[b](b/ANALYSIS.md)" in combined
    assert f"| [a](a/ANALYSIS.md) | {ds.sizes['state']} | " in combined  # the size of each condition, beside it

    results = tmp_path / "results"
    results.mkdir()
    xr.Dataset({"cumulative_regret": ("run", [1.0, 2.0])}).to_netcdf(results / "efe_analysis.nc")  # another kind of file
    old = tmp_path / "old"
    old.mkdir()
    from evaluation.efe_analysis import write_analysis

    write_analysis(ds.drop_vars(["G_refbelief", "risk_refbelief", "ambiguity_refbelief", "q_refbelief"]), old / "efe_analysis.nc")
    capsys.readouterr()
    for argv, message in (
        (["report", "--analysis", str(results)], "is an experiment results file"),
        (["report", "--analysis", str(old)], "written before the approximation study"),
        (["report", "--analysis", str(out), "--backends", "nuts"], "has no backend nuts"),
        (["report", "--analysis", str(out), "--approximations", "probit"], "has no approximation probit"),
        (["report", "--analysis", str(tmp_path / "none")], "no such analysis file"),
    ):
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err
    assert not (results / "ANALYSIS.md").exists() and not (old / "ANALYSIS.md").exists()
