"""Package namespaces that import each public name from its module on first use (PEP 562).

``import bandits`` (or ``evaluation``, ``inference``) then costs nothing: JAX,
NumPyro and the models are imported when a name is first used, so the CLI
builds its parser and answers ``--help`` without them. No import changes a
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
