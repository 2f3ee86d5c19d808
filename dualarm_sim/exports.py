"""A package's public names, each imported from its module on first use.

A package's ``__init__`` names its API in one dict and hands it here::

    __getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())

so that importing a package loads nothing slow (rclpy, matplotlib, numba) until a name is used,
and a module of a layer can be imported without its neighbours.
"""

from __future__ import annotations

import importlib


def lazy_exports(package: str, exports: dict[str, str], namespace: dict):
    """``(__getattr__, __dir__)`` for ``package``: ``exports`` maps each public name to the
    submodule (relative, ``"cli"``) that defines it; a name, once imported, is kept in
    ``namespace`` (the package's globals)."""
    def __getattr__(name: str):
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{exports[name]}", package), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(exports))

    return __getattr__, __dir__
