"""The runner's in-process memory of compiled decision loops, reused by later experiments that ask for the same.

JAX's persistent cache (:mod:`inference.compilation_cache`) saves XLA's
compilation across processes, but every experiment still traced and lowered
its decision loop anew: the runner built a new closure per call, so JAX's own
caches, which key on the function object, never matched, and tracing a
belief-based policy's loop is most of what a warm experiment waits for. Here
a loop is compiled once per process for each

``(arm beliefs, policy structure, shapes and dtypes of the arguments)``

and reused by every later experiment that asks for the same: another
instance, seed, horizon, preference schedule or policy hyperparameter (all
arguments of the loop, not constants in it), e.g. the paper's stationary
(100 steps) and dynamic (150 steps) scenarios, the cells of a sweep or the
settings of the initial trials. The arm beliefs are one object per set of
arguments (:func:`inference.arms.arm_beliefs`), which makes them a key.

A loop built here comes from :mod:`evaluation.program_store` when an
earlier process exported it under the same content key (then only XLA's
compilation is left, itself from the persistent cache), and is exported there
otherwise. A policy object that is neither a registered pytree nor hashable is never
shared. A kept executable holds its machine code in memory mappings, which
Linux caps per process: when the process holds more than half the cap, the
next miss drops the older half of the loops and arm beliefs kept here, and
JAX's caches (:func:`inference.memo.trim_if_maps_run_short`). :func:`clear`
forgets everything (the bench does, before it times a cold compilation).
"""

import time
from collections import OrderedDict
from collections.abc import Callable, Hashable

import jax
import jax.numpy as jnp

from evaluation import program_store
from inference.memo import Same, hashable, remember

#: Most compiled loops kept (least recently used dropped first); each holds an XLA executable (about 20 MB of
#: memory for a belief-based policy's loop at the test sizes, measured).
MAX_PROGRAMS = 64

_PROGRAMS: OrderedDict = OrderedDict()


def policy_key(policy, treedef, traced: bool) -> Hashable | None:
    """What identifies ``policy``'s loop: its pytree structure when its hyperparameters are traced, else the object by value."""
    key = ("traced", treedef) if traced else ("constant", policy)
    return key if hashable(key) else None


def policy_arguments(policy, dtype) -> tuple[list, object, bool]:
    """``(hyper, treedef, traced)``: how ``policy`` enters a compiled loop.

    A registered policy (a pytree) enters as an argument, its hyperparameters traced values of ``dtype``
    (:func:`bandits.policies.base.traced_hyperparameters`); any other object is a compile-time constant
    (``traced`` False, no arguments). :func:`policy_from_arguments` rebuilds it inside the loop.
    """
    leaves, treedef = jax.tree.flatten(policy)
    traced = not (len(leaves) == 1 and leaves[0] is policy)
    return ([jnp.asarray(leaf, dtype) for leaf in leaves] if traced else []), treedef, traced


def policy_from_arguments(policy, treedef, traced: bool, hyper: list):
    """The policy inside the loop: rebuilt from its traced hyperparameters, or the constant itself."""
    return jax.tree.unflatten(treedef, hyper) if traced else policy


def compiled_loop(function: Callable, arms, policy: Hashable | None, args: tuple, *, donate: bool = True):
    """``jax.jit(function, donate_argnums=0)`` lowered and compiled for ``args``, or the loop compiled before for the same request.

    Returns ``(compiled, seconds)``: the executable and the seconds spent
    tracing and compiling it now (0 when it was reused). ``policy=None``
    (from :func:`policy_key`) compiles without remembering. ``policy`` names
    everything ``function`` closes over besides ``arms`` (the runner: the
    policy's structure; the replay: the approximation and the target
    policies). ``donate=False`` donates no argument (a program whose first
    argument is not a state it returns).
    """
    avals = tuple((leaf.shape, str(leaf.dtype)) for leaf in jax.tree.leaves(args))
    key = None if policy is None else (Same(arms), policy, jax.tree.structure(args), avals, jax.config.jax_enable_x64, donate)
    seconds = 0.0

    def build():
        nonlocal seconds
        start = time.perf_counter()
        named = policy if donate else ("no donation", policy)  # a donating program and one that is not differ
        stored = None if key is None else program_store.loop_key(function, arms, named, args)
        program = program_store.compile_loop(function, args, stored, donate=donate)
        seconds = time.perf_counter() - start
        return program

    return remember(_PROGRAMS, MAX_PROGRAMS, key, build), seconds


def clear() -> None:
    """Forget every remembered loop and arm belief (the next experiment traces and compiles anew)."""
    from inference.arms import forget_arm_beliefs

    _PROGRAMS.clear()
    forget_arm_beliefs()


def counts() -> dict:
    """How many loops and arm beliefs are remembered now: ``{"programs": int, "arm_beliefs": int}``."""
    from inference.arms import remembered_arm_beliefs

    return {"programs": len(_PROGRAMS), "arm_beliefs": remembered_arm_beliefs()}
