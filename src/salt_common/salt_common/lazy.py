"""Lazy package exports (PEP 562): a package names its public objects, each loaded on first use."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, modules: dict[str, str]) -> tuple[list[str], Callable[[str], Any]]:
    """(``__all__``, the module ``__getattr__``) for ``package``: ``modules`` maps each submodule to the names it
    exports, space-separated. Importing the package imports none of its modules (nor rclpy: the stage
    cores are pure); a name is imported from its module on first use."""
    exports = {name: module for module, names in modules.items() for name in names.split()}

    def getattr_(name: str) -> Any:
        if name not in exports:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(f"{package}.{exports[name]}"), name)

    return sorted(exports), getattr_
