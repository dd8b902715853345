"""The README's examples run as printed, at a tiny size.

Every fenced ``bash`` block's commands and every ``python`` block run in one
working folder, in the README's order, so that a command that reads what an
earlier one wrote (``plot results/dynamic.nc``, ``report results``) is
checked as a reader would meet it. Only sizes change (:data:`TINY`), and the
names the README uses for a reader's own files (``CUBE.hdr``, ``SPEC.toml``)
become small real files (:data:`STAND_INS`);
the few commands that cannot run here are listed with the reason
(:data:`NOT_RUN`). A command added to the README is run by this test, or the
test fails until it is listed.
"""

import re
import shlex
import time
from pathlib import Path

import pytest

from evaluation.cli import main

ROOT = Path(__file__).parents[2]
README = ROOT / "README.md"
DATA = ROOT / "tests" / "data"
CUBE = DATA / "ang20150420t182808_corr_v1e_img_4200-4210_70-80.hdr"

#: Commands not run here, as printed in the README (comments and line continuations removed), and why.
NOT_RUN = {
    "make run": "the whole job; its steps are the aif-cmab commands of the README, run here at a tiny size",
    "make test": "this test suite",
    "make analysis": "four analyses (about 43 minutes on 2 cores); its steps are analyze-efe and report --analysis, run here",
    "aif-cmab analyze-efe --full --out results/efe_full": "at the tiny size (--quick) it is the analyze-efe line above it",
    "aif-cmab report --analysis results/study/paper results/study/gamma --out results/study/ANALYSIS.md": (
        "reads the folders of make analysis; report --analysis runs here on the analysis above it"
    ),
    "aif-cmab sweep SPEC.toml --out results/sweep/ --scheduler tcp://HOST:8786": "needs a running Dask scheduler",
}

#: Per command: option -> the tiny value (a tuple for a several-valued option; None for a flag), replaced
#: where the README gives the option and added where it does not. ``--full`` is dropped before.
TINY = {
    ("run",): {"--runs": "2", "--steps": "4"},
    ("trials",): {"--runs": "2", "--grid": "{tiny}/trials.toml"},
    ("analyze-efe",): {"--quick": None, "--state-steps": "3"},  # one state of --quick's two: the reference NUTS is half the work
    ("fit",): {"--warmup": "30", "--samples": "30"},
    ("scene", "synth"): {"--shape": ("300", "400")},
    ("instance", "build"): {"--sites": "4", "--site-size": ("100", "80")},
}

#: A name the README uses for a reader's own file, or a packaged input too large to run here -> the file the
#: test puts in its place (the packaged sweep spec runs 36 cells of 20 full-length runs; :func:`write_tiny_files`).
STAND_INS = {
    "CUBE.hdr": str(CUBE),
    "LABELS.hdr": "{tiny}/labels.hdr",
    "SPEC.toml": "{tiny}/sweep.toml",
    "evaluation/sweep_specs/initial_trials.toml": "{tiny}/sweep.toml",
}


def readme_blocks() -> list[tuple[str, str]]:
    """``(language, text)`` of every fenced block of the README, in order."""
    return re.findall(r"^```(\w*)\n(.*?)^```", README.read_text(), flags=re.S | re.M)


def shell_commands(text: str) -> list[str]:
    """The commands of a bash block: continuations joined, comments and blank lines dropped."""
    words = (shlex.split(line, comments=True) for line in text.replace("\\\n", " ").splitlines())
    return [" ".join(w) for w in words if w]


def commands_in_comments(text: str) -> list[str]:
    """The ``aif-cmab`` commands a Python block's comments tell the reader to run first."""
    return [m.group(0).strip() for m in re.finditer(r"aif-cmab [^)#\n]*", "\n".join(re.findall(r"#(.*)", text)))]


def tiny(command: str, tiny_dir: Path) -> list[str]:
    """``argv`` of ``command`` (an ``aif-cmab`` line) at the tiny size of :data:`TINY`, with :data:`STAND_INS`."""
    argv = [STAND_INS.get(a, a).format(tiny=tiny_dir) for a in shlex.split(command)[1:] if a != "--full"]
    for prefix, options in TINY.items():
        if tuple(argv[: len(prefix)]) != prefix:
            continue
        for option, value in options.items():
            values = [] if value is None else [value] if isinstance(value, str) else list(value)
            values = [v.format(tiny=tiny_dir) for v in values]
            if option in argv:
                i = argv.index(option)
                argv[i + 1 : i + 1 + len(values)] = values
            else:
                argv += [option, *values]
    return argv


def _edited(path: Path, edits: dict) -> str:
    """The text of TOML file ``path`` with each ``key = ...`` line of ``edits`` given the new value, and every
    list of numbers cut to its first value (one setting per hyperparameter)."""
    text = path.read_text()
    for key, value in edits.items():
        text, n = re.subn(rf"^{key} = .*$", f"{key} = {value}", text, flags=re.M)
        assert n >= 1, (path, key)
    return re.sub(r"\[([-\d.]+)(?:, [-\d.]+)+\]", r"[\1]", text)


def write_tiny_files(tiny_dir: Path) -> None:
    """The tiny stand-ins: the packaged scenarios at 4 steps, the packaged trials grid and sweep spec on them
    with 2 runs and one value per hyperparameter, and an ENVI classification map of the fixture cube's pixels."""
    import numpy as np
    from spectral import envi

    packaged = ROOT / "evaluation" / "scenario_files"
    for name in ("stationary", "dynamic"):
        (tiny_dir / f"{name}.toml").write_text(_edited(packaged / f"{name}.toml", {"n_steps": 4}))
    scenarios = f'["{tiny_dir / "stationary.toml"}", "{tiny_dir / "dynamic.toml"}"]'
    trials = _edited(packaged / "initial_trials.toml", {"n_runs": 2, "scenarios": scenarios})
    (tiny_dir / "trials.toml").write_text(trials)
    spec = _edited(ROOT / "evaluation" / "sweep_specs" / "initial_trials.toml", {"n_runs": 2})
    spec = spec.replace('scenario = ["stationary", "dynamic"]', f'scenario = ["{tiny_dir / "dynamic.toml"}"]')
    (tiny_dir / "sweep.toml").write_text(spec)
    labels = (np.arange(100).reshape(10, 10) % 4).astype(np.uint8)
    names = ["Unclassified", "kaolinite", "alunite + kaolinite", "calcite"]
    envi.save_classification(str(tiny_dir / "labels.hdr"), labels, class_names=names)


@pytest.mark.slow
def test_the_readme_examples_run_as_printed(tmp_path, monkeypatch, capsys):
    tiny_dir = tmp_path / "tiny"
    tiny_dir.mkdir()
    write_tiny_files(tiny_dir)
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    blocks = readme_blocks()
    listed = {cmd for lang, text in blocks if lang == "bash" for cmd in shell_commands(text)}
    assert set(NOT_RUN) <= listed, f"listed as not run but not in the README: {sorted(set(NOT_RUN) - listed)}"
    ran = []
    namespace: dict = {}
    for lang, text in blocks:
        if lang == "bash":
            for command in shell_commands(text):
                if command in NOT_RUN:
                    continue
                assert command.startswith("aif-cmab "), f"the README's {command!r} is neither run here nor listed in NOT_RUN"
                argv = tiny(command, tiny_dir)
                t0 = time.perf_counter()
                try:
                    status = main(argv)
                except SystemExit as stop:  # --help
                    status = stop.code
                captured = capsys.readouterr()
                assert status == 0, f"{command!r} (run as {argv}) exited {status}: {captured.err[-2000:]}"
                ran.append((command, time.perf_counter() - t0))
        elif lang == "python":
            for command in commands_in_comments(text):
                assert main(tiny(command, tiny_dir)) == 0, command
            t0 = time.perf_counter()
            exec(compile(text, f"README.md ({text.splitlines()[0]})", "exec"), namespace)
            ran.append((f"python block: {text.splitlines()[0]}", time.perf_counter() - t0))
    with capsys.disabled():
        print("".join(f"\n{seconds:7.1f} s  {command}" for command, seconds in ran))
    assert len(ran) >= 20, ran
    for made in ("results/dynamic.png", "results/REPORT.md", "results/efe/efe_analysis.nc", "results/sweep/combined.nc", "agent.nc"):
        assert (work / made).is_file(), made
