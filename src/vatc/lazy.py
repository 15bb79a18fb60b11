"""Names of a package imported when first used (PEP 562), so that importing the package
loads none of its heavy modules: ``vatc --help`` and the sweep's options stay light."""

from __future__ import annotations

from collections.abc import Callable, Mapping
from importlib import import_module
from typing import Any


def lazy_names(package: str, modules: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for ``package``: each name of ``modules`` (name -> the
    module that defines it) read from that module on first use; any other name is the
    usual AttributeError."""

    def __getattr__(name: str) -> Any:
        if name not in modules:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        return getattr(import_module(modules[name]), name)

    return __getattr__
