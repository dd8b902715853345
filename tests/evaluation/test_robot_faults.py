"""A robot's faults (issue: no silent result, no lost file): non-regular output targets, numerical health,
sizes against the machine, no coercion, and a property-based fuzz of the Agent's decide/observe/save/load cycle.

Every case ends in one of two ways: the call does what it says with finite results, or it raises one
``ValueError`` (``OSError`` for a failing disk) naming the problem, with nothing changed or lost.
"""

import errno
import os
import socket

import jax
import numpy as np
import pytest
import xarray as xr
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bandits.agent import Agent
from bandits.files import check_output_path, save_figure, write_json, write_text
from bandits.netcdf import write_netcdf
from bandits.policies import UCB, ActiveInference, BayesUCB, Boltzmann
from bandits.preferences import target_preference
from evaluation.runner import ExperimentConfig

LABELS = ["a", "b", "c"]


def _writers(tmp_path):
    """name -> function(path) that writes a file of each kind the project writes."""
    import matplotlib.pyplot as plt

    def figure(path):
        fig = plt.figure()
        try:
            save_figure(fig, path)
        finally:
            plt.close(fig)

    def agent(path):
        Agent(3, 2, LABELS, compilation_cache=False).save(path)

    return {
        "text": lambda p: write_text(p, "x"),
        "json": lambda p: write_json(p, {"a": 1}),
        "netcdf": lambda p: write_netcdf(xr.Dataset({"v": ("i", [1.0])}), p),
        "figure": figure,
        "agent": agent,
    }


WRITERS = ["text", "json", "netcdf", "figure", "agent"]


def _target(kind, tmp_path):
    """A path of ``kind`` that no writer may replace."""
    path = tmp_path / ("target-" + kind.replace("/", "_").replace(" ", "-"))
    if kind == "link to /dev/null":
        os.symlink("/dev/null", path)  # were it replaced, only the link would go, never /dev/null itself
    elif kind == "fifo":
        os.mkfifo(path)
    elif kind == "socket":
        sock = socket.socket(socket.AF_UNIX)
        sock.bind(str(path))
        sock.close()
    elif kind == "folder":
        path.mkdir()
    elif kind == "dangling link":
        os.symlink(tmp_path / "nowhere", path)
    return path


@pytest.mark.parametrize("kind", ["link to /dev/null", "fifo", "socket", "folder", "dangling link"])
@pytest.mark.parametrize("writer", WRITERS)
def test_no_writer_replaces_what_is_not_a_regular_file(tmp_path, writer, kind):
    path = _target(kind, tmp_path)
    before = os.lstat(path)
    with pytest.raises(ValueError, match="exists and is|symbolic link to|existing folder"):
        _writers(tmp_path)[writer](path)
    after = os.lstat(path)
    assert (after.st_mode, after.st_ino) == (before.st_mode, before.st_ino)  # the very same thing is there
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


@pytest.mark.parametrize("kind", ["link to /dev/null", "fifo", "folder", "dangling link"])
def test_the_check_before_work_refuses_them_too(tmp_path, kind):
    with pytest.raises(ValueError, match="--out"):
        check_output_path(_target(kind, tmp_path), what="--out")


@pytest.mark.parametrize("writer", WRITERS)
def test_a_symlink_to_a_file_is_followed_and_kept(tmp_path, writer):
    real = tmp_path / "real"
    real.write_text("old")
    link = tmp_path / "link"
    os.symlink(real, link)
    _writers(tmp_path)[writer](link)
    assert link.is_symlink() and os.path.realpath(link) == str(real) and real.read_bytes() != b"old"


@pytest.mark.parametrize(
    "code, message", [(errno.ENOSPC, "no space left"), (errno.EACCES, "Permission denied"), (errno.EROFS, "Read-only")]
)
@pytest.mark.parametrize("writer", WRITERS)
def test_a_failing_disk_is_one_line_and_keeps_the_old_file(tmp_path, monkeypatch, writer, code, message):
    path = tmp_path / "out"
    path.write_bytes(b"old")
    real_replace = os.replace

    def failing(src, dst):
        if str(dst) == str(path):
            raise OSError(code, os.strerror(code))
        return real_replace(src, dst)

    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match=message) as info:
        _writers(tmp_path)[writer](path)
    assert str(path) in str(info.value) and "previous file is kept" in str(info.value)
    assert path.read_bytes() == b"old" and not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]


def test_a_folder_that_takes_no_new_file_is_refused_before_work(tmp_path, monkeypatch):
    import tempfile

    def refuse(*args, **kwargs):
        raise OSError(errno.EDQUOT, os.strerror(errno.EDQUOT))

    monkeypatch.setattr(tempfile, "mkstemp", refuse)
    with pytest.raises(ValueError, match="does not take a new file"):
        check_output_path(tmp_path / "r.nc", what="--out")


# --- numerical health ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def agent_with_history():
    agent = Agent(3, 2, LABELS, compilation_cache=False)
    rng = np.random.default_rng(0)
    for t in range(4):
        x = rng.normal(size=(3, 2))
        arm = agent.decide(jax.random.PRNGKey(t), x)
        agent.observe(arm, x[arm], int(rng.integers(3)))
    return agent


def _snapshot(agent):
    return [np.asarray(v).copy() for v in jax.tree.leaves(agent.state)] + [
        agent.counts.copy(),
        agent.reward_sums.copy(),
        len(agent.decisions),
    ]


def _same(a, b):
    return all(np.array_equal(x, y, equal_nan=True) for x, y in zip(a, b))


@pytest.mark.parametrize(
    "key",
    [None, 0, -1, "key", np.zeros(3, np.uint32), np.zeros(2, np.int64), jax.random.split(jax.random.key(0), 2)],
    ids=["none", "seed-0", "seed-minus-1", "string", "uint32-3", "int64-2", "two-typed-keys"],
)
def test_a_key_that_is_not_one_prng_key_is_refused_by_name_and_changes_nothing(agent_with_history, key):
    """A bare seed where a key belongs was JAX's 'invalid PRNG key data' (decide) or an unchecked key (observe)."""
    agent, x = agent_with_history, np.zeros((3, 2))
    before = _snapshot(agent)
    with pytest.raises(ValueError, match="key must be one JAX PRNG key"):
        agent.decide(key, x)
    if key is not None:  # observe's key is optional: None is the agent's own
        with pytest.raises(ValueError, match="key must be one JAX PRNG key"):
            agent.observe(0, x[0], 1, key=key)
    assert _same(before, _snapshot(agent))
    assert agent.decide(jax.random.key(5), x) == agent.decide(jax.random.PRNGKey(5), x)  # both kinds of key are taken


@pytest.mark.parametrize("scale", [1e2, 1e6, 3e7, 1e12, 1e300])
def test_a_glitched_reading_is_refused_or_gives_a_finite_belief(agent_with_history, scale):
    agent = agent_with_history
    before = _snapshot(agent)
    x = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.8]]) * scale
    try:
        agent.observe(1, x[1], 2)
    except ValueError as err:
        assert "non-finite" in str(err) and "unchanged" in str(err)
        assert _same(before, _snapshot(agent))
        return
    leaves = [np.asarray(v) for v in jax.tree.leaves(agent.state) if np.issubdtype(np.asarray(v).dtype, np.floating)]
    assert all(np.all(np.isfinite(v)) for v in leaves)
    # undo for the next case: a fresh agent would cost a compilation
    agent.counts[1] -= 1


@pytest.mark.parametrize("scale", [1e8, 1e300])
def test_a_decision_on_overflowing_contexts_is_refused_never_arm_0(scale):
    agent = Agent(3, 2, LABELS, compilation_cache=False)
    x = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.8]]) * scale
    try:
        arm = agent.decide(jax.random.PRNGKey(0), x)
    except ValueError as err:
        assert "not finite" in str(err) and "largest magnitude" in str(err)
    else:
        assert np.all(np.isfinite(np.asarray(agent.last_info.action_probs))) and 0 <= arm < 3


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: ActiveInference(gamma=float("inf")), "gamma must be positive and finite"),
        (lambda: ActiveInference(gamma=float("nan")), "gamma must be positive and finite"),
        (lambda: ActiveInference(gamma=0.0), "gamma must be positive"),
        (lambda: ActiveInference(gamma=-3.0), "gamma must be positive"),
        (lambda: Boltzmann(tau=float("inf")), "tau must be positive and finite"),
        (lambda: Boltzmann(tau=float("nan")), "tau must be positive and finite"),
        (lambda: UCB(c=float("inf")), "c must be non-negative and finite"),
        (lambda: UCB(c=float("nan")), "c must be non-negative and finite"),
        (lambda: BayesUCB(c=float("inf")), "c must be non-negative and finite"),
        (lambda: Agent(3, 2, LABELS, prior_mean=float("nan"), compilation_cache=False), "prior_mean must be finite"),
        (lambda: Agent(3, 2, LABELS, prior_mean=float("inf"), compilation_cache=False), "prior_mean must be finite"),
        (lambda: Agent(3, 2, LABELS, prior_var=0.0, compilation_cache=False), "prior_var must be positive"),
        (lambda: Agent(3, 2, LABELS, prior_var=-1.0, compilation_cache=False), "prior_var must be positive"),
        (lambda: Agent(3, 2, LABELS, prior_var=float("inf"), compilation_cache=False), "prior_var must be positive and finite"),
        (lambda: Agent(3, 2, LABELS, prior_var=True, compilation_cache=False), "prior_var must be a number"),
        (lambda: ExperimentConfig(prior_mean=float("nan")), "prior_mean must be finite"),
        (lambda: ExperimentConfig(prior_var=float("nan")), "prior_var must be positive"),
        (lambda: ExperimentConfig(prior_var=0.0), "prior_var must be positive"),
    ],
)
def test_hyperparameters_that_the_mathematics_cannot_use_are_refused(make, message):
    with pytest.raises(ValueError, match=message):
        make()


# --- sizes against the machine ------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", ["laplace-batch", "nuts"])
def test_an_agent_too_large_for_the_machine_is_refused_with_its_estimate(backend):
    with pytest.raises(ValueError, match=r"capacity=1000000000 .* needs about .* GiB of memory, more than"):
        Agent(3, 2, LABELS, backend=backend, capacity=10**9, compilation_cache=False)


def test_an_experiment_too_large_for_the_limit_is_refused_before_any_draw(monkeypatch):
    from bandits.instance import synthetic_instance
    from bandits.preferences import StationaryPreference
    from evaluation.runner import run_experiment

    instance = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=3, n_pixels=20)
    preferences, targets = StationaryPreference(2, 3).table(10)
    for runs, limit in ((10**9, None), (1000, "1e6")):
        if limit:
            monkeypatch.setenv("AIF_CMAB_MEMORY_LIMIT", limit)
        with pytest.raises(ValueError, match=f"an experiment of {runs} runs x 10 steps .* needs about"):
            run_experiment(instance, {"ucb": UCB()}, preferences, targets, ExperimentConfig(n_runs=runs, n_steps=10), progress=False)
    monkeypatch.setenv("AIF_CMAB_MEMORY_LIMIT", "lots")
    with pytest.raises(ValueError, match="AIF_CMAB_MEMORY_LIMIT must be a number"):
        run_experiment(instance, {"ucb": UCB()}, preferences, targets, ExperimentConfig(n_runs=2, n_steps=10), progress=False)


# --- no coercion --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("preference", [3.7, 2.0, True, np.float64(1.0), -1, 3, "z", np.array(1.5)])
def test_a_preferred_label_is_an_index_or_a_name_never_a_number_made_one(agent_with_history, preference):
    before = agent_with_history.preference.copy()
    with pytest.raises(ValueError, match="label"):
        agent_with_history.set_preference(preference)
    np.testing.assert_array_equal(agent_with_history.preference, before)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"capacity": 2.9}, "capacity must be a positive integer"),
        ({"capacity": True}, "capacity must be a positive integer"),
        ({"capacity": 0}, "capacity must be a positive integer"),
        ({"n_arms": 2.5}, "n_arms must be"),
        ({"n_arms": 1}, "n_arms must be"),
        ({"n_features": 0}, "n_features must be"),
        ({"label_names": ["a", "a", "b"]}, "label names must be at least two and unique"),
        ({"label_names": ["only"]}, "label names must be at least two"),
        ({"label_names": "abc"}, "label_names must be a sequence of names, got the string 'abc'"),
        ({"horizon": 10.5}, "horizon must be a positive integer"),
        ({"bucket": 0}, "bucket must be a positive integer"),
        ({"model_options": {"prior_mean": 1.0}}, "prior_mean is the prior's own argument, not a model option"),
        ({"backend": "nuts", "model_options": {"prior_var": 2.0}}, "prior_var is the prior's own argument"),
    ],
)
def test_agent_sizes_are_integers_and_names_unique(kwargs, message):
    args = {"n_arms": 3, "n_features": 2, "label_names": LABELS, **kwargs}
    with pytest.raises(ValueError, match=message):
        Agent(args.pop("n_arms"), args.pop("n_features"), args.pop("label_names"), compilation_cache=False, **args)


@pytest.mark.parametrize(
    "target, n, p, message",
    [
        (0, 14, 0.05, "most preferred"),
        (0, 4, 0.25, "most preferred"),
        (2.0, 4, 0.8, "integer"),
        (True, 4, 0.8, "integer"),
        (4, 4, 0.8, "0..3"),
    ],
)
def test_a_preference_whose_target_is_not_its_mode_is_refused(target, n, p, message):
    with pytest.raises(ValueError, match=message):
        target_preference(target, n, p)


# --- the Agent's cycle under random glitches ----------------------------------------------------------------------

glitch = st.sampled_from([1.0, 1.0, 1.0, 1e3, 3e7, 1e300, float("nan"), float("inf")])
operation = st.one_of(
    st.tuples(st.just("decide"), glitch, st.integers(0, 2**16)),
    st.tuples(st.just("observe"), glitch, st.integers(-1, 3), st.one_of(st.integers(-1, 3), st.floats(0, 3))),
    st.tuples(st.just("save")),
)


@pytest.fixture(scope="module")
def fuzz_agent():
    return Agent(3, 2, LABELS, compilation_cache=False)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(st.lists(operation, min_size=1, max_size=6))
def test_the_agent_stays_finite_and_loadable_under_random_glitches(fuzz_agent, tmp_path_factory, ops):
    """Invariant: after any call, the state is finite and a save loads back equal; a call that raises changes nothing."""
    agent = fuzz_agent
    folder = tmp_path_factory.mktemp("fuzz")
    rng = np.random.default_rng(len(ops))
    for op in ops:
        before = _snapshot(agent)
        try:
            if op[0] == "decide":
                agent.decide(jax.random.PRNGKey(op[2]), rng.normal(size=(3, 2)) * op[1])
            elif op[0] == "observe":
                agent.observe(op[2], rng.normal(size=2) * op[1], op[3])
            else:
                agent.save(folder / "agent.nc")
                loaded = Agent.load(folder / "agent.nc")
                assert _same(_snapshot(loaded), _snapshot(agent))
        except ValueError:
            assert _same(before, _snapshot(agent)), f"{op} raised but changed the agent"
        leaves = [np.asarray(v) for v in jax.tree.leaves(agent.state) if np.issubdtype(np.asarray(v).dtype, np.floating)]
        assert all(np.all(np.isfinite(v)) for v in leaves), f"{op} left a non-finite belief"


def test_a_binary_agent_refuses_a_new_target_once_it_has_evidence():
    agent = Agent(3, 2, LABELS, model="logistic_arm", backend="laplace-batch", preference="c", capacity=8, compilation_cache=False)
    agent.set_preference("a")  # no evidence yet: any target
    agent.observe(0, [0.1, 0.2], 0)
    agent.set_preference(np.array([0.7, 0.2, 0.1]))  # the same target, another strength: fine
    with pytest.raises(ValueError, match="observes only hit or miss of the target"):
        agent.set_preference("b")
    assert agent.target == 0


def test_analysis_states_past_the_horizon_are_refused_before_work(tmp_path, capsys):
    from evaluation.cli import main
    from evaluation.efe_analysis import AnalysisConfig

    with pytest.raises(ValueError, match="reach past the horizon of scenario 'dynamic' \\(150 steps"):
        AnalysisConfig(state_steps=(5, 500))
    assert main(["analyze-efe", "--quick", "--state-steps", "5,500", "--out", str(tmp_path / "efe")]) == 2
    assert "past the horizon" in capsys.readouterr().err and not (tmp_path / "efe").exists()


def test_the_runner_refuses_a_decision_that_is_not_finite_never_an_argmax_over_nan():
    from bandits.instance import synthetic_instance
    from bandits.preferences import StationaryPreference
    from evaluation.runner import run_experiment

    instance = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=3, n_pixels=20)
    preferences, targets = StationaryPreference(2, 3).table(10)
    config = ExperimentConfig(n_runs=2, n_steps=10, prior_var=1e300)  # finite, but its EFE overflows
    with pytest.raises(ValueError, match=r"aif: the decision of run 0 at step 0 is not finite"):
        run_experiment(instance, {"aif": ActiveInference()}, preferences, targets, config, progress=False)


# --- sweeps keyed by content --------------------------------------------------------------------------------------

SWEEP = """
name = "content"
retries = 0
[base]
instance = "gaussian"
n_runs = 2
n_steps = 4
scenario = "{scenario}"
[[grid]]
policy = ["egreedy"]
epsilon = [0.1]
"""


def test_an_edited_scenario_is_not_reported_complete_and_combine_takes_only_its_sweep(tmp_path):
    from evaluation.sweep import cell_identity, combine, expand, load_spec, run_sweep
    from helpers import ROOT

    packaged = ROOT / "evaluation" / "scenario_files" / "stationary.toml"
    scenario = tmp_path / "mine.toml"
    scenario.write_text(packaged.read_text())
    spec_path = tmp_path / "spec.toml"
    spec_path.write_text(SWEEP.format(scenario=scenario))
    spec = load_spec(spec_path)
    out = tmp_path / "out"
    assert len(run_sweep(spec, out, progress=False)["done"]) == 1
    identity = cell_identity(expand(spec)[0])
    assert set(identity["content"]) == {"scenario", "aif_cmab"}
    scenario.write_text(packaged.read_text().replace("p_target = 0.8", "p_target = 0.6"))
    assert cell_identity(expand(spec)[0])["content"]["scenario"] != identity["content"]["scenario"]
    with pytest.raises(ValueError, match="before its scenario, instance file or aif-cmab version changed"):
        run_sweep(spec, out, progress=False)
    foreign = out / "cell-0123456789abcdef.nc"
    foreign.write_bytes(next(out.glob("cell-*.nc")).read_bytes())
    tree = combine(out)
    assert tree.attrs["skipped_files"] == foreign.name and len(tree.children) == 1


# --- files checked against their own invariants -------------------------------------------------------------------


@pytest.fixture(scope="module")
def saved_agents(tmp_path_factory):
    """A laplace and a laplace-batch agent, each after three observations (arms 0, 1, 1), saved."""
    folder = tmp_path_factory.mktemp("agents")
    out = {}
    for backend in ("laplace", "laplace-batch"):
        agent = Agent(3, 2, LABELS, backend=backend, capacity=8, compilation_cache=False)
        for arm, outcome in ((0, 2), (1, 0), (1, 2)):
            agent.observe(arm, [0.1 * arm, -0.3], outcome)
        path = folder / f"{backend}.nc"
        agent.save(path)
        out[backend] = path
    return out


def _mutate_cov(ds, how):
    cov = ds["state.cov"].values.copy()
    if how == "asymmetric":
        cov[0, 0, 1] += 0.5
    else:
        cov = -cov
    return ds.assign({"state.cov": (ds["state.cov"].dims, cov)})


def _set(ds, name, index, value):
    arr = ds[name].values.copy()
    arr[index] = value
    return ds.assign({name: (ds[name].dims, arr)})


@pytest.mark.parametrize(
    "backend, edit, message",
    [
        ("laplace", lambda ds: _set(ds, "counts", 0, 2), "label_counts sum to"),
        ("laplace", lambda ds: _set(ds, "label_counts", (0, 1), 1), "label_counts sum to"),
        ("laplace", lambda ds: _set(ds, "reward_sums", 2, 1.0), "exceed the counts"),
        ("laplace", lambda ds: _mutate_cov(ds, "asymmetric"), "not symmetric"),
        ("laplace", lambda ds: _mutate_cov(ds, "negated"), "not positive definite"),
        ("laplace-batch", lambda ds: _set(ds, "state.history.count", 1, 5), "disagrees with its mask"),
        ("laplace-batch", lambda ds: _set(ds, "state.history.count", 1, 99), "disagrees with its mask"),
        ("laplace-batch", lambda ds: _set(_set(ds, "state.history.mask", (2, 0), 1), "state.history.count", 2, 1), "the counts say"),
        ("laplace-batch", lambda ds: _set(ds, "state.history.mask", (0, 0), 3), "must hold 0 or 1"),
        ("laplace-batch", lambda ds: _set(ds, "state.history.outcomes", (0, 0), 7), "outcomes must be in 0..2"),
        ("laplace-batch", lambda ds: _set(ds, "state.history.outcomes", (0, 0), -1), "outcomes must be in 0..2"),
        ("laplace", lambda ds: ds.assign_coords(outcome=["a", "a", "c"]), "label names must be at least two and unique"),
    ],
)
def test_an_agent_file_inconsistent_with_itself_is_refused(saved_agents, tmp_path, backend, edit, message):
    ds = xr.load_dataset(saved_agents[backend])
    edited = tmp_path / "edited.nc"
    edit(ds).to_netcdf(edited, engine="netcdf4")
    with pytest.raises(ValueError, match=message):
        Agent.load(edited)
    assert Agent.load(saved_agents[backend]).counts.tolist() == [1, 2, 0]  # the untouched file still loads


def test_a_scenario_folder_that_shadows_a_packaged_scenario_is_announced(tmp_path, monkeypatch):
    from evaluation.scenarios import scenario_path
    from helpers import ROOT

    (tmp_path / "stationary.toml").write_text((ROOT / "evaluation" / "scenario_files" / "stationary.toml").read_text())
    monkeypatch.setenv("AIF_CMAB_SCENARIOS", str(tmp_path))
    with pytest.warns(UserWarning, match=r"scenario 'stationary' is read from .*AIF_CMAB_SCENARIOS.*not the packaged one"):
        assert scenario_path("stationary") == tmp_path / "stationary.toml"


def test_a_scene_with_a_meaningless_snr_is_refused(tmp_path, capsys):
    from evaluation.cli import main

    for snr in ("nan", "inf", "0"):
        assert main(["scene", "synth", "--snr", snr, "--out", str(tmp_path / "s.nc")]) == 2
        assert "--snr must be positive and finite" in capsys.readouterr().err
    assert not (tmp_path / "s.nc").exists()


# --- long commands stop on a signal -------------------------------------------------------------------------------


def _wait_until_in_compiled_work(proc, settle: float = 4.0, limit: float = 120.0) -> None:
    """Wait until ``proc`` has loaded XLA (the CLI loads JAX only inside a command, after its signal handling is set
    up), then ``settle`` seconds more: it is then compiling or computing. Without ``/proc``, a fixed 12 s."""
    import time
    from pathlib import Path

    maps = Path(f"/proc/{proc.pid}/maps")
    if not maps.exists():
        time.sleep(12)
        return
    start = time.monotonic()
    while time.monotonic() - start < limit and proc.poll() is None:
        try:
            if "/jaxlib/" in maps.read_text():
                break
        except OSError:
            break
        time.sleep(0.2)
    time.sleep(settle)


@pytest.mark.parametrize(
    "command, sig, status",
    [
        ("analyze-efe", 2, 130),
        ("analyze-efe", 15, 143),
        ("run", 15, 143),
        ("fit", 2, 130),
    ],
)
def test_a_long_command_stops_soon_after_a_signal_even_inside_compiled_work(tmp_path, log_files, command, sig, status):
    """A long command signalled while it compiles and samples: it ends within the 1 s grace plus start-up, 130/143.

    The bound (20 s after the signal) is generous for a slow machine; before the watchdog ``analyze-efe`` went on for
    minutes, its handler waiting for the main thread to leave a compiled call.
    """
    import subprocess
    import sys
    import time

    out = tmp_path / "out"
    argv = {
        "analyze-efe": ["analyze-efe", "--quick", "--instance", "gaussian", "--quiet", "--out", str(out)],
        "run": ["run", "--instance", "gaussian", "--runs", "2000", "--policies", "aif", "--quiet", "--out", str(out / "r.nc")],
        "fit": ["fit", str(log_files / "good.nc"), "--samples", "200000", "--quiet", "--out", str(out)],
    }[command]
    proc = subprocess.Popen([sys.executable, "-m", "evaluation.cli", *argv], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_until_in_compiled_work(proc)
    assert proc.poll() is None, f"{command} finished before it could be signalled"
    t0 = time.perf_counter()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert time.perf_counter() - t0 < 20
    assert proc.returncode == status, err
    lines = [line for line in err.strip().splitlines() if f"aif-cmab {command}" in line]
    assert len(lines) == 1 and "no partial file is left" in lines[0] and "Traceback" not in err, err
    assert not list(tmp_path.rglob("*.tmp"))


_SWALLOWED_INTERRUPT = """
import signal, sys, time
from bandits.files import Terminated, raise_terminated
from evaluation.cli.main import _redeliver_swallowed_interrupts

signal.signal(signal.SIGTERM, raise_terminated)
_redeliver_swallowed_interrupts()


class RaisesInDel:  # what a signal arriving inside JAX's gc callback looks like to Python
    def __init__(self, error):
        self.error = error

    def __del__(self):
        raise self.error


RaisesInDel(ValueError("an ordinary unraisable error"))  # the previous hook still prints this one
for error in (KeyboardInterrupt(), Terminated()):
    try:
        RaisesInDel(error)  # dropped at once: __del__ raises where Python cannot propagate it
        start = time.monotonic()
        while time.monotonic() - start < 10:  # the main thread runs bytecode, where a redelivered signal lands
            time.sleep(0.01)
        print("went on")
    except BaseException as err:
        print("stopped by", type(err).__name__)
"""


def test_an_interrupt_that_native_code_turned_into_its_own_error_still_ends_as_an_interrupt(monkeypatch, capsys, tmp_path):
    """MLIR's callbacks (JAX hashing a program for its compilation cache) turn a KeyboardInterrupt raised inside
    them into ``RuntimeError("Exception raised in callback: ...")``: the command ends with 130 and its one line,
    not as a bug (status 3, seen once in the suite). A RuntimeError with no signal behind it is still a bug."""
    import signal

    import evaluation.bench as bench
    from evaluation.cli import main

    def interrupted_inside_native_code(**kw):
        try:
            signal.raise_signal(signal.SIGINT)
        except KeyboardInterrupt:
            raise RuntimeError("Exception raised in callback: Traceback (most recent call last): ... KeyboardInterrupt: ") from None

    def a_bug(**kw):
        raise RuntimeError("a bug")

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        monkeypatch.setattr(bench, "run_bench", interrupted_inside_native_code)
        assert main(["bench", "--out", str(tmp_path / "b.json")]) == 130
        assert capsys.readouterr().err.strip() == "aif-cmab bench: interrupted; finished files are kept, no partial file is left"
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # the caller's handler is back
        monkeypatch.setattr(bench, "run_bench", a_bug)
        assert main(["bench", "--out", str(tmp_path / "b.json")]) == 3
        assert "internal error RuntimeError: a bug" in capsys.readouterr().err
    finally:
        signal.signal(signal.SIGINT, previous)
    assert not (tmp_path / "b.json").exists()


def test_an_interrupt_swallowed_inside_a_gc_callback_is_delivered_again_not_printed():
    """The last stop's CI failure: SIGINT landed in JAX's ``_xla_gc_callback``; Python printed "Exception ignored" and a
    traceback. The CLI's unraisable hook raises it again in the main thread 20 ms later, so the command stops in order."""
    import subprocess
    import sys

    done = subprocess.run([sys.executable, "-c", _SWALLOWED_INTERRUPT], capture_output=True, text=True, timeout=60)
    assert done.stdout.split("\n")[:2] == ["stopped by KeyboardInterrupt", "stopped by Terminated"], done.stdout + done.stderr
    assert "KeyboardInterrupt" not in done.stderr and "Terminated" not in done.stderr, done.stderr
    assert "an ordinary unraisable error" in done.stderr  # other unraisable errors are still reported


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--instance", "gaussian", "--runs", "1", "--steps", "2", "--out", "{target}"],
        ["run", "--instance", "gaussian", "--runs", "1", "--steps", "2", "--out", "{tmp}/r.nc", "--log", "{target}"],
        ["log", "convert", "{tmp}/x.csv", "--labels", "a,b", "--out", "{target}"],
        ["combine", "{tmp}", "--out", "{target}"],
        ["bench", "--out", "{target}"],
        ["scene", "synth", "--out", "{target}"],
    ],
)
@pytest.mark.parametrize("kind", ["link to /dev/null", "fifo"])
def test_every_command_refuses_a_non_regular_output_before_any_work(tmp_path, capsys, argv, kind):
    from evaluation.cli import main

    target = _target(kind, tmp_path)
    (tmp_path / "x.csv").write_text("step,site,chosen,outcome,x0\n0,0,1,a,0.1\n0,1,0,,0.2\n")
    (tmp_path / "sweep.json").write_text('{"name": "s", "cells": []}')
    before = os.lstat(target)
    assert main([a.format(target=target, tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and ("exists and is" in err or "is a file, not a folder" in err or "symbolic link" in err), err
    assert os.lstat(target).st_ino == before.st_ino


# --- decision logs: a glitched or edited file, meaningless policy settings, a fit too large --------------------------


@pytest.fixture(scope="module")
def log_files(tmp_path_factory):
    """A good decision log (3 sites, 2 labels, with propensities), and copies each broken in one way."""
    from bandits.decision_log import make_log, write_log

    folder = tmp_path_factory.mktemp("logs")
    rng = np.random.default_rng(0)
    prop = rng.dirichlet(np.ones(3), size=(2, 6))
    good = make_log(
        rng.normal(size=(2, 6, 3, 2)),
        rng.integers(0, 3, size=(2, 6)),
        rng.integers(0, 2, size=(2, 6)),
        np.tile([0.2, 0.8], (6, 1)),
        label_names=["a", "b"],
        propensity=prop,
        behaviour="aif",
    )
    write_log(good, folder / "good.nc")
    data = (folder / "good.nc").read_bytes()
    (folder / "truncated.nc").write_bytes(data[: len(data) // 2])
    (folder / "empty.nc").write_bytes(b"")

    def edit(name, change):
        ds = good.copy(deep=True)
        change(ds)
        ds.to_netcdf(folder / f"{name}.nc")

    edit("choice", lambda d: d["choice"].values.__setitem__((0, 0), 99))
    edit("observed", lambda d: d["observed"].values.__setitem__((1, 2), -3))
    edit("contexts", lambda d: d["contexts"].values.__setitem__((0, 1, 2, 0), np.inf))
    edit("propensity", lambda d: d["propensity"].values.__setitem__((0, 0, 0), np.nan))
    edit("reward", lambda d: d["reward"].values.__setitem__((0, 3), 1 - d["reward"].values[0, 3]))
    edit("marked", lambda d: d.attrs.__setitem__("has_propensity", 0))
    edit("target", lambda d: d["target"].values.__setitem__((1, 1), 0))
    return folder


@pytest.mark.parametrize(
    "name, message",
    [
        ("truncated", "is not a readable decision log"),
        ("empty", "is not a readable decision log (0 bytes"),
        ("choice", "choice must be site indices in 0..2, found 0..99"),
        ("observed", "observed must be label indices in 0..1, found -3..1"),
        ("contexts", "contexts must be finite; the first bad entry is at index (0, 1, 2, 0)"),
        ("propensity", "propensity must be finite"),
        ("reward", "reward at run 0, step 3 is not whether the observed label was the target"),
        ("marked", "has_propensity = 0 disagrees with the propensity values"),
        ("target", "target is not the most preferred label"),
    ],
)
@pytest.mark.parametrize("command", ["show", "ope"])
def test_a_glitched_or_edited_log_is_refused_by_name_and_nothing_written(log_files, tmp_path, capsys, name, message, command):
    from evaluation.cli import main

    path, out = log_files / f"{name}.nc", tmp_path / "ope"
    argv = ["log", "show", str(path)] if command == "show" else ["ope", str(path), "--policy", "softmax", "--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err and str(path) in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    "policy, message",
    [
        ("aif:gamma=nan", "gamma must be positive and finite, got nan"),
        ("aif:gamma=inf", "gamma must be positive and finite, got inf"),
        ("aif:gamma=-1", "gamma must be positive and finite, got -1"),
        ("egreedy:epsilon=2", "epsilon must be in [0, 1], got 2"),
        ("softmax:tau=0", "tau must be positive and finite, got 0"),
    ],
)
def test_a_target_policy_the_mathematics_cannot_use_is_refused_before_the_replay(log_files, tmp_path, capsys, policy, message):
    from evaluation.cli import main

    out = tmp_path / "ope"
    assert main(["ope", str(log_files / "good.nc"), "--policy", policy, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_a_fit_too_large_for_the_machine_is_refused_with_its_estimate_before_the_replay(log_files, tmp_path, capsys):
    """Before: ``--samples 1000000000 --chains 1000`` ran the replay, then died in XLA allocating 8 TB (an internal error)."""
    from evaluation.cli import main

    out = tmp_path / "fit"
    assert main(["fit", str(log_files / "good.nc"), "--samples", "1000000000", "--chains", "1000", "--quiet", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "the fit's 1000 x 1000000000 draws needs about" in err and "fewer --samples or --chains" in err
    assert not out.exists()
