"""A package's public names, each imported from its module on first use.

A package's ``__init__`` states its API in one call, each submodule with the names it gives::

    public_api(globals(), {"chain": ("MultiArmSystem",), "arm": ("PlanarArm",)})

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


def public_api(namespace: dict, modules: dict[str, tuple[str, ...]]) -> None:
    """Give the package whose globals are ``namespace`` the public names of ``modules`` (each
    submodule, relative and possibly dotted (``"params.scenario"``), -> the names it defines),
    each imported on first use: sets the package's ``__all__`` (sorted), ``__getattr__`` and
    ``__dir__``. A name given by two modules is a mistake and raises ``ValueError``."""
    exports = {}
    for module, names in modules.items():
        if isinstance(names, str):
            raise TypeError(f"{namespace['__name__']}: the names of {module!r} are a tuple, not the string {names!r}")
        for name in names:
            if name in exports:
                raise ValueError(f"{namespace['__name__']}: {name!r} is given by both "
                                 f"{exports[name]!r} and {module!r}")
            exports[name] = module
    namespace["__all__"] = sorted(exports)
    namespace["__getattr__"], namespace["__dir__"] = lazy_exports(namespace["__name__"], exports, namespace)
