"""The docs build's notebook cache is keyed by what the notebooks' outputs depend on (``docs/notebook_cache.py``)."""

import os
import shutil

import helpers
from helpers import ROOT

notebook_cache = helpers.notebook_cache()


def _checkout(tmp_path):
    """A copy of the four packages and pyproject.toml, without their compiled files."""
    root = tmp_path / "checkout"
    for name in notebook_cache.SOURCES:
        shutil.copytree(ROOT / name, root / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", root / "pyproject.toml")
    return root


def test_the_key_follows_every_package_file_and_the_steering_environment(tmp_path):
    root = _checkout(tmp_path)
    env = {"XLA_FLAGS": "--xla_backend_optimization_level=1", "PYTHONHASHSEED": "0", "HOME": "/nowhere"}
    key = notebook_cache.execution_key(root, env)
    assert len(key) == 16 and key == notebook_cache.execution_key(root, dict(env))

    # any file of the packages, code or data, and pyproject.toml; the key returns with the file
    for relative in ("bandits/efe.py", "evaluation/scenario_files/stationary.toml", "bandits/scene/data/endmembers.csv", "pyproject.toml"):
        path = root / relative
        original = path.read_bytes()
        path.write_bytes(original + b"\n")
        assert notebook_cache.execution_key(root, env) != key, relative
        path.write_bytes(original)
        assert notebook_cache.execution_key(root, env) == key, relative
    # a compiled file is not a source
    (root / "bandits" / "__pycache__").mkdir(exist_ok=True)
    (root / "bandits" / "__pycache__" / "efe.cpython-312.pyc").write_bytes(b"x")
    assert notebook_cache.execution_key(root, env) == key

    steering = {"XLA_FLAGS": "", "PYTHONHASHSEED": "1", "JAX_ENABLE_X64": "0", "AIF_CMAB_SCENARIOS": "/s", "AIF_CMAB_MEMORY_LIMIT": "1G"}
    for name, value in steering.items():
        assert notebook_cache.execution_key(root, {**env, name: value}) != key, name
    locations = {
        "AIF_CMAB_CACHE": "/c",
        "AIF_CMAB_JAX_CACHE": "off",
        "AIF_CMAB_NB_CACHE": "/n",
        "AIF_CMAB_QUICK": "1",
        "AIF_CMAB_TEST_FAULT_DIR": "/t",
        "AIF_CMAB_REQUIRE_BROWSER": "1",
        "JAX_COMPILATION_CACHE_DIR": "/j",
        "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "0",
        "MPLBACKEND": "Agg",
        "PYTEST_XDIST_WORKER": "gw1",
    }
    for name, value in locations.items():
        assert notebook_cache.execution_key(root, {**env, name: value}) == key, name


def test_the_folder_is_one_per_key_and_size_and_keeps_the_newest_four(tmp_path):
    root = _checkout(tmp_path)
    env = {"AIF_CMAB_CACHE": str(tmp_path / "cache")}
    quick = notebook_cache.cache_path(True, root, env)
    full = notebook_cache.cache_path(False, root, env)
    key = notebook_cache.execution_key(root, env)
    assert quick == tmp_path / "cache" / "notebooks" / key / "quick" and quick.is_dir()
    assert full == quick.parent / "full" and full.is_dir()

    base = quick.parent.parent
    for age, old in enumerate(["a" * 16, "b" * 16, "c" * 16, "d" * 16, "e" * 16]):
        (base / old / "quick").mkdir(parents=True)
        os.utime(base / old, (1000.0 + age, 1000.0 + age))  # older than the key just used
    assert notebook_cache.cache_path(True, root, env) == quick
    assert sorted(p.name for p in base.iterdir()) == sorted([key, "c" * 16, "d" * 16, "e" * 16])

    # AIF_CMAB_NB_CACHE names the folder itself and nothing beside it is removed
    named = tmp_path / "mine"
    (tmp_path / "neighbour").mkdir()
    assert notebook_cache.cache_path(True, root, {**env, "AIF_CMAB_NB_CACHE": str(named)}) == named and named.is_dir()
    assert (tmp_path / "neighbour").is_dir()


def test_an_unusable_cache_folder_falls_back_to_the_checkout_and_says_so(tmp_path, capsys):
    root = _checkout(tmp_path)
    blocker = tmp_path / "a-file"
    blocker.write_text("")  # notebooks/ would have to be made inside a file
    path = notebook_cache.cache_path(True, root, {"AIF_CMAB_CACHE": str(blocker)})
    key = notebook_cache.execution_key(root, {"AIF_CMAB_CACHE": str(blocker)})
    assert path == root / ".jupyter_cache" / key / "quick" and path.is_dir()
    assert f"{blocker / 'notebooks'} is not usable" in capsys.readouterr().err
