"""The runner's in-process memory of what it built: arm beliefs and compiled decision loops, reused by equal requests.

JAX's persistent cache (:mod:`inference.compilation_cache`) saves XLA's
compilation across processes, but every experiment still traced and lowered
its decision loop anew: the runner built a new closure per call, so JAX's own
caches, which key on the function object, never matched. Tracing a
belief-based policy's loop is most of what a warm experiment waits for. Here
a loop is compiled once per process for each

``(arm beliefs, policy structure, shapes and dtypes of the arguments)``

and reused by every later experiment that asks for the same: another
instance, seed, horizon, preference schedule or policy hyperparameter (those
are arguments, not constants), e.g. the paper's stationary (100 steps) and
dynamic (150 steps) scenarios, the cells of a sweep or the settings of the
initial trials. For that the arm beliefs are made once per set of
arguments too (:func:`cached_arm_beliefs`): they are pure functions of their
sizes, prior and options, so one object serves every experiment that asks
for them, and the loop's cache can key on its identity.

What cannot be a key is never shared: an unhashable option, a model's or a
back-end's registry entry replaced since (keys hold the entries themselves,
compared by identity), a policy object that is not a registered pytree and
not hashable. :func:`clear` forgets everything (the bench does, before it
times a cold compilation).
"""

from collections import OrderedDict
from collections.abc import Callable, Hashable

import jax

#: Most compiled loops kept (least recently used dropped first); each holds an XLA executable of a few MB.
MAX_PROGRAMS = 64
#: Most arm-belief objects kept.
MAX_ARM_BELIEFS = 32

_PROGRAMS: OrderedDict = OrderedDict()
_ARM_BELIEFS: OrderedDict = OrderedDict()


class Same:
    """A key part that matches only the very object it wraps (identity, not equality), so a replaced entry never matches."""

    __slots__ = ("obj",)

    def __init__(self, obj):
        self.obj = obj

    def __hash__(self):
        return id(self.obj)

    def __eq__(self, other):
        return isinstance(other, Same) and other.obj is self.obj


def _hashable(key) -> bool:
    try:
        hash(key)
    except TypeError:
        return False
    return True


def _remember(store: OrderedDict, limit: int, key, build: Callable):
    """``store[key]``, built by ``build()`` on a miss; ``key=None`` builds without storing."""
    if key is None:
        return build()
    if key in store:
        store.move_to_end(key)
        return store[key]
    value = store[key] = build()
    while len(store) > limit:
        store.popitem(last=False)
    return value


def cached_arm_beliefs(build: Callable, **arguments):
    """``build(**arguments)`` (:func:`inference.arms.arm_beliefs`), the same object for equal arguments.

    Dict-valued arguments count by their items; the model and the back-end are
    counted by their registry entries (:class:`Same`), so registering a new
    model or back-end under an old name builds anew. Arguments that cannot be
    hashed build every time.
    """
    from inference.backends import BACKENDS
    from models import get_model

    def frozen(value):
        return tuple(sorted((k, frozen(v)) for k, v in value.items())) if isinstance(value, dict) else value

    parts = tuple(sorted((name, frozen(value)) for name, value in arguments.items() if name != "model"))
    key = (Same(get_model(arguments.get("model"))), Same(BACKENDS.get(arguments["backend"])), jax.config.jax_enable_x64, parts)
    return _remember(_ARM_BELIEFS, MAX_ARM_BELIEFS, key if _hashable(key) else None, lambda: build(**arguments))


def policy_key(policy, treedef, traced: bool) -> Hashable | None:
    """What identifies ``policy``'s compiled loop: its pytree structure when its hyperparameters are traced, else the object by value."""
    key = ("traced", treedef) if traced else ("constant", policy)
    return key if _hashable(key) else None


def compiled_loop(function: Callable, arms, policy: Hashable | None, args: tuple):
    """``jax.jit(function, donate_argnums=0)`` lowered and compiled for ``args``, or the loop compiled before for the same request.

    Returns ``(compiled, seconds)``: the executable and the seconds spent
    tracing and compiling it now (0 when it was reused).
    """
    import time

    avals = tuple((leaf.shape, str(leaf.dtype)) for leaf in jax.tree.leaves(args))
    key = None if policy is None else (Same(arms), policy, jax.tree.structure(args), avals, jax.config.jax_enable_x64)
    seconds = 0.0

    def build():
        nonlocal seconds
        start = time.perf_counter()
        program = jax.jit(function, donate_argnums=0).lower(*args).compile()
        seconds = time.perf_counter() - start
        return program

    return _remember(_PROGRAMS, MAX_PROGRAMS, key if key is not None and _hashable(key) else None, build), seconds


def clear() -> None:
    """Forget every remembered loop and arm belief (the next experiment traces and compiles anew)."""
    _PROGRAMS.clear()
    _ARM_BELIEFS.clear()


def counts() -> dict:
    """How many loops and arm beliefs are remembered now: ``{"programs": int, "arm_beliefs": int}``."""
    return {"programs": len(_PROGRAMS), "arm_beliefs": len(_ARM_BELIEFS)}
