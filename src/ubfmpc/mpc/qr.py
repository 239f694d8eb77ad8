"""Condensed square-root MPC: one QR of the stacked system (paper Sec. III-B, eq. 13–28).

The reference solver (``solver="qr"``), cost O(N³) in the horizon N.

The controller minimises, over the horizon N (prediction horizon = control horizon),

    J = Σ_{j=1..N} ‖Q_yw (ŷ_{k+j} − w_{k+j})‖² + ‖Q_Δy Δŷ_{k+j}‖² + ‖Q_u u_{k+j−1}‖²     (eq. 13)

with the weights *inside* the norms (so ``q_u = 1e-2`` weighs ``1e-4 ‖u‖²``), the predictions
``Ŷ = F x̂ + G U`` (eq. 14–16) and the increments ``ΔŶ = F_Δ x̂ + G_Δ U`` (eq. 17–18), where
``Δŷ_{k+1} = ŷ_{k+1} − C x̂_k``. The standard cost (StCF) is the incremental cost (InCF) with
``Q_Δy = 0``; its zero rows are dropped from the stacked system.

The minimiser is the least-squares solution of the over-determined system (eq. 24, 26)

    𝒜 U = b,   𝒜 = [Q_YW G; Q_ΔY G_Δ; Q_U],   b = [Q_YW (W − F x̂); −Q_ΔY F_Δ x̂; 0],

(with the input-increment term, extension: the rows ``Q_ΔU D U`` of D, the block first
difference (I on the diagonal, −I below it), and ``Q_ΔU e₁ u_{k−1}`` in b, e₁ the first block)
found by one Householder QR of the augmented matrix ``[𝒜 | b]`` (eq. 25, 27–28): its triangular
factor holds ``R₁`` and ``c₁`` (``R₁ U = c₁``) and, in its last diagonal entry, ``±‖c_z‖`` with
``J = ‖c_z‖²``. The move applied is ``u_k = M U``, the first ``n_u`` entries of U.

Extension beyond the paper: constraints (:mod:`ubfmpc.mpc.constraints`: input boxes, input
rates, output bounds or corridors, state bounds; each hard or soft) on every stage of the
horizon. With any, the problem is the constrained QP in condensed form of
:mod:`ubfmpc.mpc.condensed_qp`: since ``‖𝒜U − b‖² = ‖R₁U − c₁‖² + ‖c_z‖²`` for every U, it is
solved on the small triangular system (Nn_u × Nn_u) by DAQP, with the rows of every stage
written in U. An unconstrained solution that meets every row is returned unchanged; a problem
whose hard rows cannot be met falls back to them made soft (input boxes stay hard) and says
``infeasible``. Without constraints nothing of this runs.

The matrices A, B are frozen over the horizon (paper Sec. IV-A) and change every step, so F, G,
F_Δ, G_Δ are rebuilt at each call: the N+1 output maps ``C A^j`` by N small products, the Markov
parameters ``C A^j B`` by one product, and the block-Toeplitz G, G_Δ by one fancy-indexing gather
with an index array built once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

from ubfmpc.estimators.base import Estimate
from ubfmpc.mpc.base import MPCSettings, MPCSolution, check_settings
from ubfmpc.mpc.condensed_qp import CondensedQP
from ubfmpc.mpc.condensing import output_powers, toeplitz_index
from ubfmpc.mpc.constraints import (
    InputBox,
    InputRate,
    OutputBound,
    StageRows,
    StateBound,
    stage_rows,
)
from ubfmpc.mpc.tightening import tightened_bounds

__all__ = [
    "MPC",
    "PredictionMatrices",
    "prediction_matrices",
    "stacked_system",
]


@dataclass(frozen=True)
class PredictionMatrices:
    """Prediction matrices of eq. 16 and eq. 18.

    ``Ŷ = F x̂ + G U`` and ``ΔŶ = F_d x̂ + G_d U`` with F, F_d of shape (N ny, n) and G, G_d of
    shape (N ny, N nu).
    """

    F: np.ndarray
    G: np.ndarray
    F_d: np.ndarray
    G_d: np.ndarray


def prediction_matrices(A: np.ndarray, B: np.ndarray, C: np.ndarray, N: int) -> PredictionMatrices:
    """Prediction matrices F, G (eq. 16) and F_Δ, G_Δ (eq. 18) for the frozen model (A, B, C).

    Parameters
    ----------
    A : ndarray, shape (n, n)
    B : ndarray, shape (n, nu)
    C : ndarray, shape (ny, n)
    N : int
        Horizon.

    Returns
    -------
    PredictionMatrices
        ``F`` rows C A^j (j = 1 … N); ``G`` block (i, j) = C A^{i−j} B below and on the diagonal;
        ``F_d`` rows C A^j − C A^{j−1} (so Δŷ_{k+1} = ŷ_{k+1} − C x̂_k); ``G_d`` block (i, j) =
        C A^{i−j} B − C A^{i−j−1} B, with C B on the diagonal.
    """
    ny, n = C.shape
    nu = B.shape[1]
    P = output_powers(A, C, N, np.empty(((N + 1) * ny, n)))
    H = P[:-ny] @ B  # C A^j B, j = 0 … N−1
    Hd = H.copy()  # C B, then C A^j B − C A^{j−1} B
    Hd[ny:] -= H[:-ny]
    idx = toeplitz_index(N, ny, nu, base=1)
    return PredictionMatrices(
        F=P[ny:],
        G=np.concatenate([[0.0], H.ravel()])[idx],
        F_d=P[ny:] - P[:-ny],
        G_d=np.concatenate([[0.0], Hd.ravel()])[idx],
    )


def stacked_system(
    pm: PredictionMatrices,
    settings: MPCSettings,
    x_hat: np.ndarray,
    W: np.ndarray,
    u_prev: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The over-determined system 𝒜 U = b of eq. 24/26, written out plainly (all rows kept;
    with ``settings.q_du``, the N nu rows of the input increments after them).

    Parameters
    ----------
    pm : PredictionMatrices
    settings : MPCSettings
    x_hat : ndarray, shape (n,)
        State estimate x̂_k.
    W : ndarray, shape (N, ny)
        Reference preview (w_{k+1}, …, w_{k+N}).
    u_prev : ndarray, shape (nu,), optional
        u_{k−1} (None: zero), read by the input-increment rows.

    Returns
    -------
    𝒜 : ndarray, shape (2 N ny + N nu (+ N nu), N nu)
    b : ndarray, shape (2 N ny + N nu (+ N nu),)
    """
    N = settings.horizon
    q_YW = np.tile(settings.q_yw, N)[:, None]
    q_DY = np.tile(settings.q_dy, N)[:, None]
    q_U = np.tile(settings.q_u, N)
    blocks = [q_YW * pm.G, q_DY * pm.G_d, np.diag(q_U)]
    rhs = [q_YW[:, 0] * (np.ravel(W) - pm.F @ x_hat), -q_DY[:, 0] * (pm.F_d @ x_hat),
           np.zeros(q_U.size)]  # fmt: skip
    if settings.q_du is not None:
        nu = np.size(settings.q_u)
        q_DU = np.tile(settings.q_du, N)
        D = np.eye(N * nu) - np.eye(N * nu, k=-nu)  # Δu_j = u_j − u_{j−1}
        first = np.zeros(N * nu)
        first[:nu] = np.zeros(nu) if u_prev is None else u_prev
        blocks.append(q_DU[:, None] * D)
        rhs.append(q_DU * first)  # Δu_0 = u_0 − u_{k−1}
    return np.vstack(blocks), np.concatenate(rhs)


class MPC:
    """Condensed square-root MPC (eq. 24–28) with buffers built once per run.

    ``solver_name = "qr"`` whatever ``settings.solver`` says (:func:`ubfmpc.mpc.make_mpc` reads
    that field).

    Parameters
    ----------
    settings : MPCSettings
    C : ndarray, shape (ny, n)
        Output matrix, fixed within a run.
    nu : int
        Number of inputs.

    Notes
    -----
    Every entry of the augmented matrix ``[𝒜 | b]`` (eq. 25) is zero or one entry of a short source
    vector ``s`` = [0, Q_yw-weighted Markov parameters C A^j B, Q_Δy-weighted Markov differences,
    diag Q_U, Q_YW (W − F x̂), −Q_ΔY F_Δ x̂ (, ±diag Q_ΔU, Q_ΔU u_{k−1})]. ``__init__`` builds
    what does not change within a run: the stacked weights, the constant part of ``s``, the
    index array mapping ``s`` onto ``[𝒜 | b]``, the LAPACK routines and their workspace.
    :meth:`solve` refreshes ``s``, gathers ``[𝒜 | b]`` with one ``take`` into a Fortran-ordered
    buffer, factorises it in place with ``dgeqrf`` and solves ``R₁ U = c₁`` with ``dtrtrs``. For
    StCF (Q_Δy = 0) the zero Q_ΔY rows are left out.
    """

    solver_name = "qr"
    SUPPORTS: frozenset[type] = frozenset({InputBox, InputRate, OutputBound, StateBound})

    def __init__(self, settings: MPCSettings, C: np.ndarray, nu: int) -> None:
        C = np.array(C, dtype=float)
        ny, n = C.shape
        chk = check_settings(settings, ny, nu, self.solver_name, self.SUPPORTS)
        N, q_yw, q_dy, q_u = chk.N, chk.q_yw, chk.q_dy, chk.q_u
        rows = stage_rows(settings.constraints, C, nu)
        # the constrained QP (None: no constraint row, eq. 24–28 alone)
        self._qp = CondensedQP(rows, N, n, nu) if rows.m else None
        self._rows: StageRows = rows
        self._U_box = None  # the hard input boxes on U = (u_k, …, u_{k+N−1}), (N nu,) each
        if chk.u_bounds is not None:
            self._U_box = (np.tile(chk.u_bounds[0], N), np.tile(chk.u_bounds[1], N))
        self.settings = settings
        self.C = C
        self.N, self.n, self.ny, self.nu = N, n, ny, nu
        self.incremental = chk.incremental  # InCF; StCF drops the Q_ΔY rows

        nY, nU, nH = N * ny, N * nu, N * ny * nu
        n_dy = nY if self.incremental else 0
        n_du = nU if chk.rate else 0  # the input-increment rows Q_ΔU D U (none without q_du)
        self._q_yw_col = np.tile(q_yw, N)[:, None]  # (N ny, 1) diagonal of Q_YW (eq. 20)
        self._q_dy_col = np.tile(q_dy, N)[:, None]  # (N ny, 1) diagonal of Q_ΔY
        self._q_YW = self._q_yw_col[:, 0]
        self._q_DY = self._q_dy_col[:, 0]

        # source vector s and its segments (views)
        o_yw = 1
        o_dy = o_yw + nH
        o_u = o_dy + (nH if self.incremental else 0)
        o_byw = o_u + nU
        o_bdy = o_byw + nY
        o_du = o_bdy + n_dy
        o_bdu = o_du + 2 * n_du - (nu if chk.rate else 0)
        self._s = np.zeros(o_bdu + (nu if chk.rate else 0))
        self._s_yw = self._s[o_yw : o_yw + nH].reshape(nY, nu)  # Q_YW-weighted C A^j B
        self._s_dy = self._s[o_dy : o_dy + n_dy * nu].reshape(n_dy, nu)  # Q_ΔY-weighted diffs
        self._s[o_u : o_u + nU] = np.tile(q_u, N)  # diag Q_U, constant
        self._s_byw = self._s[o_byw : o_byw + nY]  # Q_YW (W − F x̂)
        self._s_bdy = self._s[o_bdy : o_bdy + n_dy]  # −Q_ΔY F_Δ x̂
        q_DU = np.tile(chk.q_du, N)
        self._s[o_du : o_du + n_du] = q_DU  # diag Q_ΔU, constant
        self._s[o_du + n_du : o_bdu] = -q_DU[nu:]  # −Q_ΔU below the diagonal, constant
        self._s_bdu = self._s[o_bdu:]  # Q_ΔU e₁ u_{k−1}
        self._q_du = chk.q_du

        # index array: [𝒜 | b][r, c] = s[idx[r, c]]
        m = nY + n_dy + nU + n_du
        idx = np.zeros((m, nU + 1), dtype=np.intp)
        idx[:nY, :nU] = toeplitz_index(N, ny, nu, base=o_yw)
        idx[:nY, nU] = o_byw + np.arange(nY)
        if self.incremental:
            idx[nY : 2 * nY, :nU] = toeplitz_index(N, ny, nu, base=o_dy)
            idx[nY : 2 * nY, nU] = o_bdy + np.arange(nY)
        idx[nY + n_dy + np.arange(nU), np.arange(nU)] = o_u + np.arange(nU)
        if chk.rate:
            r0 = nY + n_dy + nU  # Δu_j = u_j − u_{j−1}, u_{−1} = u_{k−1} on the right
            idx[r0 + np.arange(nU), np.arange(nU)] = o_du + np.arange(nU)
            idx[r0 + nu + np.arange(nU - nu), np.arange(nU - nu)] = o_du + nU + np.arange(nU - nu)
            idx[r0 + np.arange(nu), nU] = o_bdu + np.arange(nu)
        self._idx_T = np.ascontiguousarray(idx.T)  # gathers into the C-ordered view aug.T

        self._P = np.empty(((N + 1) * ny, n))  # C A^j, j = 0 … N
        self._H = np.empty((nY, nu))  # C A^j B, j = 0 … N−1
        self._Px = np.empty((N + 1) * ny)  # C A^j x̂, j = 0 … N
        self._aug = np.zeros((m, nU + 1), order="F")  # [𝒜 | b]
        self._geqrf, self._trtrs = lapack.get_lapack_funcs(("geqrf", "trtrs"), (self._aug,))
        _, _, work, _ = self._geqrf(self._aug, lwork=-1)
        self._lwork = max(int(work[0]), 3 * (nU + 1))

    def _fill(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray) -> None:
        """Write ``[𝒜 | b]`` (eq. 25) into the work buffer (without the Q_ΔY rows for StCF)."""
        ny = self.ny
        P, H, Px = self._P, self._H, self._Px
        output_powers(A, self.C, self.N, P)  # C A^j (rows of F, eq. 16)
        np.dot(P[:-ny], B, out=H)  # Markov parameters C A^j B (blocks of G, eq. 16)
        np.dot(P, x_hat, out=Px)  # C A^j x̂
        np.multiply(H, self._q_yw_col, out=self._s_yw)  # blocks of Q_YW G
        np.subtract(np.ravel(W), Px[ny:], out=self._s_byw)
        self._s_byw *= self._q_YW  # Q_YW (W − F x̂)
        if self.incremental:
            s_dy = self._s_dy
            s_dy[:ny] = H[:ny]  # C B
            np.subtract(H[ny:], H[:-ny], out=s_dy[ny:])  # C A^j B − C A^{j−1} B (eq. 18)
            s_dy *= self._q_dy_col  # blocks of Q_ΔY G_Δ
            np.subtract(Px[:-ny], Px[ny:], out=self._s_bdy)
            self._s_bdy *= self._q_DY  # −Q_ΔY F_Δ x̂ (eq. 18, Δŷ_{k+1} = ŷ_{k+1} − C x̂_k)
        np.take(self._s, self._idx_T, out=self._aug.T, mode="clip")  # C-order view: fast gather

    def solve(self, A: np.ndarray, B: np.ndarray, estimate: Estimate, W: np.ndarray,
              u_prev: np.ndarray | None = None) -> MPCSolution:  # fmt: skip
        """One MPC step: the minimiser of eq. 13 by QR of the stacked system (eq. 24–28).

        Parameters
        ----------
        A : ndarray, shape (n, n)
            Discrete state matrix, frozen over the horizon.
        B : ndarray, shape (n, nu)
            Discrete input matrix, frozen over the horizon.
        estimate : Estimate
            The estimate at k; the prediction starts from its x̂_k.
        W : ndarray, shape (N, ny)
            Reference preview (w_{k+1}, …, w_{k+N}).
        u_prev : ndarray, shape (nu,), optional
            u_{k−1}, the input applied at the previous step (None: zero), read by input-rate
            rows and the Q_Δu term.

        Returns
        -------
        MPCSolution
            First move u_k [N·m], the sequence U and the cost J = ‖c_z‖²; with constraints, the
            constrained plan (:mod:`ubfmpc.mpc.condensed_qp`).
        """
        qr, U, J = self._factor(A, B, estimate.x_hat, W, u_prev)
        if self._qp is None:
            return MPCSolution(u=U[: self.nu].copy(), U=U, J=J)
        s = self.settings
        lo, hi = tightened_bounds(
            self._rows, W, A, estimate.x_hat, estimate.set, s.robust, s.rho, s.kf_sigma
        )
        u_prev = np.zeros(self.nu) if u_prev is None else np.asarray(u_prev, dtype=float)
        return self._solve_constrained(A, B, estimate.x_hat, u_prev, lo, hi, qr, U, J)

    def _factor(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray,
                u_prev: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, float]:  # fmt: skip
        """The QR of ``[𝒜 | b]`` (eq. 25, 27–28) and the unconstrained plan: (the factor, U, J)."""
        nU = self.N * self.nu
        if self._q_du.size:  # Q_ΔU e₁ u_{k−1}, read by the gather of _fill
            self._s_bdu[:] = 0.0 if u_prev is None else self._q_du * u_prev
        self._fill(A, B, x_hat, W)
        qr, _, _, info = self._geqrf(self._aug, lwork=self._lwork, overwrite_a=1)
        if info != 0:
            raise np.linalg.LinAlgError(f"dgeqrf failed (info = {info})")
        # qr's upper triangle holds R₁ (leading nU × nU), c₁ and c_z (last column); below it the
        # Householder vectors. dtrtrs reads the leading nU × nU upper triangle of qr[:, :nU].
        c1 = qr[:nU, nU]
        U, info = self._trtrs(qr[:, :nU], c1, lower=0)  # R₁ U = c₁ (eq. 27)
        if info != 0:
            raise np.linalg.LinAlgError(f"R₁ is singular (dtrtrs info = {info})")
        return qr, U, float(qr[nU, nU] ** 2)  # J = ‖c_z‖² (eq. 28)

    def solve_bounds(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray,
                     u_prev: np.ndarray, lo: np.ndarray,
                     hi: np.ndarray) -> MPCSolution:  # fmt: skip
        """One constrained step for the stage bounds ``lo, hi`` (N, m) of the settings' rows,
        already tightened (or not) by the caller: the Riccati path's rescue when its interior
        point stops at its iteration cap (:class:`~ubfmpc.mpc.riccati.RiccatiMPC`)."""
        if self._qp is None:
            raise ValueError("solve_bounds needs constraints in the settings")
        qr, U, J = self._factor(A, B, x_hat, W, u_prev)
        return self._solve_constrained(A, B, x_hat, u_prev, lo, hi, qr, U, J)

    def _solve_constrained(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray,
                           u_prev: np.ndarray, lo: np.ndarray, hi: np.ndarray, qr: np.ndarray,
                           U: np.ndarray, J: float) -> MPCSolution:  # fmt: skip
        """The constrained plan for the stage bounds ``lo, hi`` (N, m) from the factor ``qr``
        (R₁, c₁ as :meth:`solve` leaves them) and its unconstrained plan U, cost J."""
        assert self._qp is not None
        nU = self.N * self.nu
        G, g = self._qp.rows_of(A, B, x_hat, u_prev)
        sol = self._qp.solve(qr[:, :nU], qr[:nU, nU], U, J, G, g, lo, hi)
        U = sol.U if self._U_box is None else np.clip(sol.U, *self._U_box)  # by ≤ PRIMAL_TOL
        return MPCSolution(
            u=U[: self.nu].copy(),
            U=U,
            J=sol.J,
            infeasible=sol.infeasible,
            active=self._rows.active_constraints(sol.active),
            iterations=sol.iterations,
        )
