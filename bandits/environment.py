"""The bandit environment: per step, one pixel per arm, its context, outcome and psi.

At step ``t`` every arm ``k`` shows the context of a pixel drawn uniformly from
its pool. Choosing arm ``k`` yields

- ``label`` mode (the paper's): the drawn pixel's label;
- ``model`` mode (a well-specified bandit): a draw from ``softmax(Theta*_k^T x~)``.

The draws for all arms are made whether or not an arm is chosen, so every
policy of an experiment sees the same pixels and outcomes (common random
numbers). ``psi_{k,t} = p(f_p(t) | Theta*_k, x_{k,t})`` always uses ``Theta*``.
"""

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import Array

from bandits.instance import BanditInstance
from bandits.outcome_modes import MODES, check_mode
from models.layout import logits

__all__ = ["MODES", "EnvironmentArrays", "StepDraw", "check_mode", "draw_experiment", "draw_step"]


class EnvironmentArrays(NamedTuple):
    """An instance as device arrays (a pytree)."""

    theta: Array  # (K, C + 1, F)
    contexts: Array  # (K, P, C)
    labels: Array  # (K, P)
    n_pixels: Array  # (K,)

    @classmethod
    def from_instance(cls, instance: BanditInstance, dtype=None) -> "EnvironmentArrays":
        """The instance's pools, labels and Theta* as JAX arrays of ``dtype`` (the default float type otherwise)."""
        dtype = dtype or jnp.result_type(float)
        return cls(
            jnp.asarray(instance.theta, dtype),
            jnp.asarray(instance.contexts, dtype),
            jnp.asarray(instance.labels, jnp.int32),
            jnp.asarray(instance.n_pixels, jnp.int32),
        )


class StepDraw(NamedTuple):
    """What the environment holds at one step (leading axes added by batching)."""

    pixel: Array  # (K,) int
    contexts: Array  # (K, C)
    outcomes: Array  # (K,) int, the outcome each arm would give
    psi: Array  # (K,) p(f_p | Theta*_k, x_k)


def draw_step(key: Array, env: EnvironmentArrays, target: Array, mode: str = "label") -> StepDraw:
    """Draw one pixel per arm and the outcome each arm would give.

    Parameters
    ----------
    key : PRNG key
    env : EnvironmentArrays
    target : int scalar, the preferred label ``f_p`` of this step
    mode : {"label", "model"}
    """
    check_mode(mode)
    key_pixel, key_outcome = jax.random.split(key)
    n_arms = env.theta.shape[0]
    u = jax.random.uniform(key_pixel, (n_arms,), dtype=env.contexts.dtype)
    pixel = jnp.minimum(jnp.floor(u * env.n_pixels).astype(jnp.int32), env.n_pixels - 1)
    arms = jnp.arange(n_arms)
    contexts = env.contexts[arms, pixel]
    z = logits(env.theta, contexts)
    if mode == "label":
        outcomes = env.labels[arms, pixel]
    else:
        outcomes = jax.random.categorical(key_outcome, z, axis=-1).astype(jnp.int32)
    psi = jax.nn.softmax(z, axis=-1)[:, target]
    return StepDraw(pixel, contexts, outcomes, psi)


def draw_experiment(key: Array, env: EnvironmentArrays, targets: Array, n_runs: int, mode: str = "label") -> StepDraw:
    """All draws of an experiment: fields with leading axes ``(run, step)``.

    Run ``r`` and step ``t`` use ``fold_in(fold_in(key, r), t)``, so a run's
    draws do not depend on how many runs or steps are drawn beside it.
    """
    check_mode(mode)
    return _draw_all(key, env, jnp.asarray(targets), n_runs, mode)


# One jitted program at module level, so JAX's in-memory cache (keyed by the function object, the static arguments
# and the arguments' shapes) serves every later experiment of these sizes without tracing or lowering again. The
# scene's arrays are arguments, not constants folded into the program: XLA compiles the same program for every
# instance of these shapes (in seconds less), and the persistent cache serves them all.
@functools.partial(jax.jit, static_argnames=("n_runs", "mode"))
def _draw_all(key: Array, env: EnvironmentArrays, targets: Array, n_runs: int, mode: str) -> StepDraw:
    def one_run(run_key):
        steps = jnp.arange(targets.shape[0])
        return jax.vmap(lambda t, f: draw_step(jax.random.fold_in(run_key, t), env, f, mode))(steps, targets)

    run_keys = jax.vmap(lambda r: jax.random.fold_in(key, r))(jnp.arange(n_runs))
    return jax.vmap(one_run)(run_keys)
