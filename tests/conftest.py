"""Test session set-up (float64, a private instance cache, the persistent compilation cache) and shared fixtures.

Helpers that tests import live in ``tests/helpers`` (on the path through ``pythonpath`` in pyproject.toml).
"""

import os

os.environ.setdefault("JAX_ENABLE_X64", "1")
# Compiling is most of the suite's time: XLA's CPU back-end optimises at LLVM level 1 here (the default is 2).
# The HLO programs are the same; level 1 compiles a belief-based policy's loop about 30 % faster and runs it
# about 5 % slower (measured on 2 cores). Set XLA_FLAGS to choose otherwise; subprocesses (the CLI, the docs
# build's notebooks) inherit it.
if "xla_backend_optimization_level" not in os.environ.get("XLA_FLAGS", ""):
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_backend_optimization_level=1").strip()
os.environ.setdefault("MPLBACKEND", "Agg")
# Compilations persist across test runs in the user cache folder (inference.compilation_cache);
# the default instance is built once per test session into a private cache (not ~/.cache).
from inference.compilation_cache import cache_folder, enable_compilation_cache  # noqa: E402

os.environ.setdefault("AIF_CMAB_JAX_CACHE", str(cache_folder() or "off"))
os.environ.setdefault("AIF_CMAB_CACHE", __import__("tempfile").mkdtemp(prefix="aif-cmab-cache-"))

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
