"""(i) What a newcomer waits for: ``make run``'s parts, ``analyze-efe --quick`` and ``make test``, cold.

Each step runs as a new process of the command line with empty caches (a
fresh ``$AIF_CMAB_CACHE``: no default instance, no persistent compilations),
as on a fresh clone with a ready virtual environment; a step's time is its
process's wall time, imports included. ``make test``'s row (optional: it
takes many minutes) runs the README's test command in a fresh ``git clone``
of the repository. The steps of ``make run`` are those of the Makefile's
``run`` recipe (a test keeps them equal). The installation of the virtual
environment is not timed here: it depends on the network and pip's cache,
and the README gives its measured time.
"""

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

#: Wall-time targets in seconds of the newcomer's three waits (the newcomer issue's).
NEWCOMER_TARGETS = {"make run": 300.0, "analyze-efe --quick": 120.0, "make test": 360.0}

#: The README's test command (``make test`` without the venv step).
TEST_COMMAND = ("-m", "pytest", "-n", "2", "--dist", "loadscope", "--no-loadscope-reorder", "-q", "-p", "no:cacheprovider")


def make_run_steps(results: str, runs: int = 100, trial_runs: int = 20) -> list[tuple[str, list[str]]]:
    """``make run``'s commands, in the Makefile's order, as (name, aif-cmab arguments)."""
    return [
        ("instance", ["instance", "plot", "cuprite", "--out", f"{results}/instance"]),
        ("run stationary", ["run", "--scenario", "stationary", "--runs", str(runs), "--out", f"{results}/stationary.nc"]),
        ("plot stationary", ["plot", f"{results}/stationary.nc", "--out", f"{results}/stationary.png"]),
        ("run dynamic", ["run", "--scenario", "dynamic", "--runs", str(runs), "--out", f"{results}/dynamic.nc"]),
        ("plot dynamic", ["plot", f"{results}/dynamic.nc", "--out", f"{results}/dynamic.png"]),
        ("trials", ["trials", "--runs", str(trial_runs), "--out", f"{results}/trials.nc"]),
        ("report", ["report", results]),
    ]


def _timed(argv: list[str], *, env: dict, cwd, log) -> float:
    """Wall seconds of one process; its output goes to ``log``; a failure raises with the command."""
    t0 = time.perf_counter()
    done = subprocess.run(argv, env=env, cwd=cwd, stdout=log, stderr=subprocess.STDOUT)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(argv[2:])} failed with status {done.returncode}; its output is in {log.name}")
    return seconds


def bench_newcomer(
    *, runs: int = 100, trial_runs: int = 20, tests: bool = False, repo=None, steps=None, workdir=None, progress: bool = False
) -> dict:
    """Time the newcomer's waits in new processes with empty caches.

    Parameters
    ----------
    runs, trial_runs : int
        ``make run``'s ``RUNS`` and ``TRIAL_RUNS`` (the defaults are the Makefile's).
    tests : bool
        Also time the README's test command in a fresh clone of ``repo``.
    repo : path, optional
        The git repository to clone for ``make test`` (default: this package's checkout).
    steps : list of (name, group, arguments), optional
        Instead of the default steps (``make run``'s, then ``analyze-efe --quick``); for tests.
    workdir : path, optional
        Where the results, caches and logs go (default: a new temporary folder, kept).

    Returns
    -------
    dict
        ``steps``: ``{name: {"group", "seconds"}}``; ``groups``: ``{group: seconds}``; ``workdir``.
    """
    work = Path(workdir) if workdir is not None else Path(tempfile.mkdtemp(prefix="aif-cmab-newcomer-"))
    work.mkdir(parents=True, exist_ok=True)
    env = {k: v for k, v in os.environ.items() if k != "AIF_CMAB_JAX_CACHE"}
    env["AIF_CMAB_CACHE"] = str(work / "cache")  # empty: no default instance, no compilations
    results = str(work / "results")
    custom = steps is not None
    if steps is None:
        steps = [(name, "make run", argv) for name, argv in make_run_steps(results, runs, trial_runs)]
        steps.append(("analyze-efe --quick", "analyze-efe --quick", ["analyze-efe", "--quick", "--quiet", "--out", f"{results}/efe"]))
    out = {"steps": {}, "groups": {}, "workdir": str(work), "runs": runs, "trial_runs": trial_runs, "custom_steps": custom}
    with open(work / "newcomer.log", "w") as log:
        for name, group, argv in steps:
            if progress:
                print(f"newcomer bench: {name} ...", file=sys.stderr, flush=True)
            seconds = _timed([sys.executable, "-m", "evaluation.cli", *argv], env=env, cwd=work, log=log)
            out["steps"][name] = {"group": group, "seconds": seconds}
            out["groups"][group] = out["groups"].get(group, 0.0) + seconds
        if tests:
            root = Path(repo) if repo is not None else Path(__file__).resolve().parent.parent
            clone = work / "clone"
            subprocess.run(["git", "clone", "-q", str(root), str(clone)], check=True)
            if progress:
                print("newcomer bench: make test (the README's test command in a fresh clone) ...", file=sys.stderr, flush=True)
            env_tests = dict(env, AIF_CMAB_CACHE=str(work / "cache-tests"))
            seconds = _timed([sys.executable, *TEST_COMMAND], env=env_tests, cwd=clone, log=log)
            out["steps"]["make test"] = {"group": "make test", "seconds": seconds}
            out["groups"]["make test"] = seconds
    return out


def format_newcomer(result: dict) -> list[tuple[str, str, str]]:
    """Rows (benchmark, measured, target) of (i): each step, then each group against its target."""
    from evaluation.bench import verdict

    rows = []
    for name, step in result["steps"].items():
        if step["group"] != name:
            rows.append((f"(i) {step['group']}: {name}, cold", f"{step['seconds']:.1f} s", ""))
    for group, seconds in result["groups"].items():
        target = NEWCOMER_TARGETS.get(group)
        size = f" ({result['runs']} runs, trials {result['trial_runs']})" if group == "make run" else ""
        note = "" if target is None else f"<= {target:g} s: {verdict(seconds, target)}"
        if result.get("custom_steps"):
            note = "no verdict: not the newcomer's steps"
        elif group == "make run" and (result["runs"], result["trial_runs"]) != (100, 20):
            note = f"<= {target:g} s at 100 runs and 20 trial runs only"
        rows.append((f"(i) {group}{size}, cold, wall", f"{seconds:.1f} s", note))
    return rows
