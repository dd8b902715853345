"""Nothing lost, nothing silent: interrupted writers, checks before work, mutate-last, readers' one-line errors."""

import json
import os
import signal
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from bandits import Agent, synthetic_instance
from bandits.files import atomic_path, check_output_path, save_figure, write_json, write_text
from bandits.netcdf import write_netcdf
from helpers import DATA


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


def _interrupt_midway(monkeypatch, owner, name):
    """Make ``owner.name`` write a few bytes to its target and then raise KeyboardInterrupt (Ctrl-C midway)."""

    def half_write(self_or_path, *args, **kwargs):
        target = next((a for a in (self_or_path, *args) if isinstance(a, (str, os.PathLike))), None)
        if target is None:
            target = kwargs.get("path") or kwargs.get("fname")
        Path(target).write_bytes(b"half")
        raise KeyboardInterrupt

    monkeypatch.setattr(owner, name, half_write)


def _dataset():
    return xr.Dataset({"x": ("i", np.arange(3.0))})


WRITERS = {
    "netcdf": (lambda p: write_netcdf(_dataset(), p), xr.Dataset, "to_netcdf"),
    "text": (lambda p: write_text(p, "new"), Path, "write_text"),
    "json": (lambda p: write_json(p, {"new": 1}), Path, "write_text"),
}


@pytest.mark.parametrize("kind", sorted(WRITERS))
def test_an_interrupted_write_leaves_the_old_file_and_no_temp_file(kind, tmp_path, monkeypatch):
    write, owner, name = WRITERS[kind]
    target = tmp_path / "out.file"
    target.write_bytes(b"old contents")
    _interrupt_midway(monkeypatch, owner, name)
    with pytest.raises(KeyboardInterrupt):
        write(target)
    assert target.read_bytes() == b"old contents" and _leftovers(tmp_path) == []


def test_an_interrupted_figure_and_agent_save_leave_the_old_files(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure()
    png = tmp_path / "f.png"
    png.write_bytes(b"old png")
    monkeypatch.setattr(fig, "savefig", lambda path, **kw: (Path(path).write_bytes(b"half"), (_ for _ in ()).throw(KeyboardInterrupt))[1])
    with pytest.raises(KeyboardInterrupt):
        save_figure(fig, png)
    plt.close(fig)
    assert png.read_bytes() == b"old png" and _leftovers(tmp_path) == []

    site = synthetic_instance(2, n_arms=3, n_features=2, n_pixels=10)
    agent = Agent(3, 2, site.label_names)
    saved = tmp_path / "agent.nc"
    agent.save(saved)
    before = saved.read_bytes()
    agent.observe(0, site.contexts[0, 0], 1)
    _interrupt_midway(monkeypatch, xr.Dataset, "to_netcdf")
    with pytest.raises(KeyboardInterrupt):
        agent.save(saved)
    assert saved.read_bytes() == before and _leftovers(tmp_path) == []


@pytest.mark.parametrize("sig, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_during_a_cli_write_keeps_the_old_file(tmp_path, sig, status):
    """A real process, killed while it writes its output: the old file survives, no temp file is left."""
    target = tmp_path / "bench.json"
    target.write_text("old")
    script = textwrap.dedent(f"""
        import sys, time
        from pathlib import Path
        import bandits.files as files
        from evaluation import cli

        def slow(self, text, **kw):  # the write starts, then the process is signalled
            open(self, "w").write(text[:3])
            print("writing", flush=True)
            # Short sleeps, as a real write is many short calls: a signal that the kernel hands to another
            # thread (JAX's pools are running) does not cut a long sleep short, and Python runs its handler
            # in the main thread only when that thread next runs bytecode.
            for _ in range(600):
                time.sleep(0.1)

        Path.write_text = slow
        cli.run_bench = lambda **kw: {{"bench": 1}}
        import evaluation.bench as bench
        bench.run_bench = lambda **kw: {{"bench": 1}}
        bench.format_table = lambda result: "table"
        sys.exit(cli.main(["bench", "--out", {str(target)!r}]))
    """)
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "JAX_PLATFORMS": "cpu"},
    )
    assert proc.stdout.readline().strip() == "writing"
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == status
    assert target.read_text() == "old" and _leftovers(tmp_path) == []
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "no partial file is left" in err


@pytest.mark.parametrize("umask, mode", [(0o022, 0o644), (0o027, 0o640), (0o002, 0o664)])
def test_files_get_the_mode_the_umask_gives(tmp_path, umask, mode):
    old = os.umask(umask)
    try:
        write_text(tmp_path / "a.txt", "x")
        write_netcdf(_dataset(), tmp_path / "a.nc")
    finally:
        os.umask(old)
    for name in ("a.txt", "a.nc"):
        assert stat.S_IMODE((tmp_path / name).stat().st_mode) == mode


def test_output_paths_are_checked_before_work(tmp_path):
    (tmp_path / "file").write_text("x")
    (tmp_path / "folder").mkdir()
    readonly = tmp_path / "ro"
    readonly.mkdir()
    readonly.chmod(0o555)
    try:
        with pytest.raises(ValueError, match="is an existing folder"):
            check_output_path(tmp_path / "folder")
        with pytest.raises(ValueError, match="is a file, not a folder"):
            check_output_path(tmp_path / "file" / "r.nc")
        if os.geteuid() != 0:  # root may write anywhere
            with pytest.raises(ValueError, match="is not writable"):
                check_output_path(readonly / "r.nc")
        with pytest.raises(ValueError, match="is a file, not a folder"):
            check_output_path(tmp_path / "file", folder=True)
        assert check_output_path(tmp_path / "new" / "deeper" / "r.nc") == tmp_path / "new" / "deeper" / "r.nc"
    finally:
        readonly.chmod(0o755)


def test_atomic_path_makes_missing_folders_and_replaces(tmp_path):
    with atomic_path(tmp_path / "a" / "b.txt") as tmp:
        Path(tmp).write_text("1")
    assert (tmp_path / "a" / "b.txt").read_text() == "1" and _leftovers(tmp_path / "a") == []


# --- mutate last --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("arm", [1.7, "3", np.float64(2), True, np.array([1, 2]), -1, 3])
def test_a_failing_observe_leaves_the_agent_unchanged(arm, tmp_path):
    site = synthetic_instance(2, n_arms=3, n_features=2, n_pixels=10)
    agent = Agent(3, 2, site.label_names, policy="ucb")
    agent.observe(0, site.contexts[0, 0], 2)
    before = agent.to_dataset()
    with pytest.raises(ValueError, match="arm must be an integer in 0..2"):
        agent.observe(arm, site.contexts[0, 1], 1)
    after = agent.to_dataset()
    for name in before.data_vars:
        assert before[name].values.tobytes() == after[name].values.tobytes(), name
    assert before.attrs == after.attrs


def test_observe_refuses_bad_context_and_outcome_before_any_change():
    site = synthetic_instance(2, n_arms=3, n_features=2, n_pixels=10)
    agent = Agent(3, 2, site.label_names)
    state = agent.to_dataset()
    for context, outcome, message in (
        (["a", "b"], 1, "context must be an array of numbers"),
        ([np.nan, 0.0], 1, "NaN"),
        ([0.0, 0.0], 1.5, "outcome must be an integer"),
        ([0.0, 0.0, 0.0], 1, "shape"),
    ):
        with pytest.raises(ValueError, match=message):
            agent.observe(0, context, outcome)
    assert agent.to_dataset().identical(state)


# --- readers --------------------------------------------------------------------------------------------------


def _saved_agent(tmp_path):
    site = synthetic_instance(2, n_arms=3, n_features=2, n_pixels=10)
    agent = Agent(3, 2, site.label_names)
    agent.observe(1, site.contexts[1, 0], 3)
    path = tmp_path / "agent.nc"
    agent.save(path)
    return path, xr.load_dataset(path)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda ds: ds.assign_attrs(aif_cmab_agent="{not json"), "not valid JSON"),
        (lambda ds: ds.assign_attrs(aif_cmab_agent=json.dumps({"policy": "aif"})), "not a complete agent file"),
        (
            lambda ds: ds.assign_attrs(aif_cmab_agent=ds.attrs["aif_cmab_agent"].replace('"backend": "laplace"', '"backend": "hmc"')),
            "does not build an agent: unknown back-end 'hmc'",
        ),
        (lambda ds: ds.assign({"state.mean": ds["state.mean"] * np.nan}), "state.mean holds NaN"),
        (lambda ds: ds.drop_vars("state.cov"), "the saved state \\(state.mean\\) is not the state of model softmax_arm"),
        (lambda ds: ds.rename({"state.cov": "state.covariance"}), "state.covariance, state.mean\\) is not the state"),
        (
            lambda ds: ds.assign_attrs(aif_cmab_format="agent/2"),
            "agent format 2, written by an older aif-cmab; this aif-cmab reads agent format 4",
        ),
        (lambda ds: ds.assign_attrs(aif_cmab_format="agent/7"), "agent format 7, written by another aif-cmab"),
        (lambda ds: ds.assign_attrs(aif_cmab_format="results/1"), "is marked as a results file \\(results/1\\), not agent"),
        (lambda ds: ds.assign(counts=("arm", np.array([0, -1, 0]))), "counts must be"),
        (lambda ds: ds.drop_attrs(), "not an aif-cmab agent file"),
    ],
)
def test_an_edited_agent_file_is_a_clear_error(tmp_path, edit, message):
    path, ds = _saved_agent(tmp_path)
    edited = tmp_path / "edited.nc"
    edit(ds).to_netcdf(edited, engine="netcdf4")
    with pytest.raises(ValueError, match=message):
        Agent.load(edited)


def test_an_agent_file_lacking_any_key_or_array_its_format_writes_is_refused_by_name(tmp_path):
    """Format 4 writes every configuration key and bookkeeping array (bandits.agent_file), and load fills no default."""
    from bandits.agent_file import ARRAYS, CONFIG_KEYS

    path, ds = _saved_agent(tmp_path)
    config = json.loads(ds.attrs["aif_cmab_agent"])
    assert tuple(config) == CONFIG_KEYS
    assert set(ARRAYS) <= set(ds.data_vars)
    edited = tmp_path / "edited.nc"
    for key in CONFIG_KEYS:
        short = {k: v for k, v in config.items() if k != key}
        ds.assign_attrs(aif_cmab_agent=json.dumps(short)).to_netcdf(edited, engine="netcdf4")
        with pytest.raises(ValueError, match=f"not a complete agent file \\(missing {key}\\)"):
            Agent.load(edited)
    for name in ARRAYS:
        ds.drop_vars(name).to_netcdf(edited, engine="netcdf4")
        with pytest.raises(ValueError, match=f"not a complete agent file \\(missing {name}\\)"):
            Agent.load(edited)
    assert Agent.load(path).to_dataset().identical(ds)


@pytest.mark.parametrize("content", [b"", b"garbage, not netCDF", None])
def test_unreadable_files_are_one_line_errors_naming_the_file(tmp_path, content):
    from bandits.scene import open_instance_dataset, open_scene
    from evaluation.results import open_results

    path = tmp_path / "bad.nc"
    if content is None:  # a truncated real file
        write_netcdf(xr.Dataset({"x": ("i", np.arange(1000.0))}), path)
        path.write_bytes(path.read_bytes()[:200])
    else:
        path.write_bytes(content)
    for reader, what in (
        (open_results, "results file"),
        (open_instance_dataset, "instance file"),
        (open_scene, "scene file"),
        (Agent.load, "agent file"),
    ):
        with pytest.raises(ValueError, match=f"bad.nc is not a readable {what}") as err:
            reader(path)
        assert len(str(err.value).splitlines()) == 1


def test_a_broken_cached_instance_says_how_to_rebuild(tmp_path, monkeypatch):
    from bandits.scene import open_instance_dataset

    monkeypatch.setenv("AIF_CMAB_CACHE", str(tmp_path))
    path = tmp_path / "cuprite-synthetic-seed0-abc.nc"
    path.write_bytes(b"\x89HDF truncated")
    with pytest.raises(ValueError, match=f"delete {path} to rebuild it"):
        open_instance_dataset(path)


# --- the report's provenance -------------------------------------------------------------------------------------


def test_report_refuses_results_from_different_instances(tmp_path):
    from evaluation import run_scenario
    from evaluation import write_netcdf as write_results
    from evaluation.report import write_report

    for name, seed in (("stationary", 0), ("dynamic", 1)):
        instance = synthetic_instance(seed, n_arms=3, n_features=2, n_pixels=20)
        ds = run_scenario(name, policies="ucb,oracle", n_runs=2, n_steps=6, instance=instance, progress=False)
        write_results(ds, tmp_path / f"{name}.nc")
    with pytest.raises(ValueError, match="were run on different instances .*seed 1 and .*seed 0"):
        write_report(tmp_path)


# --- scenarios: nothing silent ------------------------------------------------------------------------------------

SCENARIO = """
name = "mine"
n_steps = 12
n_runs = 3
[preference]
targets = ["kaolinite", "mica"]
period = 4
[prior]
mean = 0.5
[policies.ucb]
[policies.oracle]
"""


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda t: t.replace("period = 4", "period = 4\np_targte = 0.7"), "unknown key\\(s\\) preference.p_targte"),
        (lambda t: t.replace("mean = 0.5", "mena = 0.5"), "unknown key\\(s\\) prior.mena"),
        (lambda t: t.replace("n_steps = 12", "n_steps = 10.7"), "n_steps must be a positive integer, got 10.7"),
        (lambda t: t.replace("n_runs = 3", 'n_runs = "3"'), "n_runs must be a positive integer, got '3'"),
        (lambda t: t.replace("period = 4", "period = 2.5"), "preference.period must be a positive integer"),
        (lambda t: t.replace("mean = 0.5", 'mean = "high"'), "prior.mean must be a number"),
        (lambda t: "seed = -1\n" + t, "seed must be an integer >= 0"),
        (
            lambda t: t.replace('targets = ["kaolinite", "mica"]', "vectors = [[0.5, 0.6]]"),
            "preference.vectors\\[0\\]: a preference must sum to 1",
        ),
        (lambda t: t.replace("period = 4", "vectors = [[0.5, 0.5]]"), "not both"),
        (lambda t: t.replace("[policies.ucb]", "[policies.ucb]\nc = -1.0"), "c must be non-negative"),
    ],
)
def test_scenario_typos_and_non_integers_are_errors(tmp_path, edit, message):
    from evaluation.scenarios import load_scenario

    path = tmp_path / "mine.toml"
    path.write_text(edit(SCENARIO))
    with pytest.raises(ValueError, match=message):
        load_scenario(path)


def test_a_scenario_may_give_full_preference_vectors(tmp_path):
    from evaluation.scenarios import load_scenario

    instance = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=3, n_pixels=20)
    path = tmp_path / "v.toml"
    path.write_text(SCENARIO.replace('targets = ["kaolinite", "mica"]', "vectors = [[0.2, 0.5, 0.3], [0.6, 0.3, 0.1]]"))
    spec = load_scenario(path)
    prefs, targets = spec.schedule(instance)
    np.testing.assert_allclose(prefs[:4], [[0.2, 0.5, 0.3]] * 4)
    np.testing.assert_allclose(prefs[4:8], [[0.6, 0.3, 0.1]] * 4)
    np.testing.assert_array_equal(targets, [1] * 4 + [0] * 4 + [1] * 4)  # the most preferred label
    wrong = synthetic_instance(0, n_arms=3, n_features=2, n_outcomes=4, n_pixels=20)
    with pytest.raises(ValueError, match="must have length F = 4"):
        spec.schedule(wrong)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("n_runs", 2.5, "runs must be a positive integer"),
        ("n_steps", 0, "steps must be a positive integer"),
        ("seed", 2**70, "seed must be an integer in 0..2\\*\\*63 - 1"),
    ],
)
def test_experiment_config_refuses_non_integers(field, value, message):
    from evaluation import ExperimentConfig

    with pytest.raises(ValueError, match=message):
        ExperimentConfig(**{field: value})


# --- the CLI: no traceback, ever ----------------------------------------------------------------------------------


def test_cli_ctrl_c_and_bugs_are_one_line(tmp_path, monkeypatch, capsys):
    from evaluation import cli
    from evaluation.cli import list_models

    monkeypatch.setenv("AIF_CMAB_CACHE", str(tmp_path))

    def interrupted(args):
        raise KeyboardInterrupt

    def buggy(args):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(list_models, "handle", interrupted)
    assert cli.main(["models"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "aif-cmab models: interrupted; finished files are kept, no partial file is left"
    monkeypatch.setattr(list_models, "handle", buggy)
    assert cli.main(["models"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "internal error ZeroDivisionError: a bug; traceback in" in err
    log = Path(err.rsplit(" ", 1)[-1])
    assert log.parent == tmp_path / "logs" and "ZeroDivisionError" in log.read_text()


def test_trouble_is_counted_per_policy():
    """Diagnostics that report trouble are counted per policy; a policy without a belief (all NaN) has none."""
    from evaluation.results import trouble_lines

    ds = xr.Dataset(
        {
            "backend_divergences": (("policy", "run", "step"), np.array([[[0, 2, 0], [1, 0, 0]], [[np.nan] * 3] * 2])),
            "backend_newton_iterations": (("policy", "run", "step"), np.array([[[3, 50, 4], [2, 2, 2]], [[np.nan] * 3] * 2])),
        },
        coords={"policy": ["aif", "ucb"]},
    )
    assert trouble_lines(ds) == ["aif: 2 updates with NUTS divergences, 1 unconverged Newton solves (of 6 updates)"]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["run", "--seed", str(2**70), "--instance", "gaussian"], "--seed must be an integer in 0..2**63 - 1"),
        (["run", "--out", "{tmp}/file/r.nc"], "is a file, not a folder"),
        (["run", "--out", "{tmp}"], "is an existing folder"),
        (["combine", "{tmp}", "--out", "{tmp}/file/c.nc"], "is a file, not a folder"),
        (
            ["instance", "build", "{tmp}/file", "--windows", "0,0;0,300", "--sites", "4", "--out", "{tmp}/i.nc"],
            "--windows gives 2 sites and --sites asks for 4",
        ),
        (["instance", "build", "{tmp}/file", "--out", "{tmp}/i.nc"], "is not a readable scene file"),
        (["report", "{tmp}", "--out", "{tmp}/file/R.md"], "is a file, not a folder"),
        (["plot", "{tmp}/file"], "is not a readable results file"),
        (["run", "--instance", "{tmp}/file"], "is not a readable instance file"),
    ],
)
def test_cli_bad_paths_and_numbers_are_one_line(tmp_path, argv, message, capsys):
    from evaluation.cli import main

    (tmp_path / "file").write_text("not netCDF")
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


# --- ENVI readers -------------------------------------------------------------------------------------------------

ENVI = DATA / "ang20150420t182808_corr_v1e_img_4200-4210_70-80"


@pytest.mark.parametrize(
    "case, message",
    [
        ("garbage", "not a readable ENVI file"),
        ("not_envi", "not a readable ENVI file"),
        ("half_size", "not a readable ENVI file"),
        ("missing_image", "no such ENVI image"),
    ],
)
def test_bad_envi_files_are_one_line_errors(tmp_path, case, message, capsys):
    from bandits.scene.envi import open_envi_cube
    from evaluation.cli import main

    hdr, img = tmp_path / "c.hdr", tmp_path / "c.img"
    hdr.write_bytes(ENVI.with_suffix(".hdr").read_bytes())
    img.write_bytes(ENVI.with_suffix(".img").read_bytes())
    image = None
    if case == "garbage":
        hdr.write_bytes(b"\x00\x01garbage\xff")
    elif case == "not_envi":
        hdr.write_text("this is a text file\nwith lines = 3\n")
    elif case == "half_size":
        img.write_bytes(img.read_bytes()[: img.stat().st_size // 2])
    else:
        image = tmp_path / "missing.img"
    with pytest.raises(ValueError, match=message):
        open_envi_cube(hdr, image)
    argv = ["scene", "load-envi", str(hdr), "--labels", str(hdr), "--out", str(tmp_path / "s.nc")]
    if image is not None:
        argv += ["--image", str(image)]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("kind", ["results", "instance", "scene", "analysis"])
def test_every_file_kind_carries_and_checks_its_format_version(tmp_path, kind, small_scene):
    """Files written now carry "<kind>/<version>"; a newer version is refused naming both versions."""
    from bandits.netcdf import FORMAT_ATTR, FORMAT_VERSIONS, check_format, format_stamp

    assert format_stamp(kind) == {FORMAT_ATTR: f"{kind}/{FORMAT_VERSIONS[kind]}"}
    check_format(format_stamp(kind), kind, "f.nc")
    check_format({}, kind, "old.nc")  # written before formats were versioned: version 1, still read
    newer = {FORMAT_ATTR: f"{kind}/{FORMAT_VERSIONS[kind] + 1}"}
    with pytest.raises(
        ValueError,
        match=f"{kind} format {FORMAT_VERSIONS[kind] + 1}, written by another aif-cmab; "
        f"this aif-cmab reads {kind} format {FORMAT_VERSIONS[kind]}",
    ):
        check_format(newer, kind, "new.nc")
    if kind == "scene":  # a real file through its writer and reader
        from bandits.scene import open_scene
        from bandits.scene.format import write_scene

        path = write_scene(small_scene.isel(y=slice(0, 30), x=slice(0, 30)), tmp_path / "s.nc")
        assert xr.open_dataset(path).attrs[FORMAT_ATTR] == "scene/1"
        xr.load_dataset(path).assign_attrs({FORMAT_ATTR: "scene/2"}).to_netcdf(tmp_path / "s2.nc")
        with pytest.raises(ValueError, match="scene format 2"):
            open_scene(tmp_path / "s2.nc")
