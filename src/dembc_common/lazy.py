"""Public names of a package that load their module on first use (PEP 562), so that
importing the package itself stays free of numpy, numba and scipy (``dembc --help`` and the
light subcommands start fast)."""
from __future__ import annotations

from importlib import import_module
from typing import Callable, Mapping

__all__ = ["lazy_exports"]


def lazy_exports(package: str, public: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package`` whose ``public`` maps each public name to
    the submodule (relative to the package) that defines it::

        __getattr__, __dir__ = lazy_exports(__name__, {"System": "system"})
    """
    import sys

    def __getattr__(name):
        if name in public:
            value = getattr(import_module(f".{public[name]}", package), name)
            setattr(sys.modules[package], name, value)
            return value
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__():
        return sorted(set(vars(sys.modules[package])) | set(public))

    return __getattr__, __dir__
