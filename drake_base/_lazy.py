"""Lazy public APIs: a package lists its names and their modules; a name's module is imported on
first use, so ``import drake_pickplace`` (and every CLI's ``--help``) stays fast while the heavy
dependencies (torch, OpenCV, OR-Tools) load only for the parts a script uses."""

from __future__ import annotations

import importlib
from collections.abc import Callable


def lazy_api(package: str, names: dict[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package`` whose public ``names`` map to modules."""

    def __getattr__(name: str):
        if name not in names:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(importlib.import_module(names[name]), name)

    def __dir__() -> list[str]:
        return sorted(names)

    return __getattr__, __dir__
