"""Package namespaces that import their modules on first use (PEP 562), so that importing a light module of a
heavy package (``t2r_toolkit.tasks.builtin``, ``t2r_toolkit.collect.options``) does not build all of it.

    # in a package's __init__.py
    __getattr__, __dir__ = lazy_exports(__name__, {"base": ("Task", "get_task"), "tracker": ("TaskTracker",)})

``from t2r_toolkit.tasks import get_task`` then imports ``t2r_toolkit.tasks.base`` when it runs, not before.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable


def lazy_exports(package: str, exports: dict[str, tuple[str, ...]]) -> tuple[Callable[[str], object],
                                                                              Callable[[], list[str]]]:
    """``(__getattr__, __dir__)`` for ``package``: each name in ``exports[module]`` is read from
    ``package.module`` on first access (and kept in the package's namespace)."""
    where = {name: f"{package}.{module}" for module, names in exports.items() for name in names}

    def __getattr__(name: str) -> object:
        if name not in where:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(where[name]), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(where))

    return __getattr__, __dir__
