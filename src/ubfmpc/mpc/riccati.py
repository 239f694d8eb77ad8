"""Square-root Riccati MPC: the cost eq. 13 minimised stage by stage, cost linear in the horizon N.

The same problem as the condensed QR (:mod:`ubfmpc.mpc.qr`, eq. 24–28) is solved by dynamic
programming. Stage i = 0 … N−1 stands for x_i = x_{k+i}, u_i = u_{k+i}, with x_0 = x̂_k and
x_{i+1} = A x_i + B u_i (A, B frozen over the horizon, ŷ = C x). The terms of eq. 13 with index
j = i + 1 depend on (x_i, u_i) only:

    Q_yw (ŷ_{k+i+1} − w_{k+i+1}) = Q_yw (C A x_i + C B u_i − w_{k+i+1})
    Q_Δy Δŷ_{k+i+1}              = Q_Δy (C (A − I) x_i + C B u_i)          (eq. 17–18)
    Q_u u_{k+i}                  = Q_u u_i

The increment Δŷ_{k+i+1} = C x_{i+1} − C x_i needs the previous output ŷ_{k+i} = C x_i, which is
a function of the current stage state, so no state augmentation (z = [x; ŷ_prev]) is needed: the
increment penalty of InCF becomes a stage cost with a state–input cross term, and its first
term is Δŷ_{k+1} = ŷ_{k+1} − C x̂_k as in eq. 18. StCF is Q_Δy = 0. Hence

    J = Σ_{i=0}^{N−1} ‖D_u u_i + D_x x_i + d_i‖²,
    D_u = [Q_yw C B; Q_Δy C B; Q_u],   D_x = [Q_yw C A; Q_Δy C (A − I); 0],
    d_i = [−Q_yw w_{k+i+1}; 0; 0]                                          (2 ny + nu rows).

The cost-to-go from stage i is kept in square-root form, V_i(x) = ‖S_i x + s_i‖² + ρ_i, with
S_i (n × n, upper triangular) and V_N = 0. Backward sweep, i = N−1 … 0: one orthogonal Q_i
triangularises the stage matrix (columns u, x, 1)

    Q_iᵀ [D_u        D_x        d_i    ]   [R_uu,i  R_ux,i  r_u,i]
         [S_{i+1} B  S_{i+1} A  s_{i+1}] = [0       S_i     s_i  ]
                                           [0       0       e_i  ]

so that u_i* = −R_uu,i⁻¹ (R_ux,i x + r_u,i) and ρ_i = ρ_{i+1} + ‖e_i‖². D_u and D_x are the same
at every stage: they are triangularised once per call, Q_Dᵀ [D_u D_x | d_0 … d_{N−1}] =
[R_D | d̃_0 … d̃_{N−1}] (the rows of d̃_i below R_D add to ρ_i), and each stage is then a QR
*update* of the (nu + n)-triangular R_D by the n dense rows of the cost-to-go:
O(n (nu + n)²) flops per stage, O(N) in all. Forward pass: x_0 = x̂_k,
u_i = −R_uu,i⁻¹ (R_ux,i x_i + r_u,i), x_{i+1} = A x_i + B u_i; and J = V_0(x̂_k), the same optimum
as the QR's ‖c_z‖² (eq. 28).

R_uu,i is nonsingular when every q_u > 0 (Q_u is a block of D_u).

Input increments (extension, ‖Q_Δu (u_i − u_{i−1})‖², :mod:`ubfmpc.mpc.base`): the stage state
becomes z_i = [x_i; u_{i−1}], z_0 = [x̂_k; u_{k−1}], z_{i+1} = Ã z_i + B̃ u_i with
Ã = [[A, 0], [0, 0]], B̃ = [B; I], and C̃ = [C 0]: the rows above are unchanged (C̃ Ã = [C A 0],
C̃ B̃ = C B) and ``nu`` rows Q_Δu [I 0 −I] are added to [D_u D_x] (:func:`~ubfmpc.mpc.
stage_cost.cost_rows`). The recursion is the same with n + nu states; R_uu,i is then
nonsingular when each input has q_u > 0 or q_Δu > 0.

Constraints (every type of :mod:`ubfmpc.mpc.constraints`, hard or soft): a step with any goes
to the stage-wise interior point of :mod:`ubfmpc.mpc.stagewise_qp`, whose every iteration is
this recursion with the constraint rows weighted into the stage matrices (O(N) per iteration);
a hard problem without a solution falls back to the soft one of ``StageRows.fallback`` and says
``infeasible``. Without constraints the kernel below runs alone, as it always has.

The whole step (D from A, B, C, the two sweeps) runs in one numba kernel; the class keeps the
weights and the work arrays built once per run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from ubfmpc.estimators.base import Estimate
from ubfmpc.mpc.base import MPCSettings, MPCSolution, check_settings
from ubfmpc.mpc.constraints import InputBox, InputRate, OutputBound, StateBound, stage_rows
from ubfmpc.mpc.qr import MPC
from ubfmpc.mpc.stage_cost import cost_rows, feedback, triangularise
from ubfmpc.mpc.tightening import tightened_bounds

__all__ = ["RiccatiMPC"]


@njit(cache=True)
def _riccati_step(A, B, C, x_hat, W, q_yw, q_dy, q_u, q_du, D, T, K, S, U):
    """One MPC step by the square-root Riccati recursion (module docstring); fills U.

    Parameters
    ----------
    A (n, n), B (n, nu), C (ny, n) : the frozen model.
    x_hat (n,) : x̂_k.   W (N, ny) : the preview w_{k+1} … w_{k+N}.
    q_yw, q_dy (ny,), q_u (nu,) : the weight diagonals.
    q_du (nu,) or (0,) : Q_Δu's diagonal, the state ending with u_{i−1}; size 0: no such term.
    D (max(2 ny + nu + q_du.size, nu + n), nu + n + N), T (2 n + nu, nu + n + 1),
    K (N, nu, nu + n + 1), S (n, n + 1) : work arrays, overwritten.
    U (N nu,) : output, the input sequence.

    Returns
    -------
    J : float
        The optimal cost V_0(x̂_k).
    info : int
        0, or i + 1 when R_uu,i is singular (U is then not filled).
    """
    n, nu = B.shape
    N = W.shape[0]
    p = nu + n
    cost_rows(A, B, C, W, q_yw, q_dy, q_u, q_du, D, p)  # [R_D | d̃_0 … d̃_{N−1}]

    # backward sweep: V_i(x) = ‖S_i x + s_i‖² + ρ_i from V_{i+1}, V_N = 0
    S[:, :] = 0.0  # [S_N | s_N]
    rho = 0.0
    for i in range(N - 1, -1, -1):
        for r in range(p):
            for c in range(p):
                T[r, c] = D[r, c]  # R_D
            T[r, p] = D[r, p + i]  # d̃_i
        for r in range(p, D.shape[0]):
            rho += D[r, p + i] * D[r, p + i]  # rows of d̃_i below R_D
        for r in range(n):  # [S_{i+1} B  S_{i+1} A  s_{i+1}], S_{i+1} upper triangular
            for c in range(nu):
                acc = 0.0
                for k in range(r, n):
                    acc += S[r, k] * B[k, c]
                T[p + r, c] = acc
            for c in range(n):
                acc = 0.0
                for k in range(r, n):
                    acc += S[r, k] * A[k, c]
                T[p + r, nu + c] = acc
            T[p + r, p] = S[r, n]
        triangularise(T, p, p)
        for r in range(n):
            rho += T[p + r, p] * T[p + r, p]  # ρ_i = ρ_{i+1} + ‖e_i‖²
        K[i, :, :] = T[:nu, :]  # [R_uu,i  R_ux,i  r_u,i]
        S[:, :] = T[nu:p, nu:]  # [S_i | s_i]

    # J = V_0(x̂) = ‖S_0 x̂ + s_0‖² + ρ_0
    J = rho
    for r in range(n):
        acc = S[r, n]
        for c in range(r, n):
            acc += S[r, c] * x_hat[c]
        J += acc * acc

    # forward pass: u_i = −R_uu,i⁻¹ (R_ux,i x_i + r_u,i), x_{i+1} = A x_i + B u_i
    x = x_hat.copy()
    x_next = np.empty(n)
    for i in range(N):
        Ki = K[i]
        u = U[i * nu : (i + 1) * nu]
        for r in range(nu):
            if Ki[r, r] == 0.0:  # R_uu,i singular
                return J, i + 1
        feedback(Ki, Ki[:, p], x, u)
        for r in range(n):
            acc = 0.0
            for c in range(n):
                acc += A[r, c] * x[c]
            for c in range(nu):
                acc += B[r, c] * u[c]
            x_next[r] = acc
        x[:] = x_next
    return J, 0


class RiccatiMPC:
    """Square-root Riccati MPC (module docstring), work arrays built once per run.

    Parameters
    ----------
    settings : MPCSettings
        Every constraint type is kept (``SUPPORTS``); ``solver`` is not read here.
    C : ndarray, shape (ny, n)
        Output matrix, fixed within a run.
    nu : int
        Number of inputs.
    """

    solver_name = "riccati"
    SUPPORTS: frozenset[type] = frozenset({InputBox, InputRate, OutputBound, StateBound})

    def __init__(self, settings: MPCSettings, C: np.ndarray, nu: int) -> None:
        C = np.array(C, dtype=float)
        ny, n = C.shape
        chk = check_settings(settings, ny, nu, self.solver_name, self.SUPPORTS)
        N = chk.N
        self.settings = settings
        self.C = C
        self.N, self.n, self.ny, self.nu = N, n, ny, nu
        self._q = (chk.q_yw, chk.q_dy, chk.q_u, chk.q_du)
        # the stage state: x, or [x; u_{i−1}] with the input-increment term (Ã, B̃, C̃ built once)
        nz = n + (nu if chk.rate else 0)
        self._At, self._Bt = np.zeros((nz, nz)), np.zeros((nz, nu))
        self._Bt[n:] = np.eye(nz - n, nu)
        self._Ct = np.zeros((ny, nz))
        self._Ct[:, :n] = C
        p = nu + nz
        rows_D = max(2 * ny + nu + chk.q_du.size, p)
        self._D = np.empty((rows_D, p + N), order="F")  # [R_D | d̃_0 … d̃_{N−1}]
        self._T = np.empty((p + nz, p + 1), order="F")  # stage matrix
        self._K = np.empty((N, nu, p + 1))  # [R_uu,i  R_uz,i  r_u,i]
        self._S = np.empty((nz, nz + 1))  # [S_i | s_i]
        self._shapes = ((n, n), (n, nu), (n,), (N, ny))  # A, B, x̂, W: the kernel trusts them
        self._qp = None
        self._rescue: MPC | None = None  # the condensed QP, for steps the interior point fails
        if settings.constraints:
            # imported here: an unconstrained run never loads the interior point's kernels
            from ubfmpc.mpc.stagewise_qp import StagewiseQP

            self._rows = stage_rows(settings.constraints, C, nu)
            self._fallback = self._rows.fallback()
            self._qp = StagewiseQP(C, nu, N, *self._q, self._rows)

    def solve(self, A: np.ndarray, B: np.ndarray, estimate: Estimate, W: np.ndarray,
              u_prev: np.ndarray | None = None) -> MPCSolution:  # fmt: skip
        """One MPC step: the minimiser of eq. 13 by the square-root Riccati recursion.

        Parameters
        ----------
        A : ndarray, shape (n, n)
            Discrete state matrix, frozen over the horizon.
        B : ndarray, shape (n, nu)
            Discrete input matrix, frozen over the horizon.
        estimate : Estimate
            The estimate at k; the recursion starts from its x̂_k.
        W : ndarray, shape (N, ny)
            Reference preview (w_{k+1}, …, w_{k+N}).
        u_prev : ndarray, shape (nu,), optional
            u_{k−1}, read by input-rate constraints and the Q_Δu term (None: zero).

        Returns
        -------
        MPCSolution
            First move u_k [N·m], the sequence U and the optimal cost J = V_0(x̂_k); with
            constraints, the interior point's plan (:meth:`solve_constrained`).
        """
        x_hat = estimate.x_hat
        shapes = (A.shape, B.shape, x_hat.shape, W.shape)
        if shapes != self._shapes:
            raise ValueError(f"A, B, x_hat, W must have shapes {self._shapes}, got {shapes}")
        if self._qp is not None:
            s = self.settings
            lo, hi = tightened_bounds(
                self._rows, W, A, x_hat, estimate.set, s.robust, s.rho, s.kf_sigma
            )
            return self.solve_constrained(A, B, x_hat, W, u_prev, lo, hi)
        return self._unconstrained(A, B, x_hat, W, u_prev)

    def _unconstrained(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray,
                       u_prev: np.ndarray | None) -> MPCSolution:  # fmt: skip
        """The minimiser of eq. 13 without constraints (the kernel of the module docstring)."""
        U = np.empty(self.N * self.nu)
        q_yw, q_dy, q_u, q_du = self._q
        C = self.C
        if q_du.size:  # the stage state [x; u_{i−1}]: Ã, B̃, C̃ and z_0 = [x̂_k; u_{k−1}]
            n = self.n
            self._At[:n, :n] = A
            self._Bt[:n] = B
            A, B, C = self._At, self._Bt, self._Ct
            x_hat = np.concatenate([x_hat, np.zeros(self.nu) if u_prev is None else u_prev])
        J, info = _riccati_step(
            A, B, C, x_hat, W, q_yw, q_dy, q_u, q_du, self._D, self._T, self._K, self._S, U
        )
        if info != 0:
            raise np.linalg.LinAlgError(
                f"R_uu of stage {info - 1} is singular (Q_u > 0 or Q_Δu > 0 needed)"
            )
        return MPCSolution(u=U[: self.nu].copy(), U=U, J=float(J))

    def solve_constrained(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray,
                          u_prev: np.ndarray | None, lo: np.ndarray,
                          hi: np.ndarray) -> MPCSolution:  # fmt: skip
        """One constrained step for the stage bounds ``lo, hi`` (N, m) of the settings' rows
        (:meth:`~ubfmpc.mpc.constraints.StageRows.bounds`, or shifted by the caller), by the
        stage-wise interior point (:mod:`ubfmpc.mpc.stagewise_qp`).

        When the unconstrained plan keeps every row (within its bounds, soft ones too) it is the
        solution (``iterations`` 0). When the hard rows are infeasible (a Farkas certificate),
        the fallback's problem is solved instead (every hard row but the input boxes made soft,
        :meth:`~ubfmpc.mpc.constraints.StageRows.fallback`) and the solution says
        ``infeasible``. When the interior point stops at its iteration cap (neither an optimum
        nor a certificate; its iterates can cycle, rarely, with input rates or ``q_du``), the
        step is solved by the condensed QP (:meth:`MPC.solve_bounds`, DAQP, exact) and the
        solution says ``converged=False``. ``iterations`` counts every solve.
        """
        if self._qp is None:
            raise ValueError("solve_constrained needs constraints in the settings")
        u_prev = np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=float)
        n_constraints = len(self.settings.constraints)
        free = self._unconstrained(A, B, x_hat, W, u_prev)
        mats = self._qp.stage_matrices(A, B)
        if self._qp.keeps(mats, x_hat, u_prev, free.U, lo, hi):  # no row binds: it is optimal
            return dataclasses.replace(free, active=np.zeros(n_constraints, dtype=bool))
        res = self._qp.solve(A, B, x_hat, W, u_prev, lo, hi, mats=mats)
        iterations, infeasible = res.iterations, res.status == "infeasible"
        if infeasible:
            res = self._qp.solve(A, B, x_hat, W, u_prev, lo, hi, rows=self._fallback, mats=mats)
            iterations += res.iterations
        if res.status == "singular":
            raise np.linalg.LinAlgError(
                "R_uu of some stage is singular (Q_u > 0 or Q_Δu > 0 needed)"
            )
        if res.status == "max_iterations":  # no optimum and no certificate: the exact QP decides
            exact = self._condensed().solve_bounds(A, B, x_hat, W, u_prev, lo, hi)
            return dataclasses.replace(
                exact, iterations=iterations + exact.iterations, converged=False
            )
        active = self._rows.active_constraints(res.active)
        return MPCSolution(u=res.U[: self.nu].copy(), U=res.U, J=res.J, infeasible=infeasible,
                           active=active, iterations=iterations)  # fmt: skip

    def _condensed(self) -> MPC:
        """The condensed QP of the same settings (:meth:`MPC.solve_bounds`), built at the first
        step whose interior point stops at its iteration cap."""
        if self._rescue is None:
            self._rescue = MPC(dataclasses.replace(self.settings, solver="qr"), self.C, self.nu)
        return self._rescue
