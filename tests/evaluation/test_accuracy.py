"""The accuracy benchmark (evaluation/accuracy.py): its measures against hand computations, and its plumbing on a small instance."""

import numpy as np
import pytest

from bandits.instance import synthetic_instance
from evaluation.accuracy import (
    ReferencePosterior,
    accuracy_verdicts,
    bench_accuracy,
    compare,
    format_accuracy,
    predictive,
)


def _reference(draws):
    return ReferencePosterior(draws, 1.0, float(draws.shape[0]), 0, 0.0)


def test_predictive_is_the_mean_softmax_of_the_draws():
    rng = np.random.default_rng(0)
    draws = rng.normal(size=(50, 3 * 4))  # C = 2, F = 4
    x = rng.normal(size=(5, 2))
    expected = np.zeros((5, 4))
    for d in draws:
        z = np.c_[x, np.ones(5)] @ d.reshape(3, 4)
        expected += np.exp(z) / np.exp(z).sum(1, keepdims=True)
    np.testing.assert_allclose(predictive(draws, x, 4), expected / 50, atol=1e-12)


def test_compare_by_hand():
    """A belief with label 0's coefficients shifted by half a reference sd: that mean error, sd ratio 1, TV as computed.

    (A shift of every coefficient by the same amount would leave the predictive alone: the softmax does not see it.)
    """
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(4000, 6))  # C = 1, F = 3: theta[c * 3 + f]
    label0 = np.tile([1.0, 0.0, 0.0], 2)
    shifted = ref + 0.5 * ref.std(0) * label0
    x = rng.normal(size=(7, 1))
    out = compare(shifted, False, _reference(ref), x, 3)
    np.testing.assert_allclose(out["mean_error"], 0.5 * label0, atol=1e-12)
    assert out["sd_ratio"] == pytest.approx(1.0, abs=1e-12)
    tv = 0.5 * np.abs(predictive(shifted, x, 3) - predictive(ref, x, 3)).sum(-1).mean()
    assert out["predictive_tv"] == pytest.approx(tv, abs=1e-12) and tv > 0.01
    assert out["cov_error"] == pytest.approx(0.0, abs=1e-10)  # a shift leaves the covariance
    same = compare(ref, False, _reference(ref), x, 3)
    assert same["mean_error_avg"] == 0.0 and same["predictive_tv"] == 0.0
    assert np.isnan(compare(ref[:100], False, _reference(ref), x, 3)["cov_error"])  # fewer than 256 draws: no covariance


@pytest.mark.slow
def test_bench_accuracy_runs_every_kind_of_back_end_on_a_small_instance():
    """laplace (online Gaussian), laplace-batch (history Gaussian) and smc (draws) through the whole table, with verdicts."""
    instance = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=4, n_pixels=200)
    result = bench_accuracy(
        ("laplace", "laplace-batch", "smc"),
        instance=instance,
        arms=(0, 1),
        counts=(4, 12),
        lanes_per_arm=3,
        compared_lanes=2,
        reference_chains=2,
        reference_draws=300,
        backend_options={"smc": {"num_particles": 64}},
        variants={"smc, 32 particles": ("smc", {"num_particles": 32}), "laplace-batch again": ("laplace-batch", {})},
    )
    assert result["lanes"] == 6 and result["reference"]["max_rhat"] < 1.05
    # a variant is a row of its own against the same references: the same settings give the same numbers
    again, batch = result["backends"]["laplace-batch again"]["counts"], result["backends"]["laplace-batch"]["counts"]
    for n in ("4", "12"):
        for measure in ("mean_error_avg", "mean_error_max", "predictive_tv", "cov_error"):
            np.testing.assert_allclose(again[n][measure], batch[n][measure], rtol=1e-10)
    assert result["backends"]["smc, 32 particles"]["counts"]["12"]["draws"] == 32
    for name, entry in result["backends"].items():
        assert [t["capacity"] for t in entry["timings"]] == [12, 12], name  # the runner's bucket, at most the largest count
        for row in entry["counts"].values():
            assert np.isfinite(row["mean_error_avg"]) and 0.0 <= row["predictive_tv"] <= 1.0
            assert row["mean_error_max"] >= row["mean_error_avg"]
    smc = result["backends"]["smc"]["counts"]["12"]
    assert smc["draws"] == 64 and smc["floor_predictive_tv"] is not None
    assert result["backends"]["laplace"]["counts"]["12"]["draws"] is None  # a Gaussian belief: no floor
    assert "smc" in accuracy_verdicts(result)
    table = format_accuracy(result)
    assert "laplace-batch" in table and "smc: mean_error_max <= 0.25" in table and "smc, 32 particles" in table


def test_the_reference_runs_in_a_fresh_process():
    """ArviZ's from_numpyro needs NumPyro imported first; in a process where nothing else imported it (``aif-cmab bench
    --accuracy``, since the packages import lazily) the reference must still convert its run."""
    import subprocess
    import sys

    code = (
        "import numpy as np; from evaluation.accuracy import reference_posterior;"
        "x = np.random.default_rng(0).normal(size=(3, 2));"
        "r = reference_posterior(x, np.array([0, 1, 2]), 3, chains=2, draws=50, warmup=50);"
        "print(r.draws.shape, 1.0 <= r.rhat < 2.0)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["(100,", "9)", "True"]


def test_bench_accuracy_computes_in_float64_when_called_from_python(monkeypatch):
    """Not JAX's float32 default: a variant sweep from Python must match the CLI's numbers."""
    from types import SimpleNamespace

    import jax
    import jax.numpy as jnp

    import evaluation.accuracy as accuracy

    seen = []

    def record_and_stop(*args, **kwargs):
        seen.append(jnp.zeros(()).dtype)
        raise RuntimeError("stop")

    monkeypatch.setattr(accuracy, "arm_histories", record_and_stop)
    with jax.enable_x64(False), pytest.raises(RuntimeError, match="stop"):
        accuracy.bench_accuracy([], instance=SimpleNamespace(n_outcomes=3))
    assert seen == [jnp.float64]
