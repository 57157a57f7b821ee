"""Names a package exports, imported from their modules on first use (PEP 562).

A package whose modules pull in heavy libraries (numba, the MCAP reader, python-can) exports
their names without importing them, so that a command starts with only what it uses::

    _LAZY = {"StrutModel": "strut", "friction_force": "friction"}
    __getattr__ = lazy_exports(__name__, _LAZY)

The names are also imported under ``TYPE_CHECKING`` for type checkers. This module sits beside
``rigctl._toml``, below every layer, and imports nothing of rigctl.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any


def lazy_exports(package: str, modules: Mapping[str, str]) -> Callable[[str], Any]:
    """The module ``__getattr__`` of ``package``: each name in ``modules`` (name -> the
    package's module that defines it) is imported from that module when first read; any other
    name is an ``AttributeError``, as for a module without one."""

    def __getattr__(name: str) -> Any:
        if name in modules:
            return getattr(importlib.import_module(f"{package}.{modules[name]}"), name)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    return __getattr__
