"""Lazy re-exports for package facades (PEP 562): names imported from their modules on first
use, so importing the package loads none of them.

Standard library only: the ``psp`` command line imports the packages that use it before any
command runs.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable


def lazy_attributes(
    package: str, table: dict[str, str]
) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """A package's module-level ``__getattr__`` and ``__dir__`` for lazy re-exports.

    Args:
        package: the package's ``__name__``.
        table: re-exported name -> the module it comes from.

    Returns:
        ``(__getattr__, __dir__)``: the first imports a name of ``table`` from its module on
        first use and caches it in the package (later reads do not call it); any other name
        raises ``AttributeError``. The second lists the package's names and ``table``'s.
    """

    def __getattr__(name: str):
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        vars(sys.modules[package])[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__
