"""What every MPC solver shares: the settings, the solution record, the protocol, the checks.

The problem each solver answers (paper eq. 13, weights inside the norms, A, B frozen over the
horizon, ŷ_{k+j} = C x_{k+j} predicted from x_k = x̂_k by x_{k+j+1} = A x_{k+j} + B u_{k+j}):

    J = Σ_{j=1..N} ‖Q_yw (ŷ_{k+j} − w_{k+j})‖² + ‖Q_Δy Δŷ_{k+j}‖² + ‖Q_u u_{k+j−1}‖²
                 (+ ‖Q_Δu Δu_{k+j−1}‖², extension),

    Δŷ_{k+j} = ŷ_{k+j} − ŷ_{k+j−1},   Δŷ_{k+1} = ŷ_{k+1} − C x̂_k   (eq. 17–18),
    Δu_{k+j−1} = u_{k+j−1} − u_{k+j−2},   Δu_k = u_k − u_{k−1} (u_{k−1} the input applied last).

The input-increment term (the velocity form, do-mpc's ``rterm``) is not the paper's: Q_Δu = 0
(the default) is eq. 13 exactly. With Q_Δu > 0 a plan that holds the input costs nothing extra,
so Q_u may be 0 and a constant reference is tracked without the offset Q_u > 0 leaves.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ..estimators.base import Estimate
from .constraints import Constraint, input_bounds, unsupported
from .tightening import ROBUST_MODES

SOLVER_NAMES = ("auto", "qr", "riccati")  # "auto" and the keys of ubfmpc.mpc.SOLVERS


@dataclass(frozen=True)
class MPCSettings:
    """Tuning of the MPC (paper eq. 13, Sec. IV-B).

    Attributes
    ----------
    horizon : int
        N, prediction horizon = control horizon.
    q_yw : ndarray, shape (ny,)
        Diagonal of Q_yw, the tracking weight inside the norm ‖Q_yw (ŷ − w)‖².
    q_dy : ndarray, shape (ny,)
        Diagonal of Q_Δy, the output-increment weight (all zeros: the standard cost StCF).
    q_u : ndarray, shape (nu,)
        Diagonal of Q_u, the input weight inside the norm ‖Q_u u‖².
    q_du : ndarray, shape (nu,), or None
        Diagonal of Q_Δu, the input-increment weight inside ‖Q_Δu Δu‖² (extension; None or
        zeros: eq. 13 without it). Each input needs q_u > 0 or q_du > 0.
    constraints : tuple of constraint values (:mod:`ubfmpc.mpc.constraints`)
        Kept on every step of the horizon (extension beyond the paper); empty: none.
    solver : str
        ``"qr"`` (condensed QR, eq. 24–28), ``"riccati"`` (square-root Riccati recursion, linear
        in N) or ``"auto"`` (chosen by :func:`ubfmpc.mpc.make_mpc` from N and the constraints).
    robust : str
        Tightening of the rows with a state part by the estimate's set
        (:mod:`ubfmpc.mpc.tightening`): ``"none"``, ``"estimate"`` or ``"tube"``.
    rho : ndarray, shape (n,), or None
        The disturbance bound ρ of eq. 1 the ``"tube"`` assumes (the estimator's).
    kf_sigma : float
        The σ-multiple of a Kalman filter's covariance that its set stands for when tightening.
    """

    horizon: int
    q_yw: np.ndarray
    q_dy: np.ndarray
    q_u: np.ndarray
    constraints: tuple[Constraint, ...] = ()
    solver: str = "auto"
    robust: str = "none"
    rho: np.ndarray | None = None
    kf_sigma: float = 3.0
    q_du: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.solver not in SOLVER_NAMES:
            raise ValueError(
                f"solver must be one of {', '.join(SOLVER_NAMES)}, got {self.solver!r}"
            )
        if self.robust not in ROBUST_MODES:
            raise ValueError(
                f"robust must be one of {', '.join(ROBUST_MODES)}, got {self.robust!r}"
            )
        if self.robust == "tube" and self.rho is None:
            raise ValueError("robust 'tube' needs rho, the disturbance bound of eq. 1")
        object.__setattr__(self, "constraints", tuple(self.constraints))


@dataclass(frozen=True)
class MPCSolution:
    """Result of one MPC step.

    Attributes
    ----------
    u : ndarray, shape (nu,)
        First move u_k = M U [N·m].
    U : ndarray, shape (N nu,)
        Whole input sequence (u_k, …, u_{k+N−1}) (eq. 15).
    J : float
        Optimal cost J = ‖c_z‖² (eq. 28); with constraints, the cost (eq. 13, plus the soft
        penalties) at the constrained optimum.
    infeasible : bool
        The hard problem of this step had no solution; this is the fallback's (its hard rows
        other than input boxes made soft, :meth:`~ubfmpc.mpc.constraints.StageRows.fallback`).
    active : ndarray of bool, shape (number of constraints,)
        Constraint c of ``settings.constraints`` holds with equality (or is exceeded, when
        soft) on some row of some stage of the plan U; empty without constraints.
    iterations : int
        Iterations of the constrained solver (active-set changes or interior-point steps);
        0 when the unconstrained solution was taken.
    converged : bool
        False when the interior point (``riccati``) stopped at its iteration cap and the step
        was solved by the condensed QP instead (the plan is that exact QP's); True otherwise.
    """

    u: np.ndarray
    U: np.ndarray
    J: float
    infeasible: bool = False
    active: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    iterations: int = 0
    converged: bool = True


class MPCSolver(Protocol):
    """What the closed loop needs of a solver: its name, horizon, the constraint types it
    keeps (``SUPPORTS``), and one step.

    ``solve(A, B, estimate, W, u_prev)``: A (n, n), B (n, nu) frozen over the horizon; the
    estimate record at k (its ``x_hat`` starts the prediction; its ``set`` is there for
    constraint tightening); W (N, ny) the reference preview w_{k+1} … w_{k+N}; u_prev (nu,) the
    input applied at k − 1 (None: zero, as before the first step, u_{−1} = 0).
    """

    SUPPORTS: frozenset[type]
    solver_name: str  # the solver actually used: "qr" or "riccati"
    settings: MPCSettings
    N: int

    def solve(self, A: np.ndarray, B: np.ndarray, estimate: Estimate, W: np.ndarray,
              u_prev: np.ndarray | None = None) -> MPCSolution: ...  # fmt: skip


@dataclass(frozen=True)
class CheckedSettings:
    """The settings as float vectors of the right sizes (see :func:`check_settings`)."""

    N: int
    q_yw: np.ndarray  # (ny,)
    q_dy: np.ndarray  # (ny,)
    q_u: np.ndarray  # (nu,)
    q_du: np.ndarray  # (nu,), or (0,) without the input-increment term
    u_bounds: tuple[np.ndarray, np.ndarray] | None  # (lower, upper), (nu,) each, or None

    @property
    def incremental(self) -> bool:
        """InCF (some Q_Δy ≠ 0); StCF otherwise."""
        return bool(np.any(self.q_dy != 0.0))

    @property
    def rate(self) -> bool:
        """The cost has the input-increment term ‖Q_Δu Δu‖² (some Q_Δu ≠ 0)."""
        return self.q_du.size > 0


def check_settings(
    settings: MPCSettings, ny: int, nu: int, solver: str, supports: frozenset[type]
) -> CheckedSettings:
    """Validate ``settings`` against the sizes ny (from C) and nu and against what the solver
    called ``solver`` supports (its ``SUPPORTS``); raise ValueError if wrong."""
    missing = unsupported(settings.constraints, supports)
    if missing:
        raise ValueError(
            f"the {solver} MPC solver does not support {', '.join(missing)} constraints; use a "
            "solver that does (ubfmpc.mpc.SOLVERS), or 'auto', which picks one"
        )
    N = int(settings.horizon)
    q_yw = np.asarray(settings.q_yw, dtype=float).reshape(-1)
    q_dy = np.asarray(settings.q_dy, dtype=float).reshape(-1)
    q_u = np.asarray(settings.q_u, dtype=float).reshape(-1)
    q_du = np.zeros(0) if settings.q_du is None else np.asarray(settings.q_du, dtype=float)
    q_du = q_du.reshape(-1)
    if N < 1:
        raise ValueError(f"horizon must be ≥ 1, got {N}")
    if q_yw.shape != (ny,) or q_dy.shape != (ny,):
        raise ValueError(f"q_yw and q_dy need {ny} values, got {q_yw.size} and {q_dy.size}")
    if q_u.shape != (nu,):
        raise ValueError(f"q_u needs {nu} values, got {q_u.size}")
    if q_du.size and q_du.shape != (nu,):
        raise ValueError(f"q_du needs {nu} values, got {q_du.size}")
    if not np.any(q_du != 0.0):
        q_du = np.zeros(0)  # the neutral default: eq. 13 as the paper has it
    u_bounds = input_bounds(settings.constraints, nu)
    return CheckedSettings(N=N, q_yw=q_yw, q_dy=q_dy, q_u=q_u, q_du=q_du, u_bounds=u_bounds)
