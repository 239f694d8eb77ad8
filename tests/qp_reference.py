"""An independent reference for the constrained MPC: the stage-wise QP written from its
definition (eq. 13 with the constraints of ``ubfmpc.mpc.constraints``) and solved by Clarabel
(an interior-point conic solver) at a tolerance of 1e-12 (first moves agree with an exact
active-set solution to ≈ 1e-11 relative; at 1e-10 only to ≈ 5e-9).

Variables z = [U; X; S]: the inputs u_0 … u_{N−1}, the predicted states x_1 … x_N (the dynamics
as equality constraints, x_0 = x̂), one slack per soft row and stage. Nothing of ours is used but
the rows of ``stage_rows`` (the meaning of each constraint type, tested on its own).

    J = Σ_{j=1..N} ‖Q_yw (C x_j − w_j)‖² + ‖Q_Δy (C x_j − C x_{j−1})‖² + ‖Q_u u_{j−1}‖²
        (+ ‖Q_Δu (u_{j−1} − u_{j−2})‖², u_{−1} = u_prev, when settings.q_du is given)
        + Σ_{stages, soft rows} weight·s + quadratic·s²
    x_{j+1} = A x_j + B u_j,   lo_j − s ≤ E_u u_j + E_p u_{j−1} + E_x x_{j+1} ≤ hi_j + s,  s ≥ 0.
"""

from __future__ import annotations

import clarabel
import numpy as np
import scipy.sparse as sp

from ubfmpc.mpc import MPCSettings
from ubfmpc.mpc.constraints import StageRows, stage_rows

TOL = 1e-12


def reference_plan(
    A: np.ndarray,
    B: np.ndarray,
    C: np.ndarray,
    settings: MPCSettings,
    x_hat: np.ndarray,
    W: np.ndarray,
    u_prev: np.ndarray | None = None,
    lo: np.ndarray | None = None,
    hi: np.ndarray | None = None,
    rows: StageRows | None = None,
) -> tuple[np.ndarray, float, str]:
    """The optimal plan U (N nu,), its cost J and Clarabel's status name ("Solved",
    "PrimalInfeasible", …) of the constrained MPC problem (module docstring).

    ``rows`` defaults to ``stage_rows(settings.constraints, C, nu)``; ``lo, hi`` (N, m) default
    to ``rows.bounds(W)``; ``u_prev`` to zero."""
    n, nu = B.shape
    ny = C.shape[0]
    N = int(settings.horizon)
    rows = stage_rows(settings.constraints, C, nu) if rows is None else rows
    if lo is None or hi is None:
        lo, hi = rows.bounds(W)
    u_prev = np.zeros(nu) if u_prev is None else np.asarray(u_prev, dtype=float)
    soft = np.flatnonzero(rows.weight > 0)
    ms = soft.size
    nU, nX, nS = N * nu, N * n, N * ms
    nz = nU + nX + nS

    def iu(j: int) -> slice:
        return slice(j * nu, (j + 1) * nu)

    def ix(j: int) -> slice:  # x_j, j = 1 … N
        return slice(nU + (j - 1) * n, nU + j * n)

    # least-squares part ‖L z − l‖²
    L_rows, l_rows = [], []
    qyw, qdy, qu = (
        np.asarray(v, dtype=float) for v in (settings.q_yw, settings.q_dy, settings.q_u)
    )
    for j in range(1, N + 1):
        Lt = np.zeros((ny, nz))
        Lt[:, ix(j)] = qyw[:, None] * C
        L_rows.append(Lt)
        l_rows.append(qyw * W[j - 1])
        Ld = np.zeros((ny, nz))
        Ld[:, ix(j)] = qdy[:, None] * C
        ld = np.zeros(ny)
        if j == 1:
            ld = qdy * (C @ x_hat)
        else:
            Ld[:, ix(j - 1)] -= qdy[:, None] * C
        L_rows.append(Ld)
        l_rows.append(ld)
        Lu = np.zeros((nu, nz))
        Lu[:, iu(j - 1)] = np.diag(qu)
        L_rows.append(Lu)
        l_rows.append(np.zeros(nu))
        if settings.q_du is not None:  # ‖Q_Δu (u_{j−1} − u_{j−2})‖², u_{−1} = u_prev
            qdu = np.asarray(settings.q_du, dtype=float)
            Ldu = np.zeros((nu, nz))
            Ldu[:, iu(j - 1)] = np.diag(qdu)
            ldu = np.zeros(nu)
            if j == 1:
                ldu = qdu * u_prev
            else:
                Ldu[:, iu(j - 2)] = -np.diag(qdu)
            L_rows.append(Ldu)
            l_rows.append(ldu)
    L, l = np.vstack(L_rows), np.concatenate(l_rows)
    P = 2.0 * L.T @ L
    q = -2.0 * L.T @ l
    for j in range(N):  # soft penalties
        for t, r in enumerate(soft):
            k = nU + nX + j * ms + t
            P[k, k] += 2.0 * rows.quadratic[r]
            q[k] += rows.weight[r]

    # dynamics: x_{j+1} − A x_j − B u_j = 0
    Aeq, beq = [], []
    for j in range(N):
        E = np.zeros((n, nz))
        E[:, ix(j + 1)] = np.eye(n)
        E[:, iu(j)] = -B
        if j == 0:
            b = A @ x_hat
        else:
            E[:, ix(j)] = -A
            b = np.zeros(n)
        Aeq.append(E)
        beq.append(b)

    # rows: a z − s ≤ hi, −a z − s ≤ −lo (finite sides only); −s ≤ 0
    G, h = [], []
    for j in range(N):
        for r in range(rows.m):
            a = np.zeros(nz)
            a[iu(j)] += rows.E_u[r]
            a[ix(j + 1)] += rows.E_x[r]
            shift = 0.0
            if j == 0:
                shift = rows.E_p[r] @ u_prev
            else:
                a[iu(j - 1)] += rows.E_p[r]
            s_col = None
            if rows.weight[r] > 0:
                s_col = nU + nX + j * ms + int(np.flatnonzero(soft == r)[0])
            for sign, bound in ((1.0, hi[j, r]), (-1.0, lo[j, r])):
                if not np.isfinite(bound):
                    continue
                g = sign * a
                if s_col is not None:
                    g[s_col] = -1.0
                G.append(g)
                h.append(sign * (bound - shift))
    for k in range(nU + nX, nz):
        g = np.zeros(nz)
        g[k] = -1.0
        G.append(g)
        h.append(0.0)

    A_all = np.vstack([*Aeq, *(G or [np.zeros((0, nz))])])
    b_all = np.concatenate([*beq, np.asarray(h, dtype=float)])
    cones = [clarabel.ZeroConeT(N * n)]
    if G:
        cones.append(clarabel.NonnegativeConeT(len(G)))
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.tol_gap_abs = s.tol_gap_rel = s.tol_feas = TOL
    s.tol_ktratio = 1e-8
    s.max_iter = 500
    solver = clarabel.DefaultSolver(
        sp.triu(sp.csc_matrix(P)).tocsc(), q, sp.csc_matrix(A_all), b_all, cones, s
    )
    sol = solver.solve()
    z = np.asarray(sol.x)
    U = z[:nU]
    S = z[nU + nX :]
    res = L @ z - l
    J = float(res @ res)
    if ms:
        Sm = S.reshape(N, ms)
        J += float(np.sum(Sm @ rows.weight[soft]) + np.sum(Sm**2 @ rows.quadratic[soft]))
    return U, J, str(sol.status).split(".")[-1]
