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


def test_run_then_plot(tmp_path, capsys):
    nc = tmp_path / "r.nc"
    assert main(["run", "--scenario", "dynamic", "--runs", "2", "--steps", "6", "--policies", "ucb,oracle", "--out", str(nc), "--quiet"]) == 0
    assert "final cumulative pseudo-regret" in capsys.readouterr().out
    assert xr.open_dataset(nc).sizes["step"] == 6
    png = tmp_path / "r.png"
    assert main(["plot", str(nc), "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--policies", "aif,greedy"], "unknown policy 'greedy'"),
        (["run", "--scenario", "chaotic"], "unknown scenario 'chaotic'"),
        (["run", "--mode", "truth"], "unknown mode 'truth'"),
        (["run", "--runs", "0"], "--runs must be positive"),
        (["run", "--steps", "-1"], "--steps must be positive"),
        (["run", "--backend", "hmc"], "unknown back-end 'hmc'"),
        (["plot", "missing.nc"], "no such results file"),
    ],
)
def test_bad_input_is_one_line_without_traceback(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
