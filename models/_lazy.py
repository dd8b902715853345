"""Package namespaces that import each public name from its module on first use (PEP 562).

``import bandits`` (or ``evaluation``, ``inference``) then costs nothing: JAX,
NumPyro and the models are imported when a name is first used, so the CLI
builds its parser and answers ``--help`` without them. The registries that
are data (back-ends, EFE approximations, policies) name their objects as
``"module:attribute"`` and resolve them with :func:`load`. No import changes a
JAX setting: precision is an argument of the entry points (:mod:`models.precision`).
"""

import importlib
import sys


def lazy_exports(package: str, exports: dict[str, str]):
    """``(__getattr__, __dir__)`` for ``package``, whose public names live in the modules ``exports`` maps them to."""

    def __getattr__(name: str):
        module = exports.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(exports))

    return __getattr__, __dir__


def load(factory):
    """The object a registry entry names: ``"module:attribute"`` imported now, or ``factory`` itself when it is not a string."""
    if not isinstance(factory, str):
        return factory
    module, _, attribute = factory.partition(":")
    return getattr(importlib.import_module(module), attribute)


def register_entry(table: dict, name: str, entry, kind: str, *, replace: bool = False):
    """Add ``entry`` to the registry ``table`` under ``name``; ``kind`` names the entry type in messages ("a policy").

    Raises
    ------
    ValueError
        If ``entry`` is not of the table's entry type (the type of its entries), or ``name`` is taken by
        another entry and ``replace`` is False.
    """
    entry_type = type(next(iter(table.values())))
    if not isinstance(entry, entry_type):
        raise ValueError(f"{kind} is registered as {entry_type.__name__}, got {type(entry).__name__}")
    if name in table and not replace and table[name] != entry:
        raise ValueError(f"{kind} called {name!r} is registered already (pass replace=True)")
    table[name] = entry
    return entry
