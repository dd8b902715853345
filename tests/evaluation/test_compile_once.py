"""Compile once: JAX's persistent compilation cache, policy hyperparameters traced, and a CLI that imports no JAX to parse.

Reuse is checked by what the cache folder holds, not by timing: a compilation
that is reused writes no new entry.
"""

import json
import os
import subprocess
import sys

import jax
import pytest

from bandits import make_policy
from bandits.policies import POLICIES

pytestmark = pytest.mark.slow  # long runs: make test runs them, make test-fast skips them


def _run(script: str, env: dict | None = None) -> str:
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env or dict(os.environ), timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


CACHE_SCRIPT = """
import warnings, jax, jax.numpy as jnp
from inference.compilation_cache import enable_compilation_cache
with warnings.catch_warnings(record=True) as w:
    warnings.simplefilter("always")
    path = enable_compilation_cache({folder!r}, min_compile_seconds=0)
print("PATH", path, "WARN", " | ".join(str(x.message) for x in w))
f = jax.jit(lambda x: jnp.linalg.cholesky(x @ x.T + 3.0 * jnp.eye(x.shape[0])).sum())
print("VALUE", float(f(jnp.ones((60, 60)))))
"""


def test_compilation_cache_writes_entries_and_skips_an_unusable_folder(tmp_path):
    """A usable folder receives the compiled executable; a file in its place is a warning, not a crash."""
    env = dict(os.environ, JAX_ENABLE_X64="1")
    folder = tmp_path / "jax"
    first = _run(CACHE_SCRIPT.format(folder=str(folder)), env)
    assert f"PATH {folder}" in first
    assert [p for p in folder.rglob("*") if p.is_file()], "no compilation written to the cache folder"
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    second = _run(CACHE_SCRIPT.format(folder=str(blocker)), env)
    assert "PATH None" in second and "not usable" in second and "VALUE" in second
    off = _run("from inference.compilation_cache import cache_folder; print(cache_folder())", dict(env, AIF_CMAB_JAX_CACHE="off"))
    assert off.strip() == "None"
    moved = _run(
        "from inference.compilation_cache import cache_folder; print(cache_folder())",
        dict(env, AIF_CMAB_JAX_CACHE=str(tmp_path / "elsewhere")),
    )
    assert moved.strip() == str(tmp_path / "elsewhere")


def test_a_corrupt_cache_entry_is_skipped_not_fatal(tmp_path):
    """Every entry of a filled cache overwritten with garbage: the same function still compiles and runs."""
    env = dict(os.environ, JAX_ENABLE_X64="1")
    folder = tmp_path / "jax"
    _run(CACHE_SCRIPT.format(folder=str(folder)), env)
    for path in (p for p in folder.rglob("*") if p.is_file()):
        path.write_bytes(b"not an XLA executable")
    again = _run(CACHE_SCRIPT.format(folder=str(folder)), env)
    assert "VALUE" in again


def test_policies_are_pytrees_of_their_numeric_hyperparameters():
    assert jax.tree.leaves(make_policy("egreedy", epsilon=0.2)) == [0.2]
    assert jax.tree.leaves(make_policy("ucb", c=0.5)) == [0.5]
    assert jax.tree.leaves(make_policy("softmax", tau=0.3)) == [0.3]
    aif = make_policy("aif", gamma=12.0, method="mc", n_samples=64)
    assert jax.tree.leaves(aif) == [12.0]
    back = jax.tree.unflatten(jax.tree.structure(aif), [7.0])
    assert (back.gamma, back.method, back.n_samples) == (7.0, "mc", 64)
    assert jax.tree.leaves(make_policy("ts")) == [] and jax.tree.leaves(make_policy("oracle")) == []
    with pytest.raises(ValueError, match="epsilon must be in"):
        make_policy("egreedy", epsilon=1.5)  # the checks still run when a policy is made


SWEEP_SCRIPT = """
import json, os
from inference.compilation_cache import enable_compilation_cache
enable_compilation_cache(os.environ["CACHE"], min_compile_seconds=0)
from bandits import make_policy, synthetic_instance
from evaluation import ExperimentConfig, run_experiment
from evaluation.scenarios import get_scenario
instance = synthetic_instance(5, n_arms=3, n_features=2, n_pixels=40)
prefs, targets = get_scenario("stationary").schedule(instance, 12)
config = ExperimentConfig(n_runs=8, n_steps=12, seed=4)
out = {}
cells = (("egreedy", {"epsilon": 0.05}), ("egreedy", {"epsilon": 0.9}), ("softmax", {"tau": 0.05}), ("softmax", {"tau": 5.0}))
for name, params in cells:
    _, res = run_experiment(instance, {name: make_policy(name, **params)}, prefs, targets, config, progress=False)
    entries = sum(len(files) for _, _, files in os.walk(os.environ["CACHE"]))
    out.setdefault(name, []).append({"entries": entries, "choices": res[name].choice.tolist()})
print("RESULT", json.dumps(out))
"""


def test_a_second_sweep_cell_with_other_hyperparameters_compiles_nothing(tmp_path):
    """Cells that differ only in epsilon (or tau) share one compiled loop, and each still uses its own value."""
    env = dict(os.environ, JAX_ENABLE_X64="1", CACHE=str(tmp_path / "jax"))
    result = json.loads(_run(SWEEP_SCRIPT, env).split("RESULT", 1)[1])
    for name in ("egreedy", "softmax"):
        first, second = result[name]
        assert second["entries"] == first["entries"], f"{name}: the second cell compiled something"
        assert first["choices"] != second["choices"], f"{name}: the second cell's hyperparameter was not used"
    assert result["softmax"][0]["entries"] > result["egreedy"][1]["entries"]  # another policy compiles its own loop


def _experiment(seed: int, n_steps: int, scenario: str):
    from bandits import synthetic_instance
    from evaluation import ExperimentConfig, run_experiment
    from evaluation.scenarios import get_scenario

    instance = synthetic_instance(seed, n_arms=3, n_features=2, n_pixels=40)
    prefs, targets = get_scenario(scenario).schedule(instance, n_steps)
    policies = {"aif": make_policy("aif", gamma=8.0), "bayes-ucb": make_policy("bayes-ucb", c=1.0), "ts": make_policy("ts")}
    config = ExperimentConfig(n_runs=4, n_steps=n_steps, seed=seed)
    return run_experiment(instance, policies, prefs, targets, config, progress=False)[1]


def test_experiments_that_differ_in_horizon_instance_and_seed_share_one_compiled_loop():
    """The in-process memory of compiled loops (evaluation.compiled_programs): a 30-step dynamic experiment on another
    instance after a 20-step stationary one compiles nothing, and its decisions are those it makes alone (Bayes-UCB's
    quantile level reads the horizon, so a horizon compiled in as a constant would show here)."""
    import numpy as np

    from evaluation import compiled_programs

    compiled_programs.clear()
    first = _experiment(5, 20, "stationary")
    assert all(r.compile_seconds > 0 for r in first.values())
    held = compiled_programs.counts()
    assert held == {"programs": 3, "arm_beliefs": 1}
    shared = _experiment(6, 30, "dynamic")
    assert compiled_programs.counts() == held
    assert all(r.compile_seconds == 0 for r in shared.values())
    compiled_programs.clear()
    alone = _experiment(6, 30, "dynamic")
    assert all(r.compile_seconds > 0 for r in alone.values())
    for name in alone:
        np.testing.assert_array_equal(shared[name].choice, alone[name].choice)
        np.testing.assert_allclose(shared[name].info.efe, alone[name].info.efe, rtol=1e-12, atol=1e-12)
    assert not np.array_equal(first["aif"].choice[:, :20], alone["aif"].choice[:, :20])  # other draws, other choices


def test_the_cli_parses_and_lists_scenarios_without_importing_jax():
    """``aif-cmab --help``, ``aif-cmab models`` and argument errors are answered before JAX, NumPyro or xarray load."""
    out = _run(
        "import sys\n"
        "from evaluation.cli import build_parser\n"
        "build_parser().format_help()\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('jax', 'numpyro', 'xarray', 'numpy')))\n"
    )
    assert out.strip() == "[]"
    bad = subprocess.run([sys.executable, "-m", "evaluation.cli", "run", "--runs", "many"], capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "invalid int value" in bad.stderr
    for argv, code in (
        (["run", "--runs", "0"], 2),
        (["run", "--backend", "hmc"], 2),
        (["run", "--model", "softmax"], 2),
        (["run", "--efe", "MC"], 2),
        (["run", "--policies", "aif,thompson"], 2),
        (["run", "--mode", "labels"], 2),
        (["run", "--seed", "-1"], 2),
        (["run", "--instance", "nowhere.nc"], 2),
        (["analyze-efe", "--model", "softmax"], 2),
        (["analyze-efe", "--backends", "hmc"], 2),
        (["analyze-efe", "--runs", "0"], 2),
        (["analyze-efe", "--state-steps", "0,5"], 2),
        (["analyze-efe", "--approximations", "laplace,MC"], 2),
        (["bench", "--backends", "hmc"], 2),
        (["trials", "--runs", "1"], 2),
        (["plot", "nowhere.nc"], 2),
        (["report", "nowhere"], 2),
        (["sweep", "nowhere.toml", "--out", "nowhere"], 2),
        (["instance", "plot", "nowhere.nc", "--out", "nowhere"], 2),
        (["models"], 0),
    ):
        out = _run(f"import sys\nfrom evaluation.cli import main\ncode = main({argv!r})\nprint(code, 'jax' in sys.modules)\n")
        assert out.strip().endswith(f"{code} False"), (argv, out)


def test_scenario_default_policies_are_the_registered_ones():
    """The scenarios' default policy names (kept JAX-free for the CLI) are the policy registry's."""
    from evaluation.scenarios import DEFAULT_POLICIES

    assert DEFAULT_POLICIES == tuple(POLICIES)
