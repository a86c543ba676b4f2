"""Lazy re-exports for package ``__init__`` files, so that ``import fastobstacle`` stays cheap.

A package lists ``{public name: "module.path"}``; the module is imported the first time the name is used,
and the name is then cached in the package's namespace. ``dir()`` and ``__all__`` list every name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from typing import Any


def attach(package: str, exports: dict[str, str]) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """``__getattr__``, ``__dir__`` and ``__all__`` for ``package``.

    ``exports`` maps a public name to the module that defines it (absolute, or relative to ``package`` when it
    starts with a dot). A name equal to its module's last component exports the module itself.
    """

    def __getattr__(name: str) -> Any:
        try:
            where = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        module = importlib.import_module(where, package)
        value = module if where.rsplit(".", 1)[-1] == name and not hasattr(module, name) else getattr(module, name)
        importlib.import_module(package).__dict__[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__, sorted(exports)
