"""Precision is an argument: importing the packages switches nothing, and the entry points compute in float64 by default."""

import os
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

from models import check_precision, computing_in, with_precision


def _fresh(code: str) -> str:
    env = {k: v for k, v in os.environ.items() if k != "JAX_ENABLE_X64"}  # JAX's own default: 32-bit
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env, timeout=300).stdout


def test_importing_the_packages_changes_no_jax_setting_and_the_agent_still_computes_in_float64():
    out = _fresh(
        "import jax, numpy as np\n"
        "import models, inference, bandits, evaluation, bandits.scene.ground_truth, evaluation.bench\n"
        "from bandits import Agent\n"
        "before = jax.config.jax_enable_x64\n"
        "agent = Agent(3, 2, ['a', 'b', 'c'], policy='aif', preference='b')\n"
        "x = np.random.default_rng(0).normal(size=(3, 2))\n"
        "arm = agent.decide(jax.random.PRNGKey(0), x)\n"
        "agent.observe(arm, x[arm], 1)\n"
        "print(before, jax.config.jax_enable_x64, agent.state.mean.dtype, agent.belief.cov.dtype)\n"
        "f32 = Agent(3, 2, ['a', 'b', 'c'], precision='float32')\n"
        "f32.observe(0, x[0], 1)\n"
        "print(f32.state.mean.dtype)\n"
    )
    assert out.split() == ["False", "False", "float64", "float64", "float32"]


def test_computing_in_is_a_context_and_with_precision_reads_the_argument():
    @with_precision
    def zeros(n, *, precision="float64"):
        return jnp.zeros(n).dtype

    assert zeros(2) == jnp.float64 and zeros(2, precision="float32") == jnp.float32
    with computing_in("float32"):
        assert jnp.ones(1).dtype == jnp.float32
    assert jax.config.jax_enable_x64  # this session's setting (tests/conftest.py) is back
    with pytest.raises(ValueError, match="unknown precision 'float16'; choose one of float64, float32"):
        check_precision("float16")
