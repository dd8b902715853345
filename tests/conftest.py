"""Test session set-up (float64, the suite's own instance cache, the persistent compilation cache) and shared fixtures.

Helpers that tests import live in ``tests/helpers`` (on the path through ``pythonpath`` in pyproject.toml).
"""

import os
import signal

os.environ.setdefault("JAX_ENABLE_X64", "1")
# Compiling is most of the suite's time: XLA's CPU back-end optimises at LLVM level 1 here (the default is 2).
# The HLO programs are the same; level 1 compiles a belief-based policy's loop about 30 % faster and runs it
# about 5 % slower (measured on 2 cores). Set XLA_FLAGS to choose otherwise; subprocesses (the CLI, the docs
# build's notebooks) inherit it.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=1").strip()
os.environ.setdefault("MPLBACKEND", "Agg")
# One string-hash seed for the workers, the CLI subprocesses and the notebooks' kernels. NumPyro's Trace_ELBO
# sums its sites in the order of a set of their names, so with Python's random seed each process traces the
# SVI back-end's programs in another order: another XLA program, never found in the persistent cache.
os.environ.setdefault("PYTHONHASHSEED", "0")
# Compilations persist across test runs in the user cache folder (inference.compilation_cache), and so does the
# default instance the tests use: built (about 16 s on 2 cores) into a cache of the suite's own, apart from the
# user's, and read back by later sessions (see _suite_cache_dir for what keys it).
from inference.compilation_cache import cache_folder, enable_compilation_cache  # noqa: E402


def _suite_cache_dir():
    """``~/.cache/aif-cmab/test-suite/<digest>``: one folder per Python and per version of the libraries that compute
    the default instance. Its file name already carries the fingerprint of the scene code and data
    (:func:`bandits.scene.default.pipeline_fingerprint`), so a change to either builds a new one."""
    import hashlib
    import sys
    from importlib.metadata import version

    from bandits.files import cache_dir  # the user's cache folder here: AIF_CMAB_CACHE is not set

    libraries = ("jax", "jaxlib", "numpy", "scipy", "xarray", "netCDF4", "optax")
    key = ";".join([sys.version] + [f"{name}={version(name)}" for name in libraries])
    folder = cache_dir() / "test-suite" / hashlib.sha256(key.encode()).hexdigest()[:12]
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError:  # no writable home: a private folder for this session
        return __import__("tempfile").mkdtemp(prefix="aif-cmab-cache-")
    return folder


os.environ.setdefault("AIF_CMAB_JAX_CACHE", str(cache_folder() or "off"))
if "AIF_CMAB_CACHE" not in os.environ:  # the controller sets it; the workers, CLI processes and kernels inherit it
    os.environ["AIF_CMAB_CACHE"] = str(_suite_cache_dir())
# A shell without job control starts a background command (`make test &`, nohup, a script's `cmd &`) with
# SIGINT ignored, and every process it starts inherits that: the CLI then rightly keeps ignoring Ctrl-C, and the
# tests that interrupt a command would test the shell (four failed so, 2026-12-22). The suite's processes take
# Python's default handler back; a process they start then gets SIGINT at its default and reacts as a user's would.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

jax.config.update("jax_enable_x64", True)
enable_compilation_cache()


@pytest.fixture
def rng():
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def small_scene():
    """A 300 x 400 synthetic Cuprite-like scene, in memory."""
    from bandits.scene import synthetic_scene

    return synthetic_scene(0, shape=(300, 400))


@pytest.fixture(scope="session")
def small_instance_ds(small_scene):
    """Three 100 x 80 sites of the small scene through the whole pipeline."""
    from bandits.scene import build_instance

    return build_instance(small_scene, n_sites=3, site_size=(100, 80), n_steps=3000)


# A worker that dies in native code (a C++ abort in XLA, a segfault) is reported by pytest-xdist only as
# "worker crashed"; Python's fault handler prints its stacks to stderr, amid the progress dots, and a log cut
# to its tail (CI's) loses them. Each worker writes its fault dump to a file instead, and the controller
# prints every non-empty dump at the end of the run.
_FAULT_DIR = "AIF_CMAB_TEST_FAULT_DIR"


def pytest_configure(config):
    if not os.environ.get("PYTEST_XDIST_WORKER") and _FAULT_DIR not in os.environ:
        os.environ[_FAULT_DIR] = __import__("tempfile").mkdtemp(prefix="aif-cmab-faults-")


def pytest_sessionstart(session):
    worker, folder = os.environ.get("PYTEST_XDIST_WORKER"), os.environ.get(_FAULT_DIR)
    if worker and folder:
        import faulthandler

        session.config._fault_file = open(os.path.join(folder, f"{worker}-{os.getpid()}.log"), "w")  # noqa: SIM115 (open until exit)
        faulthandler.enable(file=session.config._fault_file, all_threads=True)


def pytest_terminal_summary(terminalreporter):
    folder = os.environ.get(_FAULT_DIR)
    if os.environ.get("PYTEST_XDIST_WORKER") or not folder or not os.path.isdir(folder):
        return
    for name in sorted(os.listdir(folder)):
        text = open(os.path.join(folder, name)).read()  # noqa: SIM115
        if text.strip():
            terminalreporter.section(f"fault dump of worker {name.removesuffix('.log')}", red=True)
            terminalreporter.write(_innermost_frames(text))


def _innermost_frames(dump: str, keep: int = 14) -> str:
    """A fault dump with each thread's stack cut to its ``keep`` innermost frames (they come first) and no module list."""
    lines, frames = [], 0
    for line in dump.splitlines():
        if line.startswith("Extension modules:"):
            continue
        if not line.startswith("  File "):
            frames = 0
        elif (frames := frames + 1) > keep:
            if frames == keep + 1:
                lines.append("  ...")
            continue
        lines.append(line)
    return "\n".join(lines) + "\n"


#: Modules run first, longest first (seconds of one worker, measured 2026-12-22 with a warm compilation cache):
#: the docs build (its notebooks, 180 s), the README's examples (about 120 s) and the modules whose
#: module-scoped fixtures fit models (30-80 s).
LONG_MODULES = (
    "tests/docs/test_site.py",
    "tests/docs/test_readme.py",
    "tests/evaluation/test_inverse_aif.py",
    "tests/evaluation/test_efe_analysis.py",
    "tests/evaluation/test_approximation_study.py",
)


def pytest_collection_modifyitems(config, items):
    """Order the modules for ``--dist loadscope`` (the Makefile's): each module runs whole on one worker.

    Module-scoped fixtures are then computed once (split across two workers, the inverse-AIF fits cost
    about 37 s twice), and the compiled programs a module's tests share stay in one process. The long
    modules go first and the modules marked ``slow`` next, so the last modules handed out are short
    and the two workers finish together. The order within a module is unchanged.
    """

    def module(item):
        return item.nodeid.split("::")[0]

    slow_modules = {module(item) for item in items if item.get_closest_marker("slow")}

    def rank(index_item):
        index, item = index_item
        path = module(item)
        if path in LONG_MODULES:
            return (0, LONG_MODULES.index(path), index)
        return (1 if path in slow_modules else 2, 0, index)

    items[:] = [item for _, item in sorted(enumerate(items), key=rank)]


def pytest_xdist_make_scheduler(config, log):
    """``--dist loadscope`` whose crashed test runs once more (``--reruns 1 --only-rerun "crashed while running"``).

    pytest-rerunfailures asks the scheduler to put a crashed test back with ``mark_test_pending``, which
    xdist's module scheduler does not implement, so the test was reported failed. It needs nothing done:
    when a worker dies, ``remove_node`` has already put its unfinished tests, the crashed one included,
    back in the queue for the next worker.
    """
    if config.getvalue("dist") != "loadscope":
        return None
    from collections import Counter

    from xdist.scheduler import LoadScopeScheduling

    reruns = int(config.getoption("reruns") or 0)
    crashes = Counter()

    class ModuleScheduling(LoadScopeScheduling):
        def mark_test_pending(self, item):
            """The crashed test is pending again already (see above)."""

        def remove_node(self, node):
            """As xdist's, but a test that crashed more often than it may rerun is not handed out again."""
            crashed = super().remove_node(node)
            if crashed is not None:
                crashes[crashed] += 1
                scope = self._split_scope(crashed)
                unit = self.workqueue.get(scope)
                if crashes[crashed] > reruns and unit is not None:
                    unit[crashed] = True  # reported failed by then; the module's other tests still run
                    if all(unit.values()):
                        del self.workqueue[scope]
            return crashed

    return ModuleScheduling(config, log)


def pytest_runtest_teardown(item):
    """A worker runs hundreds of tests in one process: give memory mappings back before the kernel's cap is near.

    The library trims its own stores and JAX's caches at half the cap on its next miss
    (:func:`inference.memo.trim_if_maps_run_short`); tests that compile outside the runner (NUTS fits,
    hand-jitted functions) are covered here, between tests, at 60 %.
    """
    from inference.memo import trim_if_maps_run_short

    trim_if_maps_run_short(0.6)


def pytest_unconfigure(config):
    folder = os.environ.get(_FAULT_DIR)
    if not os.environ.get("PYTEST_XDIST_WORKER") and folder:
        __import__("shutil").rmtree(folder, ignore_errors=True)
