"""Remembering pure objects by their arguments, so that JAX's caches, which key on function identity, serve later callers.

JAX reuses a trace and a compilation only for the same function object. An
object of pure functions rebuilt for every call (the arm beliefs of each
experiment or Agent, a policy's EFE integrals) therefore retraces what an
identical earlier one already traced. Remembering such objects by their
arguments gives later callers the very same functions.

Keys hold registry entries themselves, wrapped in :class:`Same` (identity,
not equality), so a model or back-end registered anew under an old name never
matches an object built from the old entry. A key that cannot be hashed
builds anew every time.
"""

import threading
from collections import OrderedDict
from collections.abc import Callable


class Same:
    """A key part that matches only the very object it wraps (identity, not equality)."""

    __slots__ = ("obj",)

    def __init__(self, obj):
        self.obj = obj

    def __hash__(self):
        return id(self.obj)

    def __eq__(self, other):
        return isinstance(other, Same) and other.obj is self.obj

    def __repr__(self):
        return f"Same({self.obj!r})"


def hashable(key) -> bool:
    """Whether ``key`` can be a dictionary key."""
    try:
        hash(key)
    except TypeError:
        return False
    return True


def frozen(value):
    """``value`` with every dict turned into a sorted tuple of items (recursively), so equal options give equal keys."""
    if isinstance(value, dict):
        return tuple(sorted((k, frozen(v)) for k, v in value.items()))
    return value


#: Guards every store's reads and writes (sweep cells may run in threads); ``build()`` runs outside it, so two threads
#: may both build an object on a simultaneous miss, and the first stored is kept.
_LOCK = threading.Lock()


def remember(store: OrderedDict, limit: int, key, build: Callable):
    """``store[key]``, made by ``build()`` on a miss; the least recently used entries beyond ``limit`` are dropped.

    A key that is ``None`` or cannot be hashed is never stored: ``build()`` every time.
    """
    if key is None or not hashable(key):
        return build()
    with _LOCK:
        if key in store:
            store.move_to_end(key)
            return store[key]
    value = build()
    with _LOCK:
        value = store.setdefault(key, value)
        while len(store) > limit:
            store.popitem(last=False)
    return value
