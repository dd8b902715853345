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

import functools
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

#: Every store :func:`remember` has used, so that a miss can trim them all when memory mappings run short.
_STORES: dict[int, OrderedDict] = {}

#: The share of the process's memory-map limit past which a miss first drops the older half of every store.
MAP_SHARE = 0.5

#: The most memory mappings taken to be added between two calls of :func:`trim_if_maps_run_short` (one build of a
#: store, one test of the suite). Counting them reads ``/proc/self/maps``, which the kernel writes out line by line:
#: about 50 ms at 30,000 mappings, 25 s of the suite's CPU when every call counted. A call counts only when the
#: last count plus this many per call since could have passed its share; the mean measured is about 640 per test
#: (44,399 after 69 tests with everything kept), so the bound leaves the cap (100 %) far from the share (50-60 %).
MAPS_PER_CALL = 2000

#: The last count of mappings (``None``: not counted yet) and the calls since.
_LAST_COUNT = {"used": None, "calls": 0}


@functools.cache
def map_limit() -> int | None:
    """The most memory mappings this process may hold (Linux's ``vm.max_map_count``), or ``None`` where it is not known."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            return int(f.read())
    except (OSError, ValueError):
        return None


def maps_in_use() -> int | None:
    """How many memory mappings this process holds now (lines of ``/proc/self/maps``), or ``None`` where it is not known."""
    try:
        with open("/proc/self/maps", "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def trim_if_maps_run_short(share: float = MAP_SHARE) -> bool:
    """When the process holds more than ``share`` of its memory-map limit: drop the older half of every store and JAX's caches.

    Why: each compiled XLA:CPU executable keeps its machine code in memory
    mappings (hundreds for a belief-based policy's loop), freed only when the
    executable is, and JAX's own caches keep every executable it compiled
    (until :func:`jax.clear_caches`) besides the ones stored here. Linux caps
    a process at ``vm.max_map_count`` mappings (65,530 by default); past the
    cap LLVM's allocations fail ("LLVM compilation error: Cannot allocate
    memory", "Failed to materialize symbols") or the process aborts, which is
    what two full test runs met. Measured in one test process after 69 tests:
    44,399 mappings with everything kept, 12,897 with these stores emptied
    after each test, 8,350 with JAX's caches cleared too. Clearing JAX's
    caches costs later calls a new trace (the persistent cache still spares
    the compilation), so it happens only here. The mappings are counted only
    when they could have passed the share since the last count, each call
    taken to add at most :data:`MAPS_PER_CALL`. Returns whether it trimmed.
    """
    limit = map_limit()
    if limit is None:
        return False
    with _LOCK:
        last, calls = _LAST_COUNT["used"], _LAST_COUNT["calls"] + 1
        if last is not None and last + calls * MAPS_PER_CALL <= share * limit:
            _LAST_COUNT["calls"] = calls
            return False  # cannot have passed the share since the last count
    used = maps_in_use()
    with _LOCK:
        _LAST_COUNT.update(used=used, calls=0)
    if used is None or used <= share * limit:
        return False
    import gc

    import jax

    with _LOCK:
        for store in _STORES.values():
            for _ in range((len(store) + 1) // 2):
                store.popitem(last=False)
    jax.clear_caches()
    gc.collect()
    with _LOCK:
        _LAST_COUNT.update(used=None, calls=0)  # count again next time: the trim gave back an unknown number
    return True


def remember(store: OrderedDict, limit: int, key, build: Callable):
    """``store[key]``, made by ``build()`` on a miss; the least recently used entries beyond ``limit`` are dropped.

    A key that is ``None`` or cannot be hashed is never stored: ``build()`` every time. Before building, a
    miss first trims every store while the process's memory mappings run short (:func:`trim_if_maps_run_short`).
    """
    if key is None or not hashable(key):
        return build()
    with _LOCK:
        _STORES.setdefault(id(store), store)
        if key in store:
            store.move_to_end(key)
            return store[key]
    trim_if_maps_run_short()
    value = build()
    with _LOCK:
        value = store.setdefault(key, value)
        while len(store) > limit:
            store.popitem(last=False)
    return value
