"""Sweeps: identical on a real LocalCluster, survive a killed worker, resume, recompute corrupt cells, refuse bad specs."""

import os
import signal
import threading
import time

import numpy as np
import pytest
import xarray as xr

from evaluation.sweep import cell_hash, cell_path, combine, expand, load_spec, run_sweep
from helpers import ROOT

SPEC = """
name = "tiny"
retries = 1
[base]
instance = "gaussian"
n_runs = 2
n_steps = 8
[[grid]]
scenario = ["stationary", "dynamic"]
policy = ["egreedy"]
epsilon = [0.1, 0.3]
"""


@pytest.fixture()
def spec(tmp_path):
    path = tmp_path / "spec.toml"
    path.write_text(SPEC)
    return load_spec(path)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The sweep run in-process, once."""
    path = tmp_path_factory.mktemp("ref") / "spec.toml"
    path.write_text(SPEC)
    out = path.parent / "out"
    summary = run_sweep(load_spec(path), out, progress=False)
    assert len(summary["done"]) == 4 and not summary["failed"]
    return out


def _choices(folder):
    out = {}
    for path in sorted(folder.glob("cell-*.nc")):
        with xr.open_dataset(path) as ds:
            out[path.name] = ds["choice"].values.copy()
    return out


def _assert_same_cells(a, b):
    ca, cb = _choices(a), _choices(b)
    assert sorted(ca) == sorted(cb) and len(ca) == 4
    for name in ca:
        np.testing.assert_array_equal(ca[name], cb[name])


@pytest.mark.slow
def test_local_cluster_gives_the_in_process_results(spec, reference, tmp_path):
    summary = run_sweep(spec, tmp_path / "dask", workers=2, progress=False)
    assert len(summary["done"]) == 4 and not summary["failed"]
    _assert_same_cells(reference, tmp_path / "dask")


@pytest.mark.slow
def test_a_killed_worker_loses_nothing(spec, reference, tmp_path):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, Client(cluster) as client:
        pids = client.run(os.getpid)
        result = {}
        thread = threading.Thread(
            target=lambda: result.update(run_sweep(spec, tmp_path / "kill", scheduler=cluster.scheduler_address, progress=False))
        )
        thread.start()
        deadline = time.time() + 120
        victim = None
        while victim is None and time.time() < deadline:
            busy = [w for w, tasks in client.processing().items() if tasks]
            victim = busy[0] if busy else None
            time.sleep(0.2)
        assert victim is not None, "no task started"
        os.kill(pids[victim], signal.SIGKILL)
        thread.join(timeout=300)
    assert not thread.is_alive() and not result["failed"] and len(result["done"]) == 4
    _assert_same_cells(reference, tmp_path / "kill")


def test_resume_and_corrupt_cells(spec, reference, tmp_path):
    out = tmp_path / "resume"
    out.mkdir()
    cells = expand(spec)
    for path in reference.glob("*"):  # a sweep "interrupted" after all cells but two
        if path.name not in (cell_path(out, cells[0]).name, cell_path(out, cells[1]).name):
            (out / path.name).write_bytes(path.read_bytes())
    untouched = {p.name: p.stat().st_mtime_ns for p in out.glob("cell-*.nc")}
    cell_path(out, cells[1]).write_bytes(b"CDF\x01 truncated")  # a partial file from a dead writer
    summary = run_sweep(spec, out, progress=False)
    assert sorted(summary["done"]) == sorted([cell_hash(cells[0]), cell_hash(cells[1])])
    assert len(summary["skipped"]) == 2
    assert {p: out.joinpath(p).stat().st_mtime_ns for p in untouched} == untouched
    _assert_same_cells(reference, out)
    tree = combine(out)
    assert dict(tree["block0"].dataset.sizes)["epsilon"] == 2 and tree["block0"].dataset.sizes["scenario"] == 2
    files = sorted(out.glob("cell-*.nc"))
    mf = xr.open_mfdataset(files, combine="by_coords", combine_attrs="drop_conflicts", join="outer")
    np.testing.assert_array_equal(
        mf["choice"].sel(scenario="dynamic", epsilon=0.3).values,
        tree["block0"].dataset["choice"].sel(scenario="dynamic", epsilon=0.3).values,
    )
    mf.close()


def test_a_failing_cell_is_recorded_and_the_others_finish(tmp_path):
    path = tmp_path / "spec.toml"
    bad = tmp_path / "broken.nc"
    bad.write_bytes(b"not netCDF")  # exists, so the spec is accepted; fails when the cell runs
    path.write_text(
        SPEC.replace('instance = "gaussian"', "").replace("epsilon = [0.1, 0.3]", f'epsilon = [0.1]\ninstance = ["gaussian", "{bad}"]')
    )
    summary = run_sweep(load_spec(path), tmp_path / "out", progress=False)
    assert len(summary["done"]) == 2 and len(summary["failed"]) == 2
    failures = list((tmp_path / "out").glob("failed-*.json"))
    assert len(failures) == 2 and "is not a readable instance file" in failures[0].read_text()


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "epsilon = [0.1, 0.3]\nbeta = [1]"), "unknown parameter 'beta'"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "gamma = [1.0]"), "policy egreedy has no hyperparameter 'gamma'"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "epsilon = []"), "must be a non-empty list"),
        (lambda t: t.split("[[grid]]")[0], "the grid is empty"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "epsilon = [0.1, 1.5]"), "epsilon must be in \\[0, 1\\], got 1.5"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", 'statistics = ["target", "stale"]'), "policy egreedy: statistics must be one of"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", 'backend = ["laplace", "foo"]'), "cell 2 .*unknown back-end 'foo'"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "n_runs = [0]"), "n_runs must be a positive integer"),
        (lambda t: t.replace("epsilon = [0.1, 0.3]", 'instance = ["nowhere.nc"]'), "no such instance file: nowhere.nc"),
        # a repeated value wrote one file and counted two cells; retries = -1 ran no cell and reported nothing
        (lambda t: t.replace("epsilon = [0.1, 0.3]", "epsilon = [0.1, 0.3, 0.1]"), "cell 3 .*epsilon=0.1.* is cell 1's run again"),
        (lambda t: t + '[[grid]]\nscenario = ["dynamic"]\npolicy = ["egreedy"]\nepsilon = [0.3]\n', "cell 5 .* is cell 4's run again"),
        (lambda t: t.replace("retries = 1", "retries = -1"), "retries must be an integer >= 0, got -1"),
        (lambda t: t.replace("retries = 1", "retries = 1.5"), "retries must be an integer >= 0, got 1.5"),
    ],
)
def test_bad_specs_are_refused(tmp_path, edit, message):
    path = tmp_path / "spec.toml"
    path.write_text(edit(SPEC))
    with pytest.raises(ValueError, match=message):
        load_spec(path)


def test_unreachable_scheduler_and_foreign_folder(spec, reference, tmp_path):
    with pytest.raises(ValueError, match="cannot reach the Dask scheduler"):
        run_sweep(spec, tmp_path / "x", scheduler="tcp://127.0.0.1:9", timeout=1, progress=False)
    other = dict(spec, grid=[{"scenario": ["stationary"], "policy": ["ucb"]}])
    with pytest.raises(ValueError, match="holds files of another sweep"):
        run_sweep(other, reference, progress=False)


def test_the_example_spec_is_the_papers_grid():

    spec = load_spec(ROOT / "evaluation" / "sweep_specs" / "initial_trials.toml")
    cells = expand(spec)
    assert len(cells) == 24 + 6 + 4 + 3
    assert {c["policy"] for c in cells} == {"egreedy", "softmax", "ucb", "aif", "bayes-ucb", "ids"}
    running = [c for c in cells if c.get("statistics") == "running"]
    assert {c["policy"] for c in running} == {"egreedy", "softmax", "ucb"} and {c["scenario"] for c in running} == {"dynamic"}
