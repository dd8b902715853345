"""The naive reference agrees with the framework, so the bench's speed-up compares the same work; the bench's pieces run."""

import numpy as np
import pytest

from bandits import expected_free_energy, synthetic_instance
from evaluation.bench import (
    _agent_state,
    _preference,
    bench_backends,
    bench_scaling,
    bench_update_growth,
    format_table,
    verdict,
)
from evaluation.reference import naive_decision, naive_efe, naive_update
from inference import laplace_update

pytestmark = pytest.mark.slow  # long runs: make test runs them, make test-fast skips them


@pytest.fixture(scope="module")
def state():
    instance = synthetic_instance(0, n_arms=3)
    return instance, _agent_state(instance, n_updates=3), np.asarray(_preference(instance.n_outcomes))


def test_naive_efe_equals_the_logit_space_efe(state):
    instance, beliefs, pref = state
    for k in range(instance.n_arms):
        mean, cov = np.asarray(beliefs.mean[k]), np.asarray(beliefs.cov[k])
        x = instance.contexts[k, 30]
        g, q, kl = naive_efe(mean, cov, x, pref)
        ours = expected_free_energy(beliefs, instance.contexts[:, 30], pref)
        assert g == pytest.approx(float(ours.G[k]), abs=1e-7)
        np.testing.assert_allclose(q, np.asarray(ours.q[k]), atol=1e-8)


def test_naive_update_and_decision_equal_the_framework(state):
    instance, beliefs, pref = state
    x = instance.contexts[1, 31]
    mean, cov = naive_update(np.asarray(beliefs.mean[1]), np.asarray(beliefs.cov[1]), x, 5, instance.n_outcomes)
    import jax

    ours = laplace_update(jax.tree.map(lambda a: a[1], beliefs), x, 5)
    np.testing.assert_allclose(mean, np.asarray(ours.mean), atol=1e-9)
    np.testing.assert_allclose(cov, np.asarray(ours.cov), atol=1e-9)
    arm, g, *_ = naive_decision(np.asarray(beliefs.mean), np.asarray(beliefs.cov), instance.contexts[:, 31], pref, lambda a: 5)
    assert arm == int(np.argmin(np.asarray(expected_free_energy(beliefs, instance.contexts[:, 31], pref).G)))


def test_scaling_and_table_run_on_tiny_sizes():
    steps = bench_scaling(n_steps=2, base_runs=1, axes={"K": [3]}, policies=("ts",))
    assert list(steps) == ["ts K=3"] and steps["ts K=3"] > 0
    fake = {
        "decision": {"decision_ms": 2.0, "efe_all_arms_ms": 1.5},
        "float32": {"decision_ms": 1.0},
        "experiment": {"experiment_s": 30.0, "runs": 100, "steps": 150, "compile_s": {"aif": 6.0}, "run_s": {"aif": 20.0}},
        "scaling_step_s": steps,
        "naive": {"naive_decision_s": 10.0, "speedup": 5000.0},
    }
    table = format_table(fake)
    assert table.startswith("benchmark")  # no machine recorded: no device line
    fake["machine"] = {"python": "3.12.1", "jax": "0.12.1", "devices": ["cuda:0"], "device_kind": "NVIDIA H100", "cpus": 16}
    table = format_table(fake)
    assert table.splitlines()[0] == "device: cuda:0 (NVIDIA H100); 16 CPU cores; JAX 0.12.1, Python 3.12.1"
    assert "2.00 ms" in table and "<= 1 ms" in table and "5000x" in table and "ts K=3" in table
    assert "<= 1 ms: missed" in table and "<= 20 s: missed" in table and ">= 1000x: met" in table
    fake["backends"] = {
        "vi": {"wall_s": 100.0, "compile_s": 9.0, "runs": 100, "steps": 150},
        "nuts": {"wall_s": 400.0, "compile_s": 30.0, "runs": 100, "steps": 150},
    }
    fake["update_growth"] = {"backend": "laplace-batch", "runs": 100, "update_s": {"16": 0.01, "128": 0.2}}
    fake["experiment_warm"] = {"experiment_s": 18.0, "compile_s": {"aif": 0.5, "ts": 0.2}}
    table = format_table(fake)
    assert "warm cache (compile 0.7 s)" in table and "<= 20 s: met" in table
    assert "<= 120 s: met" in table and "<= 300 s: missed" in table and "buffer 128" in table and "200.0 ms" in table
    fake["policy_costs"] = {"runs": 100, "steps": 50, "compile_s": {"ts": 2.0, "ids": 5.0}, "step_s": {"ts": 0.04, "ids": 0.1}}
    table = format_table(fake)
    assert "(h) ids per step, 100 runs (compile 5.0 s)" in table and "2.5x ts; <= 2x: missed" in table


def test_verdict_and_update_growth_on_tiny_sizes():
    assert verdict(0.9, 1.0) == "met" and verdict(1.1, 1.0) == "missed"
    assert verdict(1200.0, 1000.0, larger_is_better=True) == "met"
    growth = bench_update_growth(lengths=(4, 8), n_runs=2, repeats=1)
    assert set(growth["update_s"]) == {"4", "8"} and all(v > 0 for v in growth["update_s"].values())
    small = synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)
    timed = bench_backends(["laplace", "laplace-batch"], n_runs=2, n_steps=3, instance=small)
    assert set(timed) == {"laplace", "laplace-batch"}
    assert all(t["wall_s"] > 0 and t["compile_s"] > 0 and (t["runs"], t["steps"]) == (2, 3) for t in timed.values())


def test_the_newcomer_bench_times_the_makefiles_run_recipe():
    """(i)'s steps are the Makefile's ``run`` recipe, command for command, at its RUNS and TRIAL_RUNS."""
    import re
    from pathlib import Path

    from evaluation.newcomer_bench import make_run_steps

    text = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    recipe = re.search(r"^run:.*?\n((?:\t.*\n)+)", text, re.M).group(1)
    commands = [line.strip().removeprefix("$(BIN)/aif-cmab ").split() for line in recipe.splitlines() if "aif-cmab" in line]
    values = {"$(RESULTS)": "R", "$(RUNS)": "100", "$(TRIAL_RUNS)": "20"}

    def substitute(word):
        for k, v in values.items():
            word = word.replace(k, v)
        return word

    assert [[substitute(w) for w in c] for c in commands] == [argv for _, argv in make_run_steps("R", 100, 20)]


def test_the_newcomer_bench_runs_each_step_in_a_new_process_with_empty_caches(tmp_path):
    from evaluation.newcomer_bench import bench_newcomer, format_newcomer

    probe = ["models"]
    result = bench_newcomer(steps=[("models", "make run", probe), ("models again", "make run", probe)], workdir=tmp_path)
    assert set(result["steps"]) == {"models", "models again"} and all(s["seconds"] > 0 for s in result["steps"].values())
    assert result["groups"]["make run"] == pytest.approx(sum(s["seconds"] for s in result["steps"].values()))
    assert "softmax_arm" in (tmp_path / "newcomer.log").read_text()
    assert not (tmp_path / "cache" / "jax").exists() or not any((tmp_path / "cache" / "jax").iterdir())
    rows = format_newcomer(result)
    assert rows[-1][2] == "no verdict: not the newcomer's steps"
    with pytest.raises(RuntimeError, match="run --scenario nowhere failed with status 2"):
        bench_newcomer(steps=[("bad", "make run", ["run", "--scenario", "nowhere"])], workdir=tmp_path / "bad")


def test_the_newcomer_rows_give_each_wait_against_its_target():
    from evaluation.newcomer_bench import format_newcomer

    result = {
        "runs": 100,
        "trial_runs": 20,
        "steps": {
            "instance": {"group": "make run", "seconds": 40.0},
            "run dynamic": {"group": "make run", "seconds": 280.0},
            "analyze-efe --quick": {"group": "analyze-efe --quick", "seconds": 100.0},
        },
        "groups": {"make run": 320.0, "analyze-efe --quick": 100.0},
    }
    rows = {name: (measured, note) for name, measured, note in format_newcomer(result)}
    assert format_newcomer(dict(result, runs=10))[-2][2] == "<= 300 s at 100 runs and 20 trial runs only"
    assert rows["(i) make run: run dynamic, cold"] == ("280.0 s", "")
    assert rows["(i) make run (100 runs, trials 20), cold, wall"] == ("320.0 s", "<= 300 s: missed")
    assert rows["(i) analyze-efe --quick, cold, wall"] == ("100.0 s", "<= 120 s: met")
