"""MPC with the standard and incremental cost (paper Sec. III-B, eq. 13–28).

The condensed square-root solver :class:`MPC` lives in :mod:`ubfmpc.mpc.qr`; the settings,
the solution record and the checks every solver shares in :mod:`ubfmpc.mpc.base`.
"""

from __future__ import annotations

from ubfmpc.mpc.base import MPCSettings, MPCSolution, MPCSolver
from ubfmpc.mpc.qr import MPC, PredictionMatrices, prediction_matrices, stacked_system

__all__ = [
    "MPC",
    "MPCSettings",
    "MPCSolution",
    "MPCSolver",
    "PredictionMatrices",
    "prediction_matrices",
    "stacked_system",
]
