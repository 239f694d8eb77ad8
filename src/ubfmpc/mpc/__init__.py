"""MPC with the standard and incremental cost (paper Sec. III-B, eq. 13–28), two solvers.

Both minimise eq. 13 (weights inside the norms, A, B frozen over the horizon N, see
:mod:`ubfmpc.mpc.base`) and return the same :class:`MPCSolution` (first move u, sequence U,
optimal cost J); they agree to rounding. ``make_mpc(settings, C, nu)`` builds the one named by
``settings.solver``; its ``solver_name`` says which one it is.

- ``"qr"`` — :class:`MPC` (:mod:`ubfmpc.mpc.qr`), the paper's condensed square-root solution:
  one Householder QR of the stacked system [𝒜 | b] (eq. 24–28), O(N³). The reference solver.
  With constraints (extension): the condensed QP on the QR factor, solved by DAQP
  (:mod:`ubfmpc.mpc.condensed_qp`).
- ``"riccati"`` — :class:`RiccatiMPC` (:mod:`ubfmpc.mpc.riccati`), a square-root Riccati
  recursion (backward sweep of QR-updated cost-to-go factors, forward pass), O(N) in the
  horizon. With constraints: a primal-dual interior point with one Riccati factorisation per
  iteration (:mod:`ubfmpc.mpc.stagewise_qp`), O(N) per iteration.
- ``"auto"`` — ``"riccati"`` when N > ``RICCATI_MIN_HORIZON`` (N > ``CONSTRAINED_RICCATI_MIN_
  HORIZON`` with constraints other than input boxes; at every N with input boxes alone), else
  ``"qr"``.

Both keep every constraint type, hard or soft, and tighten the bounds when
``settings.robust`` asks (:mod:`ubfmpc.mpc.tightening`).

What each solver keeps is its ``SUPPORTS`` (constraint types of :mod:`ubfmpc.mpc.constraints`);
:func:`solver_for` and the solvers' own check read it, nothing else.
"""

from __future__ import annotations

import numpy as np

from ubfmpc.mpc.base import MPCSettings, MPCSolution, MPCSolver
from ubfmpc.mpc.constraints import Constraint, InputBox, unsupported
from ubfmpc.mpc.qr import MPC, PredictionMatrices, prediction_matrices, stacked_system
from ubfmpc.mpc.riccati import RiccatiMPC

SOLVERS: dict[str, type[MPC] | type[RiccatiMPC]] = {
    "qr": MPC,
    "riccati": RiccatiMPC,
}

# "auto" keeps the condensed QR up to the paper's horizon N = 10 (make bench, one BLAS thread):
# there the Riccati saves ≈ 27 µs a step (41 → 15 µs), ≈ 30 ms over a 1200-step run, about what
# loading its numba kernel from the cache costs a new process (≈ 35 ms; a first compile takes
# seconds), and the paper's runs stay on eq. 24–28 bit for bit. From N = 20 on the QR costs ≈ 6×
# the Riccati (170 vs 26 µs), ≈ 19× at N = 40 and ≈ 60× at N = 80: there the Riccati wins.
RICCATI_MIN_HORIZON = 10
# With constraints the QR path is the condensed QP on DAQP, the Riccati path an interior point
# (≈ 12–28 iterations, each a Riccati sweep). Measured on the robot's models with a binding
# torque box (one BLAS thread, a loaded 2-core machine): 0.30 against 0.82 ms at N = 10, 0.62
# against 1.66 ms at N = 20, 6.0 against 3.6 ms at N = 40; with a soft corridor as well the
# active set grows with N and the QP's cost with it (7.0 against 2.5 ms at N = 20, 49 against
# 6.0 ms at N = 40). "auto" takes the QR up to N = 20 for constrained problems.
CONSTRAINED_RICCATI_MIN_HORIZON = 20
# With input boxes alone the interior point is faster at every horizon measured: make bench
# (2026-12-20, load ≈ 1), a torque box binding at 36 % of the robot's steps, 51 against 173 µs
# a step at N = 10, 147 against 578 µs at N = 20; configs/exp1-torque.yaml (N = 10) spends a
# median 74 against 191 µs in the controller. So "auto" takes the Riccati path for them at any N.


def _boxes_only(constraints: tuple[Constraint, ...]) -> bool:
    """Every constraint is an input box (``controller.u_max`` or ``kind: input``)."""
    return bool(constraints) and all(isinstance(c, InputBox) for c in constraints)


def solver_for(settings: MPCSettings) -> str:
    """The name of the solver ``make_mpc`` builds for ``settings`` (resolves ``"auto"``)."""
    if settings.solver != "auto":
        return settings.solver
    riccati_keeps_all = not unsupported(settings.constraints, RiccatiMPC.SUPPORTS)
    if _boxes_only(settings.constraints):
        least = 0
    elif settings.constraints:
        least = CONSTRAINED_RICCATI_MIN_HORIZON
    else:
        least = RICCATI_MIN_HORIZON
    if riccati_keeps_all and int(settings.horizon) > least:
        return "riccati"
    return "qr"


def support_problem(solver: str, constraints: tuple[Constraint, ...]) -> str | None:
    """Why ``solver`` (a key of :data:`SOLVERS`, or ``"auto"``) cannot keep ``constraints``, or
    None when it can (``"auto"`` always can: it picks a solver that does)."""
    if solver == "auto":
        return None
    missing = unsupported(constraints, SOLVERS[solver].SUPPORTS)
    if not missing:
        return None
    able = [name for name, cls in SOLVERS.items() if not unsupported(constraints, cls.SUPPORTS)]
    return (
        f"{solver} does not support {', '.join(missing)} constraints; use solver: "
        f"{' or '.join([*able, 'auto'])}"
    )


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
        Settings of the wrong sizes, or constraints the named solver does not support.
    """
    return SOLVERS[solver_for(settings)](settings, C, nu)


__all__ = [
    "CONSTRAINED_RICCATI_MIN_HORIZON",
    "MPC",
    "RICCATI_MIN_HORIZON",
    "SOLVERS",
    "Constraint",
    "InputBox",
    "MPCSettings",
    "MPCSolution",
    "MPCSolver",
    "PredictionMatrices",
    "RiccatiMPC",
    "make_mpc",
    "prediction_matrices",
    "solver_for",
    "stacked_system",
    "support_problem",
]
