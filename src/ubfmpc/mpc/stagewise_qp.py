"""The constrained MPC QP in stage-wise form, by a primal-dual interior point with one square-root
Riccati factorisation per iteration: cost linear in the horizon N.

The problem (eq. 13 with the constraints of :mod:`ubfmpc.mpc.constraints`, weights inside the
norms, J without a ½). Stage i = 0 … N−1 has the input u_i = u_{k+i} and the stage state
z_i = x_i, or z_i = [x_i; u_{i−1}] when some row reads the previous input (E_p ≠ 0, the input
rate) or the cost does (Q_Δu ≠ 0, the input-increment term), with z_0 = [x̂_k; u_{k−1}] and
z_{i+1} = Ã z_i + B̃ u_i, Ã = A or [[A, 0], [0, 0]], B̃ = B or [B; I]. The cost is that of
:mod:`ubfmpc.mpc.riccati`,

    J = Σ_i ‖D_u u_i + D_z z_i + d_i‖² + Σ_{i, soft r} (weight_r s_ir + quadratic_r s_ir²),

D_z = D_x, or [D_x 0] on the augmented state, with −Q_Δu on u_{i−1} in the increment rows
(:mod:`ubfmpc.mpc.stage_cost`),

and every row of :class:`~ubfmpc.mpc.constraints.StageRows` is a constraint of stage i on
(z_i, u_i), x_{i+1} = A x_i + B u_i substituted:

    a_ir = G_r [u_i; z_i] = (E_u + E_x B)_r u_i + (E_x A)_r x_i + (E_p)_r u_{i−1},
    lo_ir ≤ a_ir ≤ hi_ir                      (hard),
    lo_ir − s_ir ≤ a_ir ≤ hi_ir + s_ir, s_ir ≥ 0  (soft: one slack per row and stage).

The bounds ``lo, hi`` (N, m) are given per stage (``rows.bounds(W)``, or shifted by a caller).

Interior point (Mehrotra's predictor–corrector; Rao, Wright & Rawlings 1998; the method of
HPIPM, Frison & Jørgensen). Each finite side and each soft slack is an inequality c_k ≥ 0 with
a slack t_k > 0 and a multiplier λ_k > 0 (c_l = a − lo + s, c_u = hi − a + s, c_s = s; s = 0 on
hard rows). The Newton step of the KKT conditions of ½J (t_k λ_k = σμ) eliminates Δt, Δλ and,
per row, the slack Δs (a scalar equation: diagonal), leaving a weight ω_ir > 0 and a target
β_ir for each row value:

    δ_k = λ_k / t_k,   ω = δ_l + δ_u − (δ_l − δ_u)² / Σ = (4 δ_l δ_u + (δ_l + δ_u)(q + δ_s)) / Σ,
    Σ = q + δ_l + δ_u + δ_s   (soft; ω = δ_l + δ_u on a hard row),

so the new primal point is the minimiser of the weighted least-squares problem

    Σ_i ‖D_u u_i + D_x x_i + d_i‖² + Σ_{i,r} ω_ir (a_ir − β_ir)²,

an unconstrained MPC with m more rows per stage. It is solved like :mod:`ubfmpc.mpc.riccati`:
backward, the stage matrix [R_D; √ω G; S_{i+1} [B̃ Ã]] is triangularised by Householder
reflections (R_D, the triangular factor of [D_u D_x], is the same at every stage and iteration),
giving V_i(z) = ‖S_i z + s_i‖²; forward, u_i = −R_uu,i⁻¹ (R_uz,i z_i + r_u,i). The reflections
are kept, so the corrector's right-hand side reuses the predictor's factorisation: one
factorisation per iteration, O(N (m + n_z)(nu + n_z)²) flops. The states are always those
simulated from the inputs, so the dynamics hold exactly.

Stopping: the row residuals |c_k − t_k|, the stationarity residual (the gradient of the
Lagrangian in U, by an adjoint sweep) and the complementarity μ below ``TOL`` relative to the
problem's scales. Infeasibility of the hard rows is detected by a Farkas certificate from the
iterate's multipliers: the multipliers λ of the hard rows other than input boxes give, for every
feasible plan U in the input boxes, Σ λ_k c_k(U) ≥ 0; this sum is affine in U, and its maximum
over the box (an O(N) adjoint sweep) below zero proves that no U keeps those rows. Without a
certificate by ``MAX_ITERATIONS`` the status says so (:data:`MAX_ITER`).

The rows of each stage matrix are sorted by decreasing norm before its Householder QR (the
weights ω span 1e-20 … 1e20 near the end; unsorted, heavy rows below light ones cost the last
eight digits of the step, Cox & Higham 1998); the Newton step is solved for the change of the
iterate, and the per-row elimination is written without cancellation.

Warm start (across MPC steps): measured and not used. Starting from the previous step's plan
shifted by one stage (its last input repeated; slacks pushed interior, multipliers restarted)
took 13.9 / 21.8 / 25.1 iterations against 13.5 / 23.3 / 27.8 from zero at N = 10 / 40 / 80 on
the robot's replayed steps (measured when the solver was written): an interior point gains little
from an old, nearly complementary point. So nothing carries over between steps; ``U0`` of
:meth:`StagewiseQP.solve` stays for callers who want to try.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ubfmpc.mpc.constraints import StageRows
from ubfmpc.mpc.stage_cost import cost_rows, feedback

__all__ = ["MAX_ITERATIONS", "StagewiseQP", "StagewiseResult"]

#: Termination statuses of the interior point.
OPTIMAL, MAX_ITER, INFEASIBLE, SINGULAR = 0, 1, 2, 3
STATUS_NAMES = ("optimal", "max_iterations", "infeasible", "singular")

#: Interior-point iterations before :data:`MAX_ITER` is returned.
MAX_ITERATIONS = 100
#: The stopping tolerance: row residuals |c_k − t_k| ≤ TOL (1 + |bound|); the stationarity
#: residuals in U and in the slacks ≤ 100 TOL relative to their largest term; each pair
#: (t_k, λ_k) resolved to 1e-3 TOL (t_k against its row's scale, or λ_k's force against the
#: cost gradient's).
TOL = 1e-10
_STEP = 0.995  # fraction τ of the way to the boundary a step goes (nearer 1 as μ falls)
_STALL = 5  # iterations without a better iterate before the best one is taken
_ACCEPT = 1e3  # how far above the tolerances the best iterate may be and still be "optimal"


@njit(cache=True)
def _qr_keep(T, p, tau):
    """In place: the Householder QR of T (L × p), the vectors kept below the diagonal of column
    c, τ_c in ``tau`` (H_c = I − τ_c v vᵀ, v = [1; T[c+1:, c]], reflector as LAPACK dlarfg)."""
    L = T.shape[0]
    for c in range(p):
        sigma = 0.0
        for r in range(c + 1, L):
            sigma += T[r, c] * T[r, c]
        if sigma == 0.0:
            tau[c] = 0.0
            continue
        a = T[c, c]
        beta = -np.sqrt(a * a + sigma) if a >= 0.0 else np.sqrt(a * a + sigma)
        v0 = a - beta
        tau[c] = -v0 / beta
        for r in range(c + 1, L):
            T[r, c] /= v0
        for j in range(c + 1, p):
            w = T[c, j]
            for r in range(c + 1, L):
                w += T[r, c] * T[r, j]
            w *= tau[c]
            T[c, j] -= w
            for r in range(c + 1, L):
                T[r, j] -= w * T[r, c]
        T[c, c] = beta


@njit(cache=True)
def _apply_qt(T, tau, p, y):
    """In place: y ← Qᵀ y with the reflections :func:`_qr_keep` kept in T, tau."""
    L = T.shape[0]
    for c in range(p):
        if tau[c] == 0.0:
            continue
        w = y[c]
        for r in range(c + 1, L):
            w += T[r, c] * y[r]
        w *= tau[c]
        y[c] -= w
        for r in range(c + 1, L):
            y[r] -= w * T[r, c]


@njit(cache=True)
def _factor(RD, G, omega, At, Bt, Tk, tau, perm, M, S):
    """Backward sweep of the weighted problem's factors (module docstring): Tk[i] holds R_uu,i,
    R_uz,i, S_i and the reflections of stage i, whose rows [√ω G; R_D; S_{i+1} [B̃ Ã]] were
    sorted by decreasing norm first (``perm[i]``, so that Householder QR is accurate when ω
    spans many orders of magnitude: Cox & Higham 1998). M (L, p) is work space. Returns 0, or
    i + 1 if R_uu,i is singular."""
    N, L, p = Tk.shape
    m = G.shape[0]
    nz = At.shape[0]
    nu = p - nz
    norms = np.empty(L)
    S[:, :] = 0.0  # S_N
    for i in range(N - 1, -1, -1):
        for r in range(m):
            sw = np.sqrt(omega[i, r])
            for c in range(p):
                M[r, c] = sw * G[r, c]  # √ω_ir G_r
        M[m : m + p, :] = RD
        for r in range(nz):  # S_{i+1} [B̃ Ã], S_{i+1} upper triangular
            for c in range(nu):
                acc = 0.0
                for k in range(r, nz):
                    acc += S[r, k] * Bt[k, c]
                M[m + p + r, c] = acc
            for c in range(nz):
                acc = 0.0
                for k in range(r, nz):
                    acc += S[r, k] * At[k, c]
                M[m + p + r, nu + c] = acc
        for r in range(L):
            norms[r] = -np.max(np.abs(M[r]))
        perm[i] = np.argsort(norms, kind="mergesort")  # decreasing norm, ties in order
        T = Tk[i]
        for r in range(L):
            T[r] = M[perm[i, r]]
        _qr_keep(T, p, tau[i])
        for r in range(nu):
            if T[r, r] == 0.0:
                return i + 1
        S[:, :] = T[nu:p, nu:p]  # (its strict lower part holds reflections, never read)
    return 0


@njit(cache=True)
def _solve(Tk, tau, perm, E, omega, beta, At, Bt, dU, dZ, ru, y, s):
    """The Newton step with the factors of :func:`_factor`: the minimiser (dU (N, nu), its
    states dZ (N + 1, nz) from dZ_0 = 0) of Σ_i ‖E_i + R_D [du_i; dz_i]‖² + ω_ir (G_r [du_i;
    dz_i] − β_ir)², E_i = R_D [u_i; z_i] + d̃_i the stage cost's residual at the iterate."""
    N, L, p = Tk.shape
    m = beta.shape[1]
    nz = At.shape[0]
    nu = p - nz
    s[:] = 0.0  # s_N
    for i in range(N - 1, -1, -1):
        for r in range(L):  # the right-hand side [−√ω β; E_i; s_{i+1}], rows as sorted
            k = perm[i, r]
            if k < m:
                y[r] = -np.sqrt(omega[i, k]) * beta[i, k]
            elif k < m + p:
                y[r] = E[i, k - m]
            else:
                y[r] = s[k - m - p]
        _apply_qt(Tk[i], tau[i], p, y)
        ru[i] = y[:nu]
        s[:] = y[nu:p]
    dZ[0] = 0.0
    for i in range(N):
        feedback(Tk[i], ru[i], dZ[i], dU[i])  # R_uu,i du = −(R_uz,i dz + r_u,i)
        _step_state(At, Bt, dZ[i], dU[i], dZ[i + 1])


@njit(cache=True)
def _cost_residual(RD, dt, U, Z, E):
    """E_i = R_D [u_i; z_i] + d̃_i, the residual of stage i's cost ‖·‖² (less constant rows)."""
    N, nu = U.shape
    p = RD.shape[0]
    for i in range(N):
        for r in range(p):
            acc = dt[i, r]
            for c in range(r, p):
                acc += RD[r, c] * (U[i, c] if c < nu else Z[i, c - nu])
            E[i, r] = acc


@njit(cache=True)
def _step_state(At, Bt, z, u, out):
    """out = Ã z + B̃ u."""
    for r in range(At.shape[0]):
        acc = 0.0
        for c in range(At.shape[1]):
            acc += At[r, c] * z[c]
        for c in range(Bt.shape[1]):
            acc += Bt[r, c] * u[c]
        out[r] = acc


@njit(cache=True)
def _rows(G, U, Z, a):
    """Row values a_ir = G_r [u_i; z_i]."""
    N, nu = U.shape
    for i in range(N):
        for r in range(G.shape[0]):
            acc = 0.0
            for c in range(nu):
                acc += G[r, c] * U[i, c]
            for c in range(Z.shape[1]):
                acc += G[r, nu + c] * Z[i, c]
            a[i, r] = acc


@njit(cache=True)
def _adjoint(RD, E, G, At, Bt, Y, with_cost, grad):
    """grad (N, nu) = ∂/∂U of [½J (if ``with_cost``; E from :func:`_cost_residual`) −
    Σ_ir Y_ir a_ir], the states eliminated by the dynamics (an adjoint sweep; ½J without the
    soft terms)."""
    N, nu = grad.shape
    p, m, nz = RD.shape[0], G.shape[0], At.shape[0]
    costate = np.zeros(nz)  # ν_{i+1}
    g = np.empty(p)
    new = np.empty(nz)
    for i in range(N - 1, -1, -1):
        for c in range(p):  # R_Dᵀ E_i − G_ᵀ Y_i
            acc = 0.0
            if with_cost:
                for r in range(c + 1):
                    acc += RD[r, c] * E[i, r]
            for r in range(m):
                acc -= G[r, c] * Y[i, r]
            g[c] = acc
        for c in range(nu):
            acc = g[c]
            for k in range(nz):
                acc += Bt[k, c] * costate[k]
            grad[i, c] = acc
        for c in range(nz):
            acc = g[nu + c]
            for k in range(nz):
                acc += At[k, c] * costate[k]
            new[c] = acc
        costate[:] = new


@njit(cache=True)
def _farkas(RD, G, At, Bt, U, a, lo, hi, lam_l, lam_u, has_l, has_u, hard, box_lo, box_hi):
    """True when the multipliers of the hard non-box rows prove them infeasible over the input
    box (module docstring): max over the box of Σ λ_k c_k(U) < 0, by a margin above rounding
    (every plan in the box then has some c_k < 0: no plan keeps the rows)."""
    N, nu = U.shape
    m = G.shape[0]
    Y = np.zeros((N, m))
    total = 0.0  # Σ λ_k c_k(U) at the iterate
    size = 0.0  # Σ |λ_k c_k| (rounding scale)
    for i in range(N):
        for r in range(m):
            if not hard[r]:
                continue
            if has_l[r]:
                Y[i, r] += lam_l[i, r]
                total += lam_l[i, r] * (a[i, r] - lo[i, r])
                size += abs(lam_l[i, r] * (a[i, r] - lo[i, r]))
            if has_u[r]:
                Y[i, r] -= lam_u[i, r]
                total += lam_u[i, r] * (hi[i, r] - a[i, r])
                size += abs(lam_u[i, r] * (hi[i, r] - a[i, r]))
    if total >= 0.0:
        return False
    grad = np.empty((N, nu))
    _adjoint(RD, RD, G, At, Bt, Y, False, grad)  # ∂/∂U of −Σ Y a = −(Σ λ c)'s gradient
    g_max = 0.0
    for i in range(N):
        for c in range(nu):
            g_max = max(g_max, abs(grad[i, c]))
    high = total  # max over the box of Σ λ c(V) = total + Σ g (V − U), g = −grad
    for i in range(N):
        for c in range(nu):
            g = -grad[i, c]
            if abs(g) <= 1e-12 * g_max:
                continue
            bound = box_hi[i, c] if g > 0.0 else box_lo[i, c]
            if not np.isfinite(bound):
                return False  # the sum grows without bound along an open input
            high += g * (bound - U[i, c])
            size += abs(g * U[i, c])
    return high < -1e-9 * size


@njit(cache=True)
def _rc_over_lambda(t, lam, dt, dlam, sigma_mu, corrector):
    """rc / λ of one inequality: rc = t λ (predictor), + Δt_a Δλ_a − σμ (corrector)."""
    rc = t * lam
    if corrector:
        rc += dt * dlam - sigma_mu
    return rc / lam


@njit(cache=True)
def _ipm(RD, dt, G, At, Bt, z0, lo, hi, weight, quad, hard, box_lo, box_hi, U, max_iter, tol):
    """The interior point of the module docstring from the plan U (N, nu), overwritten by the
    solution. Returns (status, iterations, slacks s (N, m), active (N, m) bool, the cost J less
    the constant rows below R_D, the largest hard-row violation relative to its scale)."""
    N, nu = U.shape
    m = G.shape[0]
    nz = At.shape[0]
    p = nu + nz
    L = p + m + nz
    Tk = np.empty((N, L, p))
    tau = np.empty((N, p))
    perm = np.empty((N, L), dtype=np.int64)
    Mw = np.empty((L, p))
    Sf = np.empty((nz, nz))
    ru = np.empty((N, nu))
    yv = np.empty(L)
    sv = np.empty(nz)
    Z = np.empty((N + 1, nz))
    dZ = np.empty((N + 1, nz))
    a, da_ = np.empty((N, m)), np.empty((N, m))
    E = np.empty((N, p))
    has_l = np.empty(m, dtype=np.bool_)
    has_u = np.empty(m, dtype=np.bool_)
    soft = weight > 0.0
    for r in range(m):
        has_l[r] = np.isfinite(lo[0, r])
        has_u[r] = np.isfinite(hi[0, r])
    Z[0] = z0
    for i in range(N):
        _step_state(At, Bt, Z[i], U[i], Z[i + 1])
    _rows(G, U, Z, a)

    # scales: of each row (its bounds; 1 for bounds at 0), of its initial slacks θ (inside a
    # quarter of the interval), of the multipliers
    rs = np.zeros((N, m))
    theta = np.empty((N, m))
    for i in range(N):
        for r in range(m):
            if has_l[r]:
                rs[i, r] = max(rs[i, r], abs(lo[i, r]))
            if has_u[r]:
                rs[i, r] = max(rs[i, r], abs(hi[i, r]))
            if rs[i, r] == 0.0:
                rs[i, r] = 1.0
            theta[i, r] = 1e-2 * rs[i, r]
            if has_l[r] and has_u[r]:
                theta[i, r] = max(min(theta[i, r], 0.25 * (hi[i, r] - lo[i, r])), 1e-6 * rs[i, r])
    hu = 0.0  # the stage Hessian's largest diagonal entry in u: λ's scale in the stopping test
    hz = 0.0  # in (u, z): the initial multipliers
    for c in range(p):
        acc = 0.0
        for r in range(c + 1):
            acc += RD[r, c] * RD[r, c]
        hz = max(hz, acc)
        if c < nu:
            hu = max(hu, acc)
    lam0 = max(hu, 1e-300)
    lam_start = max(hz, lam0)

    # initial point: slacks interior, multipliers at the Hessian's scale
    s = np.zeros((N, m))
    tl, tu, ts = np.ones((N, m)), np.ones((N, m)), np.ones((N, m))
    ll, lu, ls = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    n_ineq = 0
    for i in range(N):
        for r in range(m):
            th = theta[i, r]
            # a soft row's three multipliers share ½ weight (its slack's stationarity holds)
            lam = weight[r] / 6.0 if soft[r] else lam_start
            if soft[r]:
                out = 0.0
                if has_l[r]:
                    out = max(out, lo[i, r] - a[i, r])
                if has_u[r]:
                    out = max(out, a[i, r] - hi[i, r])
                s[i, r] = out + th
                ts[i, r] = s[i, r]
                ls[i, r] = lam
                n_ineq += 1
            if has_l[r]:
                tl[i, r] = max(a[i, r] + s[i, r] - lo[i, r], th)
                ll[i, r] = lam
                n_ineq += 1
            if has_u[r]:
                tu[i, r] = max(hi[i, r] - a[i, r] + s[i, r], th)
                lu[i, r] = lam
                n_ineq += 1

    # per-iteration arrays
    rl, rup, rsl, rS = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    dl, du, dsl = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    el, eu, es = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    omega, beta = np.ones((N, m)), np.zeros((N, m))
    gl, gu, gsl = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    Fl, Fu, Fs = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    ql, qu, qs = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    dtl, dtu, dts = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    dll, dlu, dls = np.zeros((N, m)), np.zeros((N, m)), np.zeros((N, m))
    dS = np.zeros((N, m))
    dU = np.empty((N, nu))
    Yd = np.empty((N, m))
    grad = np.empty((N, nu))
    gscale = 0.0  # the cost's gradient at the start: the dual residual's scale
    _cost_residual(RD, dt, U, Z, E)
    _adjoint(RD, E, G, At, Bt, np.zeros((N, m)), True, grad)
    for i in range(N):
        for c in range(nu):
            gscale = max(gscale, abs(grad[i, c]))
    gscale = max(gscale, 1e-300)
    gn = np.zeros(m)  # the largest entry of each row G_r
    for r in range(m):
        for c in range(p):
            gn[r] = max(gn[r], abs(G[r, c]))

    status = MAX_ITER
    it = 0
    alpha = 0.0
    best, best_it = np.inf, 0
    U_best, s_best = U.copy(), s.copy()
    while True:
        # residuals and the convergence test
        mu = 0.0
        res_p = 0.0
        res_s = 0.0
        res_c = 0.0  # the largest unresolved pair: min(t / its row's scale, λ's force / gscale)
        for i in range(N):
            for r in range(m):
                Yd[i, r] = 0.0
                if has_l[r]:
                    rl[i, r] = a[i, r] + s[i, r] - lo[i, r] - tl[i, r]
                    res_p = max(res_p, abs(rl[i, r]) / rs[i, r])
                    mu += tl[i, r] * ll[i, r]
                    res_c = max(res_c, min(tl[i, r] / rs[i, r], ll[i, r] * gn[r] / gscale))
                    Yd[i, r] += ll[i, r]
                if has_u[r]:
                    rup[i, r] = hi[i, r] - a[i, r] + s[i, r] - tu[i, r]
                    res_p = max(res_p, abs(rup[i, r]) / rs[i, r])
                    mu += tu[i, r] * lu[i, r]
                    res_c = max(res_c, min(tu[i, r] / rs[i, r], lu[i, r] * gn[r] / gscale))
                    Yd[i, r] -= lu[i, r]
                if soft[r]:
                    rsl[i, r] = s[i, r] - ts[i, r]
                    res_p = max(res_p, abs(rsl[i, r]) / rs[i, r])
                    mu += ts[i, r] * ls[i, r]
                    res_c = max(res_c, min(ts[i, r] / rs[i, r], ls[i, r] / (0.5 * weight[r])))
                    rS[i, r] = 0.5 * weight[r] + quad[r] * s[i, r] - ll[i, r] - lu[i, r] - ls[i, r]
                    res_s = max(res_s, abs(rS[i, r]) / (0.5 * weight[r]))
        mu = mu / max(n_ineq, 1)
        _adjoint(RD, E, G, At, Bt, Yd, True, grad)
        res_d = 0.0
        for i in range(N):
            for c in range(nu):
                res_d = max(res_d, abs(grad[i, c]))
        force = gscale  # the dual residual relative to its largest term
        for i in range(N):
            for r in range(m):
                force = max(force, abs(Yd[i, r]) * gn[r])
        res_d /= force

        merit = max(res_p / tol, max(res_d, res_s) / (1e2 * tol), res_c / (1e-1 * tol))
        if merit <= 1.0:
            status = OPTIMAL
            break
        if merit < best:  # the best iterate so far is kept: rounding limits the last digits
            best, best_it = merit, it
            U_best[:, :] = U
            s_best[:, :] = s
        stalled = best <= _ACCEPT and it - best_it >= _STALL  # near the end, no progress
        if stalled or it >= max_iter:  # back to the best iterate
            if best <= _ACCEPT:
                status = OPTIMAL
            U[:, :] = U_best
            s[:, :] = s_best
            for i in range(N):
                _step_state(At, Bt, Z[i], U[i], Z[i + 1])
            _rows(G, U, Z, a)
            _cost_residual(RD, dt, U, Z, E)
            break
        if res_p > tol and _farkas(
            RD, G, At, Bt, U, a, lo, hi, ll, lu, has_l, has_u, hard, box_lo, box_hi
        ):
            status = INFEASIBLE
            break
        it += 1

        # the weights of the Newton system and its factorisation: per row, X_k = Δc_k + e_k =
        # γ_k Δa + F_k after Δs is eliminated (γ, F written out without cancellation)
        for i in range(N):
            for r in range(m):
                dl[i, r] = ll[i, r] / tl[i, r] if has_l[r] else 0.0
                du[i, r] = lu[i, r] / tu[i, r] if has_u[r] else 0.0
                if soft[r]:
                    dsl[i, r] = ls[i, r] / ts[i, r]
                    sig = quad[r] + dl[i, r] + du[i, r] + dsl[i, r]
                    gl[i, r] = (quad[r] + 2.0 * du[i, r] + dsl[i, r]) / sig
                    gu[i, r] = -(quad[r] + 2.0 * dl[i, r] + dsl[i, r]) / sig
                    gsl[i, r] = (du[i, r] - dl[i, r]) / sig
                else:
                    gl[i, r], gu[i, r] = 1.0, -1.0
                # ω = δ_l γ_l − δ_u γ_u (soft: δ_l + δ_u − (δ_l − δ_u)² / Σ)
                omega[i, r] = dl[i, r] * gl[i, r] - du[i, r] * gu[i, r]
        info = _factor(RD, G, omega, At, Bt, Tk, tau, perm, Mw, Sf)
        if info != 0:
            status = SINGULAR
            break

        alpha = 1.0
        sigma_mu = 0.0
        for corrector in range(2):
            # e_k = rc_k / λ_k + r_k, rc_k = t_k λ_k (predictor) or + Δt_a Δλ_a − σμ (corrector)
            for i in range(N):
                for r in range(m):
                    if has_l[r]:
                        ql[i, r] = _rc_over_lambda(
                            tl[i, r], ll[i, r], dtl[i, r], dll[i, r], sigma_mu, corrector
                        )
                        el[i, r] = ql[i, r] + rl[i, r]
                    if has_u[r]:
                        qu[i, r] = _rc_over_lambda(
                            tu[i, r], lu[i, r], dtu[i, r], dlu[i, r], sigma_mu, corrector
                        )
                        eu[i, r] = qu[i, r] + rup[i, r]
                    if soft[r]:
                        qs[i, r] = _rc_over_lambda(
                            ts[i, r], ls[i, r], dts[i, r], dls[i, r], sigma_mu, corrector
                        )
                        es[i, r] = qs[i, r] + rsl[i, r]
                        d_l, d_u, d_s = dl[i, r], du[i, r], dsl[i, r]
                        sig = quad[r] + d_l + d_u + d_s
                        e_l, e_u, e_s = el[i, r], eu[i, r], es[i, r]
                        Fl[i, r] = (-rS[i, r] + (quad[r] + d_u + d_s) * e_l - d_u * e_u
                                    - d_s * e_s) / sig  # fmt: skip
                        Fu[i, r] = (-rS[i, r] - d_l * e_l + (quad[r] + d_l + d_s) * e_u
                                    - d_s * e_s) / sig  # fmt: skip
                        Fs[i, r] = (-rS[i, r] - d_l * e_l - d_u * e_u
                                    + (quad[r] + d_l + d_u) * e_s) / sig  # fmt: skip
                    else:
                        Fl[i, r], Fu[i, r] = el[i, r], eu[i, r]
                    kappa = dl[i, r] * Fl[i, r] - du[i, r] * Fu[i, r]
                    beta[i, r] = (Yd[i, r] - kappa) / omega[i, r]
            _solve(Tk, tau, perm, E, omega, beta, At, Bt, dU, dZ, ru, yv, sv)
            _rows(G, dU, dZ, da_)
            # the step of every variable (Δλ = −δ X, Δt = X − rc/λ), and the longest step
            # keeping t, λ ≥ 0
            alpha_max = 1.0
            for i in range(N):
                for r in range(m):
                    da = da_[i, r]
                    if has_l[r]:
                        dtl[i, r], dll[i, r], alpha_max = _pair_step(
                            gl[i, r] * da + Fl[i, r],
                            ql[i, r],
                            dl[i, r],
                            tl[i, r],
                            ll[i, r],
                            alpha_max,
                        )
                    if has_u[r]:
                        dtu[i, r], dlu[i, r], alpha_max = _pair_step(
                            gu[i, r] * da + Fu[i, r],
                            qu[i, r],
                            du[i, r],
                            tu[i, r],
                            lu[i, r],
                            alpha_max,
                        )
                    if soft[r]:
                        X = gsl[i, r] * da + Fs[i, r]
                        dS[i, r] = X - es[i, r]
                        dts[i, r], dls[i, r], alpha_max = _pair_step(
                            X, qs[i, r], dsl[i, r], ts[i, r], ls[i, r], alpha_max
                        )
            if corrector:
                gap = min(1.0 - _STEP, max(mu / lam0, 1e-10))  # 1 − τ, less as μ falls
                alpha = min(1.0, (1.0 - gap) * alpha_max)
            else:  # σ = (μ_aff / μ)³ from the affine step's complementarity
                mu_aff = 0.0
                for i in range(N):
                    for r in range(m):
                        if has_l[r]:
                            mu_aff += (tl[i, r] + alpha_max * dtl[i, r]) * (
                                ll[i, r] + alpha_max * dll[i, r]
                            )
                        if has_u[r]:
                            mu_aff += (tu[i, r] + alpha_max * dtu[i, r]) * (
                                lu[i, r] + alpha_max * dlu[i, r]
                            )
                        if soft[r]:
                            mu_aff += (ts[i, r] + alpha_max * dts[i, r]) * (
                                ls[i, r] + alpha_max * dls[i, r]
                            )
                mu_aff /= max(n_ineq, 1)
                sigma_mu = (mu_aff / mu) ** 3 * mu

        # the step
        for i in range(N):
            for c in range(nu):
                U[i, c] += alpha * dU[i, c]
            for r in range(m):
                s[i, r] += alpha * dS[i, r]
                tl[i, r] += alpha * dtl[i, r]
                ll[i, r] += alpha * dll[i, r]
                tu[i, r] += alpha * dtu[i, r]
                lu[i, r] += alpha * dlu[i, r]
                ts[i, r] += alpha * dts[i, r]
                ls[i, r] += alpha * dls[i, r]
        for i in range(N):
            _step_state(At, Bt, Z[i], U[i], Z[i + 1])
        _rows(G, U, Z, a)
        _cost_residual(RD, dt, U, Z, E)

    # the plan's rows: active (at a bound, or a soft one exceeded), hard ones' violation, cost
    active = np.zeros((N, m), dtype=np.bool_)
    violation = 0.0  # the largest of a hard row, relative to its scale
    J = 0.0  # ‖R_D [u_i; z_i] + d̃_i‖² summed, and the soft penalties
    for i in range(N):
        for c in range(p):
            J += E[i, c] * E[i, c]
        for r in range(m):
            near = 1e-7 * rs[i, r]
            low = has_l[r] and a[i, r] - lo[i, r] <= near
            high = has_u[r] and hi[i, r] - a[i, r] <= near
            active[i, r] = low or high or (soft[r] and s[i, r] > near)
            if soft[r]:
                J += weight[r] * s[i, r] + quad[r] * s[i, r] * s[i, r]
            else:
                out = 0.0
                if has_l[r]:
                    out = max(out, lo[i, r] - a[i, r])
                if has_u[r]:
                    out = max(out, a[i, r] - hi[i, r])
                violation = max(violation, out / rs[i, r])
    return status, it, s, active, J, violation


@njit(cache=True)
def _inside(At, Bt, G, z0, U, lo, hi):
    """True when every row of the plan U (N, nu) from z0 lies within [lo, hi] (N, m)."""
    N = U.shape[0]
    z, z_next = z0.copy(), np.empty(z0.size)
    nu = U.shape[1]
    for i in range(N):
        for r in range(G.shape[0]):
            acc = 0.0
            for c in range(nu):
                acc += G[r, c] * U[i, c]
            for c in range(z.size):
                acc += G[r, nu + c] * z[c]
            if acc < lo[i, r] or acc > hi[i, r]:
                return False
        _step_state(At, Bt, z, U[i], z_next)
        z[:] = z_next
    return True


@njit(cache=True)
def _pair_step(X, q, delta, t, lam, alpha_max):
    """The step of one pair (t_k, λ_k) from its X (module docstring: Δt = X − rc/λ,
    Δλ = −δ X, q = rc/λ), and ``alpha_max`` shortened to keep both ≥ 0:
    (Δt, Δλ, alpha_max)."""
    dt = X - q
    dlam = -delta * X
    alpha_max = _limit(alpha_max, t, dt)
    return dt, dlam, _limit(alpha_max, lam, dlam)


@njit(cache=True)
def _limit(alpha, v, dv):
    """The largest step ≤ alpha keeping v + step·dv ≥ 0 (v > 0)."""
    if dv < 0.0:
        return min(alpha, -v / dv)
    return alpha


@dataclass(frozen=True)
class StagewiseResult:
    """The stage-wise QP's solution.

    Attributes
    ----------
    U : ndarray, shape (N nu,)
        The plan (u_0, …, u_{N−1}).
    J : float
        Its cost (eq. 13 plus the soft penalties).
    slack : ndarray, shape (N, m)
        The soft rows' slacks s (0 on hard rows).
    active : ndarray of bool, shape (N, m)
        Row r of stage i at a bound (within 1e-7 of its scale) or exceeded (soft).
    status : str
        ``"optimal"``, ``"max_iterations"``, ``"infeasible"`` (the hard rows, certified) or
        ``"singular"`` (some R_uu,i, when a q_u is zero).
    iterations : int
        Interior-point iterations.
    violation : float
        The plan's largest violation of a hard row, relative to 1 + |bound| (0 when kept).
    """

    U: np.ndarray
    J: float
    slack: np.ndarray
    active: np.ndarray
    status: str
    iterations: int
    violation: float


class StagewiseQP:
    """The stage-wise constrained QP of one MPC step (module docstring), built once per run for
    the rows and sizes.

    Parameters
    ----------
    C : ndarray, shape (ny, n)
    nu : int
    N : int
    q_yw, q_dy, q_u, q_du : ndarray
        The weight diagonals (ny,), (ny,), (nu,) of eq. 13 and (nu,) of the input-increment
        term (size 0: none).
    rows : StageRows
        The constraints' rows on one stage.
    """

    def __init__(self, C: np.ndarray, nu: int, N: int, q_yw: np.ndarray, q_dy: np.ndarray,
                 q_u: np.ndarray, q_du: np.ndarray, rows: StageRows) -> None:  # fmt: skip
        self.C = np.ascontiguousarray(C, dtype=float)
        ny, n = self.C.shape
        self.N, self.n, self.nu, self.ny = N, n, nu, ny
        self.q = (q_yw, q_dy, q_u, q_du)
        self.rows = rows
        # z = [x; u_{i−1}] when a row or the cost reads the previous input
        self.augmented = bool(np.any(rows.E_p != 0.0)) or q_du.size > 0
        nz = n + (nu if self.augmented else 0)
        self.nz, self.p = nz, nu + nz
        self._D = np.empty((max(2 * ny + nu + q_du.size, self.p), self.p + N))
        self._box = self._box_rows(rows)

    @staticmethod
    def _box_rows(rows: StageRows) -> list[tuple[int, int]]:
        """(row, input) of each hard input-box row (E_u a unit row, nothing else)."""
        out = []
        for r in range(rows.m):
            if rows.kinds[rows.source[r]] == "input" and rows.weight[r] == 0.0:
                out.append((r, int(np.argmax(rows.E_u[r]))))
        return out

    def stage_matrices(
        self, A: np.ndarray, B: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Ã, B̃ (the stage state's dynamics) and G (m, nu + nz) of the rows, for one step's
        A, B: the same for the rows and their fallback (which differ in weights only), so a
        step builds them once for :meth:`keeps` and every :meth:`solve`."""
        n, nu, nz, rows = self.n, self.nu, self.nz, self.rows
        At, Bt = np.zeros((nz, nz)), np.zeros((nz, nu))
        At[:n, :n], Bt[:n] = A, B
        G = np.zeros((rows.m, self.p))
        G[:, :nu] = rows.E_u + rows.E_x @ B
        G[:, nu : nu + n] = rows.E_x @ A
        if self.augmented:
            Bt[n:] = np.eye(nu)
            G[:, nu + n :] = rows.E_p
        return At, Bt, G

    def keeps(self, mats: tuple[np.ndarray, np.ndarray, np.ndarray], x_hat: np.ndarray,
              u_prev: np.ndarray, U: np.ndarray, lo: np.ndarray,
              hi: np.ndarray) -> bool:  # fmt: skip
        """Whether the plan U (N nu,) keeps every row within ``lo, hi`` (N, m); ``mats``: the
        step's :meth:`stage_matrices`."""
        At, Bt, G = mats
        lo_, hi_ = np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float)
        return bool(_inside(At, Bt, G, self._z0(x_hat, u_prev), U.reshape(self.N, self.nu), lo_,
                            hi_))  # fmt: skip

    def _z0(self, x_hat: np.ndarray, u_prev: np.ndarray) -> np.ndarray:
        """The first stage state: x̂, or [x̂; u_{k−1}]."""
        return np.concatenate([x_hat, u_prev]) if self.augmented else np.array(x_hat, dtype=float)

    def solve(self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, W: np.ndarray,
              u_prev: np.ndarray, lo: np.ndarray, hi: np.ndarray,
              rows: StageRows | None = None, U0: np.ndarray | None = None,
              max_iter: int = MAX_ITERATIONS,
              mats: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
              ) -> StagewiseResult:  # fmt: skip
        """The constrained plan for the bounds ``lo, hi`` (N, m) of ``rows`` (default: the rows
        given at construction; the fallback's rows have the same shapes), from the plan ``U0``
        (N nu,) if given, else from zero; ``mats``: the step's :meth:`stage_matrices` (built
        here if not given)."""
        rows = self.rows if rows is None else rows
        N, nu, p = self.N, self.nu, self.p
        D = self._D
        cost_rows(A, B, self.C, W, *self.q, D, p)
        RD = np.ascontiguousarray(np.triu(D[:p, :p]))
        dt = np.ascontiguousarray(D[:p, p:].T)
        At, Bt, G = self.stage_matrices(A, B) if mats is None else mats
        z0 = self._z0(x_hat, u_prev)
        box_lo, box_hi = np.full((N, nu), -np.inf), np.full((N, nu), np.inf)
        for r, j in self._box:
            box_lo[:, j] = np.maximum(box_lo[:, j], lo[:, r])
            box_hi[:, j] = np.minimum(box_hi[:, j], hi[:, r])
        U = np.zeros((N, nu)) if U0 is None else np.array(U0, dtype=float).reshape(N, nu)
        lo_ = np.ascontiguousarray(lo, dtype=float)
        hi_ = np.ascontiguousarray(hi, dtype=float)
        cert = rows.hard.copy()  # the rows a Farkas certificate combines: hard, not a box
        cert[[r for r, _ in self._box]] = False
        status, it, s, active, J, violation = _ipm(
            RD, dt, G, At, Bt, z0, lo_, hi_, rows.weight, rows.quadratic, cert, box_lo, box_hi,
            U, max_iter, TOL
        )  # fmt: skip
        J += float(np.sum(D[p:, p:] ** 2))  # the cost rows below R_D (constant)
        return StagewiseResult(U.reshape(-1), J, s, active, STATUS_NAMES[status], it, violation)
