"""ubfmpc: output-feedback MPC under uniform disturbances.

Reproduces and extends Kuklišová Pavelková & Belda, CoDIT 2020. The Python API
(:mod:`ubfmpc.api`, docs/api.md): ``ubfmpc.run``, ``ubfmpc.load``, ``ubfmpc.metrics_table``;
imported on first use, so ``import ubfmpc`` (and the command line's start) stays light.
"""

from __future__ import annotations

from typing import Any

from .version import __version__

__all__ = ["Run", "__version__", "config_of", "load", "metrics_table", "run"]


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'ubfmpc' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names, the lazy ones included (``dir(ubfmpc)``, tab completion)."""
    return sorted(__all__)
