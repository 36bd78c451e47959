"""Lazy package exports: a package names its public API without importing it.

``winglap --help`` and ``winglap track list`` must not pay for CasADi, SciPy's
optimisers or JAX; a package ``__init__`` therefore lists its public names and
the module each lives in, and the module is imported on first attribute access
(PEP 562).
"""
from __future__ import annotations

import importlib
from typing import Callable


def exports(package: str, names: dict[str, str]) -> tuple[Callable[[str], object], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` that import ``names[attr]`` (a module
    relative to the package, e.g. ``".solver.lap"``) on first access of ``attr``."""

    def __getattr__(attr: str):
        try:
            module = names[attr]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {attr!r}") from None
        value = getattr(importlib.import_module(module, package), attr)
        importlib.import_module(package).__dict__[attr] = value  # later accesses skip this hook
        return value

    def __dir__() -> list[str]:
        return sorted(set(names) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__
