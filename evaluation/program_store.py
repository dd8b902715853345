"""Decision loops kept on disk as exported StableHLO (``jax.export``), keyed by their content, for later processes.

JAX's persistent compilation cache (:mod:`inference.compilation_cache`) spares
a later process XLA's compilation, but not what comes before it: tracing the
loop's Python into a jaxpr and lowering it to StableHLO, which is most of what
a warm experiment waits for (the eight policies of a 3-run, 10-step stationary run,
in a process that has run one experiment: 5.5-5.8 s traced, 2.1 s read back, 2 cores). Here the runner's loop (:mod:`evaluation.runner`),
once traced, is exported (``jax.export.export``) and written to a file; a later
process that asks for the same loop reads the StableHLO back and only compiles
it (from the persistent cache when that holds it).

A stale program would be a wrong result, so the key is the loop's whole
content, as text (:func:`stable_text`):

- the code: a digest of every ``.py`` file of the four packages
  (:func:`code_digest`), the versions of every installed distribution, the
  platform and device, and JAX's tracing configuration (64-bit mode included);
- the loop function's own code (its module, name and bytecode);
- the arm beliefs' construction (:func:`inference.arms.construction_key`:
  the model, the back-end and every argument);
- the policy's structure (its class and static fields; its traced
  hyperparameters are arguments) and the arguments' tree, shapes and dtypes.

What cannot be written as such text is never stored, and the loop is traced as
before: a model, back-end, policy or function from outside the four packages
(code the digest does not cover), an object whose text is only its address,
an array over :data:`MAX_CONSTANT_BYTES`. The store is the persistent cache's
folder's ``exported/`` (one sub-folder per code digest; the newest
:data:`KEEP_DIGESTS` are kept) and is off when that cache is
(``AIF_CMAB_JAX_CACHE=off``). An entry that cannot be read is traced anew and
written again; a folder that cannot be written is skipped with one warning.
"""

import dataclasses
import functools
import hashlib
import importlib.metadata
import os
import pickle
import shutil
import tempfile
import types
import warnings
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from inference.memo import Same

#: The packages whose code :func:`code_digest` covers; functions and types from them may be key parts.
PACKAGES = ("bandits", "inference", "models", "evaluation")
#: Modules whose types may be key parts (their code is covered by the distributions' versions).
LIBRARIES = ("builtins", "numpy", "jax", "jaxlib", "ml_dtypes", "collections", "typing")
#: The largest array (bytes) a key holds by its digest; a loop that closes over a larger one is not stored.
MAX_CONSTANT_BYTES = 1 << 20
#: Code digests whose folders are kept (the newest by modification time); older ones are removed.
KEEP_DIGESTS = 4

_ROOT = Path(__file__).resolve().parent.parent
_WARNED: set = set()


@functools.cache
def code_digest(root: str | os.PathLike = _ROOT) -> str:
    """SHA-256 of the path and bytes of every ``.py`` file under ``root``'s four packages (:data:`PACKAGES`)."""
    digest = hashlib.sha256()
    base = Path(root)
    for package in PACKAGES:
        for path in sorted((base / package).rglob("*.py")):
            digest.update(str(path.relative_to(base)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


@functools.cache
def _distributions() -> str:
    names = {f"{d.metadata['Name']}=={d.version}" for d in importlib.metadata.distributions() if d.metadata["Name"]}
    return ";".join(sorted(names))


def environment_text() -> str:
    """The code, the installed versions, the device and JAX's tracing configuration, as one text."""
    from jax._src import config

    context = tuple(v for v in config.trace_context() if " at 0x" not in repr(v))
    device = jax.devices()[0]
    return repr((code_digest(), _distributions(), device.platform, device.device_kind, jax.config.jax_enable_x64, context))


def _in(module: str | None, roots) -> bool:
    return bool(module) and module.split(".")[0] in roots


def _type_text(cls) -> str | None:
    module = getattr(cls, "__module__", None)
    if not _in(module, PACKAGES + LIBRARIES):
        return None
    return f"{module}.{cls.__qualname__}"


def _code_text(code: types.CodeType) -> str:
    """A digest of ``code``'s bytecode and constants, nested functions' code included (their reprs hold addresses)."""
    consts = tuple(_code_text(c) if isinstance(c, types.CodeType) else repr(c) for c in code.co_consts)
    return hashlib.sha256(code.co_code + repr((consts, code.co_names, code.co_firstlineno)).encode()).hexdigest()[:32]


def _function_text(fn, seen) -> str | None:
    if not _in(getattr(fn, "__module__", None), PACKAGES):
        return None
    cells = tuple(c.cell_contents for c in fn.__closure__ or ())
    parts = [stable_text(v, seen) for v in (cells, fn.__defaults__, fn.__kwdefaults__)]
    if None in parts:
        return None
    return f"fn {fn.__module__}.{fn.__qualname__}:{_code_text(fn.__code__)}{tuple(parts)}"


def _treedef_text(treedef, seen) -> str | None:
    node = treedef.node_data()
    if node is None:
        return "*"
    cls, aux = node
    parts = [_type_text(cls), stable_text(aux, seen), *(_treedef_text(child, seen) for child in treedef.children())]
    if None in parts:
        return None
    return f"{parts[0]}[{parts[1]}]({','.join(parts[2:])})"


def stable_text(value, seen: frozenset = frozenset()) -> str | None:
    """``value`` as a text that names it in any process (equal texts, equal values), or ``None`` when it has none.

    Numbers, strings, ``None``, dtypes, containers of these, types and functions
    of the four packages (a function by its code and the values it closes
    over), their NamedTuples and dataclasses by their fields, small arrays by
    the digest of their bytes, pytree structures node by node. Anything else
    (an object known only by its address, a function from outside the packages)
    gives ``None``.
    """
    if id(value) in seen:  # a cycle
        return None
    seen = seen | {id(value)}
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes)):
        return repr(value)
    if isinstance(value, (np.generic, np.dtype)):
        return repr(value)
    if isinstance(value, type):
        return _type_text(value)
    if isinstance(value, (np.ndarray, jax.Array)):
        if value.nbytes > MAX_CONSTANT_BYTES:
            return None
        data = np.ascontiguousarray(np.asarray(value))
        return f"array({data.dtype.str},{data.shape},{hashlib.sha256(data.tobytes()).hexdigest()})"
    if isinstance(value, jax.tree_util.PyTreeDef):
        return _treedef_text(value, seen)
    if isinstance(value, types.FunctionType):
        return _function_text(value, seen)
    if isinstance(value, functools.partial):
        parts = [stable_text(v, seen) for v in (value.func, value.args, value.keywords)]
        return None if None in parts else f"partial{tuple(parts)}"
    if isinstance(value, Same):  # an identity key part (inference.memo): named by what it wraps
        return stable_text(value.obj, seen)
    if type(value) in (tuple, list):
        parts = [stable_text(v, seen) for v in value]
        return None if None in parts else f"{type(value).__name__}({','.join(parts)})"
    if type(value) in (set, frozenset):
        parts = [stable_text(v, seen) for v in value]
        return None if None in parts else f"{type(value).__name__}({','.join(sorted(parts))})"
    if type(value) is dict:
        parts = [(stable_text(k, seen), stable_text(v, seen)) for k, v in value.items()]
        return None if any(None in p for p in parts) else "dict(" + ",".join(sorted(f"{k}:{v}" for k, v in parts)) + ")"
    cls = _type_text(type(value)) if _in(type(value).__module__, PACKAGES) else None
    if cls is None:
        return None
    if isinstance(value, tuple) and hasattr(value, "_fields"):  # a NamedTuple of the packages
        fields = [(name, getattr(value, name)) for name in value._fields]
    elif dataclasses.is_dataclass(value):
        fields = [(f.name, getattr(value, f.name)) for f in dataclasses.fields(value)]
    else:
        return None
    parts = [stable_text(v, seen) for _, v in fields]
    return None if None in parts else f"{cls}(" + ",".join(f"{n}={p}" for (n, _), p in zip(fields, parts)) + ")"


def loop_key(function: Callable, arms, policy_key, args: tuple) -> str | None:
    """The digest that names the loop ``function`` of ``arms`` and ``policy_key`` for ``args``, or ``None`` (not stored)."""
    from inference.arms import construction_key

    if folder() is None:
        return None
    arms_key = construction_key(arms)
    if arms_key is None or policy_key is None:
        return None
    types_ = [jax.typeof(leaf) for leaf in jax.tree.leaves(args)]
    avals = tuple((tuple(t.shape), str(t.dtype), bool(getattr(t, "weak_type", False))) for t in types_)
    parts = (
        environment_text(),
        _function_text_code_only(function),
        stable_text(arms_key),
        stable_text(policy_key),
        stable_text(jax.tree.structure(args)),
        repr(avals),
    )
    if None in parts:
        return None
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()


def _function_text_code_only(fn) -> str | None:
    """The loop function by its code alone: what it closes over is the rest of the key (as in the in-process store)."""
    if not isinstance(fn, types.FunctionType) or not _in(fn.__module__, PACKAGES):
        return None
    return f"{fn.__module__}.{fn.__qualname__}:{_code_text(fn.__code__)}"


def folder() -> Path | None:
    """``exported/`` inside the persistent compilation cache's folder, or ``None`` when that cache is off."""
    from inference.compilation_cache import cache_folder

    base = cache_folder()
    return None if base is None else base / "exported"


def _entry(key: str) -> Path:
    return folder() / code_digest()[:16] / f"{key}.pkl"


def read(key: str):
    """``(exported, out_tree)`` stored under ``key``, or ``None`` (absent, unreadable or another key's)."""
    try:
        record = pickle.loads(_entry(key).read_bytes())
        if record.get("key") != key:
            return None
        return jax.export.deserialize(bytearray(record["exported"])), record["out_tree"]
    except Exception:  # absent, truncated, from another version: traced anew and written again
        return None


def write(key: str, exported, out_tree) -> None:
    """Store ``exported`` under ``key`` atomically (a temporary file, then a rename); on failure warn once and go on."""
    path = _entry(key)
    try:
        new_digest = not path.parent.exists()
        path.parent.mkdir(parents=True, exist_ok=True)
        data = pickle.dumps({"key": key, "exported": bytes(exported.serialize()), "out_tree": out_tree})
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
        if new_digest:
            _prune(path.parent.parent)
    except (OSError, pickle.PicklingError, TypeError, AttributeError) as err:
        if str(path.parent) not in _WARNED:
            _WARNED.add(str(path.parent))
            reason = getattr(err, "strerror", None) or err
            warnings.warn(f"cannot keep traced loops in {path.parent} ({reason}); they are traced anew in later processes", stacklevel=3)


def _export(function: Callable, args: tuple, donate: bool = True):
    """``(exported, out_tree)``: ``function`` traced for ``args`` and exported over flat lists of arrays, read back from its bytes."""
    in_tree = jax.tree.structure(args)
    out = {}

    def flat(*leaves):
        result = function(*jax.tree.unflatten(in_tree, leaves))
        leaves_out, out["tree"] = jax.tree.flatten(result)
        return leaves_out

    donated = tuple(range(len(jax.tree.leaves(args[0])))) if donate else ()
    exported = jax.export.export(jax.jit(flat, donate_argnums=donated))(*jax.tree.leaves(args))
    return jax.export.deserialize(exported.serialize()), out["tree"]


def _prune(base: Path) -> None:
    """Remove the folders of all but the newest :data:`KEEP_DIGESTS` code digests."""
    folders = sorted((p for p in base.iterdir() if p.is_dir()), key=lambda p: p.stat().st_mtime, reverse=True)
    for old in folders[KEEP_DIGESTS:]:
        shutil.rmtree(old, ignore_errors=True)


def compile_loop(function: Callable, args: tuple, key: str | None, *, donate: bool = True):
    """``jax.jit(function, donate_argnums=0)`` compiled for ``args``: from the exported program under ``key`` when stored.

    On a miss the loop is traced and exported once (arguments and results as
    flat lists of arrays), written under ``key``, and compiled from its
    StableHLO as a hit would be, so both give the same program. ``key=None``
    traces and compiles as ``jax.jit`` does. ``donate=False`` donates nothing
    (its key must differ from a donating loop's: :func:`evaluation.compiled_programs.compiled_loop` sees to it).
    """
    donated = (0,) if donate else ()
    if key is None:
        return jax.jit(function, donate_argnums=donated).lower(*args).compile()
    stored = read(key)
    if stored is None:
        try:
            stored = _export(function, args, donate)
        except Exception:  # a program jax.export cannot write (an unsupported custom call): traced as jax.jit does
            return jax.jit(function, donate_argnums=donated).lower(*args).compile()
        write(key, *stored)
    exported, out_tree = stored

    def call(*arguments):
        return jax.tree.unflatten(out_tree, exported.call(*jax.tree.leaves(arguments)))

    return jax.jit(call, donate_argnums=donated).lower(*args).compile()
