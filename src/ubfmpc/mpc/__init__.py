"""MPC with the standard and incremental cost (paper Sec. III-B, eq. 13–28), two solvers.

Both minimise eq. 13 (weights inside the norms, A, B frozen over the horizon N, see
:mod:`ubfmpc.mpc.base`) and return the same :class:`MPCSolution` (first move u, sequence U,
optimal cost J); they agree to rounding. ``make_mpc(settings, C, nu)`` builds the one named by
``settings.solver``; its ``solver_name`` says which one it is.

- ``"qr"`` — :class:`MPC` (:mod:`ubfmpc.mpc.qr`), the paper's condensed square-root solution:
  one Householder QR of the stacked system [𝒜 | b] (eq. 24–28), O(N³). The reference solver.
  Supports the symmetric input bounds ``u_max`` (extension, BVLS on R₁ U ≈ c₁).
- ``"riccati"`` — :class:`RiccatiMPC` (:mod:`ubfmpc.mpc.riccati`), a square-root Riccati
  recursion (backward sweep of QR-updated cost-to-go factors, forward pass), O(N) in the
  horizon. No input bounds: with ``u_max`` set it raises ValueError.
- ``"auto"`` — ``"riccati"`` when N > ``RICCATI_MIN_HORIZON`` and no ``u_max`` is set, else
  ``"qr"``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ubfmpc.mpc.base import MPCSettings, MPCSolution, MPCSolver
from ubfmpc.mpc.qr import MPC, PredictionMatrices, prediction_matrices, stacked_system
from ubfmpc.mpc.riccati import RiccatiMPC

SOLVERS: dict[str, Callable[[MPCSettings, np.ndarray, int], MPCSolver]] = {
    "qr": MPC,
    "riccati": RiccatiMPC,
}

# "auto" keeps the condensed QR up to the paper's horizon N = 10 (make bench, one BLAS thread):
# there the Riccati saves ≈ 27 µs a step (41 → 15 µs), ≈ 30 ms over a 1200-step run, about what
# loading its numba kernel from the cache costs a new process (≈ 35 ms; a first compile takes
# seconds), and the paper's runs stay on eq. 24–28 bit for bit. From N = 20 on the QR costs ≈ 6×
# the Riccati (170 vs 26 µs), ≈ 19× at N = 40 and ≈ 60× at N = 80: there the Riccati wins.
RICCATI_MIN_HORIZON = 10


def solver_for(settings: MPCSettings) -> str:
    """The name of the solver ``make_mpc`` builds for ``settings`` (resolves ``"auto"``)."""
    if settings.solver != "auto":
        return settings.solver
    if settings.u_max is None and int(settings.horizon) > RICCATI_MIN_HORIZON:
        return "riccati"
    return "qr"


def make_mpc(settings: MPCSettings, C: np.ndarray, nu: int) -> MPCSolver:
    """The MPC solver chosen by ``settings.solver`` (module docstring), built for C and nu.

    Parameters
    ----------
    settings : MPCSettings
    C : ndarray, shape (ny, n)
        Output matrix, fixed within a run.
    nu : int
        Number of inputs.

    Raises
    ------
    ValueError
        Settings of the wrong sizes, or ``"riccati"`` with ``u_max``.
    """
    return SOLVERS[solver_for(settings)](settings, C, nu)


__all__ = [
    "MPC",
    "RICCATI_MIN_HORIZON",
    "SOLVERS",
    "MPCSettings",
    "MPCSolution",
    "MPCSolver",
    "PredictionMatrices",
    "RiccatiMPC",
    "make_mpc",
    "prediction_matrices",
    "solver_for",
    "stacked_system",
]
