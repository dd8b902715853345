"""The aif-cmab command line: help, a tiny run and plot, and one-line errors for bad input."""

import subprocess
import sys

import pytest
import xarray as xr

from evaluation.cli import main


def test_help_explains_every_command():
    out = subprocess.run([sys.executable, "-m", "evaluation.cli", "--help"], capture_output=True, text=True, check=True)
    assert "active inference" in out.stdout and "run" in out.stdout and "plot" in out.stdout
    out = subprocess.run([sys.executable, "-m", "evaluation.cli", "run", "--help"], capture_output=True, text=True, check=True)
    for flag in ("--scenario", "--runs", "--steps", "--policies", "--mode", "--seed", "--out"):
        assert flag in out.stdout


def test_run_with_a_batch_backend_and_an_efe_approximation(tmp_path, capsys):
    nc = tmp_path / "r.nc"
    argv = [
        "run",
        "--runs",
        "2",
        "--steps",
        "4",
        "--policies",
        "aif",
        "--instance",
        "gaussian",
        "--backend",
        "laplace-batch",
        "--backend-option",
        "max_iter=30",
        "--efe",
        "unscented",
        "--out",
        str(nc),
        "--quiet",
    ]
    assert main(argv) == 0
    ds = xr.open_dataset(nc)
    assert "backend_newton_iterations" in ds and "unscented" in ds.attrs["policy_params"]
    out = subprocess.run([sys.executable, "-m", "evaluation.cli", "analyze-efe", "--help"], capture_output=True, text=True, check=True)
    for flag in ("--backends", "--approximations", "--state-steps", "--regret-runs", "--quick"):
        assert flag in out.stdout


def test_run_then_plot(tmp_path, capsys):
    nc = tmp_path / "r.nc"
    assert (
        main(
            [
                "run",
                "--scenario",
                "dynamic",
                "--runs",
                "2",
                "--steps",
                "6",
                "--policies",
                "ucb,ucb (running),oracle",
                "--instance",
                "gaussian",
                "--out",
                str(nc),
                "--quiet",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "realised (paper)" in out and "site (eq. 2)" in out
    ds = xr.open_dataset(nc)
    assert ds.sizes["step"] == 6 and list(ds["policy"].values) == ["ucb", "ucb (running)", "oracle"]
    row = next(line for line in out.splitlines() if line.strip().startswith("ucb (running)"))
    realized = ds["realized_regret"].sel(policy="ucb (running)").isel(step=-1).values
    site = ds["site_regret"].sel(policy="ucb (running)").isel(step=-1).values
    assert f"{realized.mean():.2f} ± {realized.std(ddof=1):6.2f}" in row and f"{site.mean():.2f}" in row
    for regret in ("realized", "site", "pseudo"):
        png = tmp_path / f"r-{regret}.png"
        assert main(["plot", str(nc), "--regret", regret, "--out", str(png)]) == 0
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--policies", "aif,greedy"], "unknown policy 'greedy'"),
        (["run", "--scenario", "chaotic"], "unknown scenario 'chaotic'"),
        (["run", "--mode", "truth"], "unknown outcome mode 'truth'"),
        (["run", "--runs", "0"], "--runs must be positive"),
        (["run", "--steps", "-1"], "--steps must be positive"),
        (["run", "--backend", "hmc"], "unknown back-end 'hmc'"),
        (["run", "--efe", "exact"], "unknown EFE approximation 'exact'"),
        (["run", "--backend-option", "num_samples"], "KEY=VALUE"),
        (
            ["run", "--backend", "nuts", "--backend-option", "steps=3", "--instance", "gaussian", "--runs", "1", "--steps", "2"],
            "bad option(s) steps for back-end 'nuts'; it takes num_warmup",
        ),
        (["analyze-efe", "--backends", "hmc"], "unknown back-end 'hmc'"),
        (["analyze-efe", "--state-steps", "a,b"], "--state-steps must be comma-separated integers"),
        # a name given twice was compared twice and failed after the work ("x and y must be the same size")
        (["analyze-efe", "--backends", "laplace,nuts,laplace"], "--backends lists laplace twice"),
        (["analyze-efe", "--approximations", "mc,laplace,mc"], "--approximations lists mc twice"),
        (["analyze-efe", "--state-steps", "3,10,3"], "--state-steps lists 3 twice"),
        (["bench", "--backends", "smc,laplace,smc"], "--backends lists smc twice"),
        (["run", "--model-option", "prior_var=abc"], "prior_var is the prior's own argument, not a model option"),
        (["analyze-efe", "--model-option", "prior_mean=1"], "prior_mean is the prior's own argument, not a model option"),
        (["plot", "missing.nc"], "no such results file"),
        (["run", "--instance", "missing.nc"], "no such instance file"),
        (["instance", "build", "missing.nc", "--out", "i.nc"], "no such scene file"),
        (
            ["instance", "build", "missing.nc", "--targets", "kaolinite,gold", "--out", "i.nc"],
            "target 'gold' is not a label of the scene; labels are alunite, kaolinite",
        ),
        (
            ["instance", "build", "missing.nc", "--sites", "3", "--out", "i.nc"],
            "4 targets (pyrophyllite, kaolinite, mica, smectite) for --sites 3",
        ),
        (["run", "--policies", "egreedy (stale)"], "unknown policy 'egreedy (stale)'"),
        (["scene", "load-envi", "missing.hdr", "--labels", "l.hdr", "--out", "s.nc"], "no such ENVI header"),
        (["scene", "synth", "--shape", "10", "10", "--out", "s.nc"], "at least 20 x 20"),
    ],
)
def test_bad_input_is_one_line_without_traceback(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.slow
def test_scene_to_instance_to_run(tmp_path, capsys):
    scene, inst = tmp_path / "scene.nc", tmp_path / "inst.nc"
    assert main(["scene", "synth", "--shape", "260", "300", "--seed", "2", "--out", str(scene), "--quiet"]) == 0
    assert "260 x 300 pixels x 97 bands" in capsys.readouterr().out
    assert main(["instance", "build", str(scene), "--windows", "0,0;0,150", "--site-size", "120", "100", "--out", str(inst)]) == 0
    out = capsys.readouterr().out
    assert "2 sites" in out and "test accuracy per site" in out
    assert (
        main(
            [
                "run",
                "--instance",
                str(inst),
                "--runs",
                "2",
                "--steps",
                "4",
                "--policies",
                "ts,oracle",
                "--out",
                str(tmp_path / "r.nc"),
                "--quiet",
            ]
        )
        == 0
    )
    assert xr.open_dataset(tmp_path / "r.nc").sizes["arm"] == 2
    assert main(["instance", "plot", str(inst), "--out", str(tmp_path / "figs")]) == 0
    assert main(["scene", "plot", str(scene), "--instance", str(inst), "--out", str(tmp_path / "figs")]) == 0
    for name in ("explained_variance", "confusion_matrices", "bias_histograms", "false_colour", "class_map", "class_spectra"):
        assert (tmp_path / "figs" / f"{name}.png").read_bytes()[:4] == b"\x89PNG"
    # overlapping windows and a cluster map without the scene's labels give one-line errors
    assert main(["instance", "build", str(scene), "--windows", "0,0;50,50", "--site-size", "120", "100", "--out", str(inst)]) == 2
    assert "overlap" in capsys.readouterr().err
    (tmp_path / "c.csv").write_text("fine_label,class\nkaolinite,kaolinite\n")
    assert main(["instance", "build", str(scene), "--cluster-map", str(tmp_path / "c.csv"), "--out", str(inst)]) == 2
    assert "the cluster map misses" in capsys.readouterr().err


def test_backend_options_parse_numbers_booleans_and_none():
    from evaluation.cli.common import parse_options

    pairs = ["num_particles=256", "target_accept_prob=0.8", "contrast=False", "dense_metric=true", "metric=none", "guide=normal"]
    parsed = parse_options(pairs)
    expected = {"num_particles": 256, "target_accept_prob": 0.8, "contrast": False, "dense_metric": True, "metric": None}
    assert parsed == {**expected, "guide": "normal"}
    assert isinstance(parsed["num_particles"], int) and parsed["contrast"] is False
    with pytest.raises(ValueError, match="--backend-option must be KEY=VALUE, got 'contrast'"):
        parse_options(["contrast"])


@pytest.mark.parametrize(
    "extra, backends, approximations",
    [
        ([], ("laplace", "nuts"), ("laplace", "mc")),
        (["--backends", "vi", "--approximations", "probit"], ("vi",), ("probit",)),
        (["--model", "dirichlet_arm"], ("laplace-batch", "nuts"), ("laplace", "mc")),
    ],
)
def test_analyze_efe_quick_runs_the_papers_and_the_reference_pair_unless_told(tmp_path, monkeypatch, extra, backends, approximations):
    import evaluation.efe_analysis as efe_analysis
    from evaluation.cli import main

    seen = {}

    def capture(instance, config, **kwargs):
        seen["config"] = config
        raise ValueError("captured")

    monkeypatch.setattr(efe_analysis, "analyze_efe", capture)
    assert main(["analyze-efe", "--quick", "--instance", "gaussian", "--quiet", "--out", str(tmp_path / "efe"), *extra]) == 2
    config = seen["config"]
    assert (config.backends, config.approximations) == (backends, approximations)
    assert (config.n_runs, config.state_steps, config.regret_runs, config.regret_steps) == (1, (3, 10), 2, 6)


def test_a_command_runs_again_with_a_fixed_hash_seed_unless_one_is_given(monkeypatch):
    """Without PYTHONHASHSEED the command re-executes itself with it (same arguments); a given seed is kept."""
    import os

    cli_main = __import__("importlib").import_module("evaluation.cli.main")  # the module (the package exports the function)

    calls = []
    monkeypatch.setattr(os, "execv", lambda exe, args: calls.append((exe, args)))
    monkeypatch.setattr(sys, "argv", ["aif-cmab", "run", "--runs", "3"])
    monkeypatch.delenv("PYTHONHASHSEED", raising=False)
    cli_main._run_with_fixed_hash_seed()
    assert calls == [(sys.executable, [sys.executable, "-m", "evaluation.cli", "run", "--runs", "3"])]
    assert os.environ["PYTHONHASHSEED"] == cli_main.HASH_SEED
    monkeypatch.setenv("PYTHONHASHSEED", "7")
    cli_main._run_with_fixed_hash_seed()
    assert len(calls) == 1 and os.environ["PYTHONHASHSEED"] == "7"


#: Traces the vi back-end's update and prints the digest of its program (run here and in a second process).
SVI_PROGRAM_DIGEST = """
import hashlib, jax, jax.numpy as jnp
jax.config.update('jax_enable_x64', True)
from inference.arms import arm_beliefs
arms = arm_beliefs('vi', n_arms=2, n_features=2, n_labels=3, capacity=16, model='dirichlet_arm', num_steps=2)
state = arms.init(jax.random.PRNGKey(0))
digest = hashlib.sha1(arms.update.lower(jax.random.PRNGKey(1), state, 0, jnp.ones(2), 1).as_text().encode()).hexdigest()
if __name__ == '__main__':
    print(digest, end='')
"""


def test_the_seed_makes_the_svi_program_the_same_in_every_process():
    """The reason for the seed: another process with the same seed traces the vi back-end's update to the
    same program (with Python's random seeds they differed: NumPyro's Trace_ELBO sums its sites in set order)."""
    import os

    def in_a_process():
        env = {**os.environ, "PYTHONHASHSEED": "0"}
        return subprocess.run([sys.executable, "-c", SVI_PROGRAM_DIGEST], env=env, capture_output=True, text=True, check=True).stdout

    if sys.flags.hash_randomization == 0:  # this process's seed is 0 (an xdist worker of the suite: tests/conftest.py)
        here = {"__name__": "here"}
        exec(SVI_PROGRAM_DIGEST, here)
        first = here["digest"]
    else:  # a process started with a random seed: compare two new ones
        first = in_a_process()
    assert in_a_process() == first
