"""ubfmpc: output-feedback MPC under uniform disturbances.

Reproduces and extends Kuklišová Pavelková & Belda, CoDIT 2020. The Python API
(:mod:`ubfmpc.api`, docs/api.md): ``ubfmpc.run``, ``ubfmpc.load``, ``ubfmpc.metrics_table``,
``ubfmpc.sweep``, ``ubfmpc.report``; imported on first use, so ``import ubfmpc`` (and the
command line's start) stays light.

``ubfmpc.sweep`` and ``ubfmpc.report`` are also the subpackages of those names (the library
under the functions): the subpackage is callable, and calling it calls the API function, so
``ubfmpc.sweep(...)`` runs a sweep while ``from ubfmpc.sweep import run_sweep`` and
``ubfmpc.sweep.run_sweep`` stay the library's.
"""

from __future__ import annotations

import sys
from types import ModuleType
from typing import Any

from .version import __version__

__all__ = [
    "Run",
    "SweepResult",
    "__version__",
    "config_of",
    "load",
    "metrics_table",
    "report",
    "run",
    "sweep",
]

#: Subpackages that are also API functions of their name.
_CALLABLE = ("sweep", "report")


class _CallablePackage(ModuleType):
    """A subpackage whose call is the API function of its name (module docstring)."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        """Call the API function of this name: :func:`ubfmpc.api.sweep` or
        :func:`ubfmpc.api.report`."""
        from . import api

        return getattr(api, self.__name__.rpartition(".")[2])(*args, **kwargs)


class _Package(ModuleType):
    """``ubfmpc`` itself: makes the subpackages of :data:`_CALLABLE` callable as they are
    imported (the import system sets each as an attribute of its parent, here)."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _CALLABLE and isinstance(value, ModuleType):
            value.__class__ = _CallablePackage
        super().__setattr__(name, value)


def __getattr__(name: str) -> Any:
    if name in _CALLABLE:
        import importlib

        return importlib.import_module(f"{__name__}.{name}")
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'ubfmpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names, the lazy ones included (``dir(ubfmpc)``, tab completion)."""
    return sorted(__all__)


sys.modules[__name__].__class__ = _Package
