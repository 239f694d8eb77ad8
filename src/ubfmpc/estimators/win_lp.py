"""WIN's LPs by a dual simplex on the window's banded basis (``WINOptions.solver = "dual"``).

The LPs are those of :mod:`ubfmpc.estimators.win` (min-θ fit, then the 2n window-end bounds).
In the scaled state ξ_τ = x_τ / ρ̄ (elementwise; ρ̄ = ``settings.rho``) every constraint of the
window τ = s … k is one *row* j, a vector g_j over the window's columns with a centre c_j, a
weight t_j ∈ {0, 1} of the bound scale and a fixed half-width h_j::

    |g_j·ξ − c_j| ≤ t_j θ + h_j

    transition (τ, i), τ > s :  ξ_{τ,i} − (Ã_{τ−1} ξ_{τ−1})_i,  c = (B_{τ−1}u_{τ−1})_i / ρ̄_i,  t = 1
                                (Ã = diag(1/ρ̄) A diag(ρ̄))
    measurement (τ, l), τ ≥ 1:  (C̃ ξ_τ)_l,  c = y_{τ,l} / r̄_l,  t = 1   (C̃ = diag(1/r̄) C diag(ρ̄))
    prior (0, i), s = 0       :  ξ_{0,i},  c = mid_i / ρ̄_i,  h = halfwidth_i / ρ̄_i,  t = 0
    artificial (τ, i)         :  ξ_{τ,i},  c = ξ̄_{τ,i},  h = BIG,  t = 0

The artificial bounds (ξ̄: the last min-θ solution, shifted, and its prediction for the new
block) are the dual simplex's *artificial bounding*: they never bind at the optimum (checked:
an optimal basis holding one is a failure), but they fill a basis that the window's slide left
rank-deficient. Each row gives the two inequalities of sign σ = ±1::

    σ (g_j·ξ − c_j) − t_j θ ≤ h_j.

Both LPs read ``max cᵀz`` over these inequalities, z = (ξ, θ) with c = −e_θ (min θ) or z = ξ,
θ = θ_b fixed and c = ±e_{k,i} (the box ends). A basis is a set 𝓑 of N = dim z active
inequalities (j, σ_j) with nonsingular matrix B (rows σ_j a_j) and multipliers μ = B⁻ᵀc ≥ 0
(dual feasible); z = B⁻¹b is its vertex. One iteration of the dual simplex (Dantzig's rule on
the largest violation, Harris's two-pass ratio test)::

    p = argmax_j (|g_j·ξ − c_j| − t_j θ − h_j)          entering row, σ_p its violated side
    α = B⁻ᵀ a_p                                          a_p in terms of the active rows
    q = argmin_{α_i > 0} μ_i / α_i                        leaving row (keeps μ ≥ 0)
    𝓑 ← 𝓑 − q + p

and it stops when no row is violated by more than ``FEAS_TOL`` (θ units): z is then optimal.

*Any* nonsingular set of rows is a dual feasible start: the box LP's rows all have two finite
sides, so a row with μ_j < 0 takes its other side (bound flipping, μ_j → |μ_j|); for the min-θ
LP, λ = F⁻ᵀc for the unsigned rows is the null vector of the reference rows' g's (Stiefel's
exchange), and the sides σ_j = ε sign λ_j are dual feasible for either ε — the one with the
larger θ is taken (the *cold* start: the prior or artificial rows of the first block and every
transition).

Warm start (``DualWindow``): each LP restarts from the basis it ended with one step earlier —
the rows of the time that left the window dropped, the n transitions into the new time added
(side σ_i: that of the transition into k − 1 of the same state when it is in the basis, else
+1). Dropping rows only relaxes the LP, so the previous vertex ξ̄ (with the new block
ξ̄_k = Ãξ̄_{k−1} + b̃ + σθ) is primal feasible but for the new rows; if the slide left the basis
rank-deficient (the leaving time held more than n of its rows), the factorisation fills it
with artificial rows pinned at ξ̄. *Phase 1* (primal simplex, the rows violated at ξ̄ set
aside) releases each artificial row along its edge to the first blocking row; the min-θ LP
then also leaves rows of negative μ until μ ≥ 0 (its optimum without the new rows). *Phase 2*
is the dual simplex above with the new rows, the new θ_b and (box LPs) the new objective, whose
sides bound flipping sets. Every LP is solved in the deviation δ = ξ − ξ̄ from its carried vertex
(:func:`_deviation`): ξ is ≈ 10⁵ for the robot while a strip of noise-free data is ≈ 10⁻⁶ wide.

Linear algebra: the rows of B sorted by time form a band matrix (a row touches at most two
consecutive blocks of n columns; the θ column is a dense border), factorised by Gaussian
elimination with threshold partial pivoting on a *pool* of candidate rows (:func:`_factor`):
a column without a pivot gets an artificial row (rank repair), a row left over at the end is
dependent and dropped. With band width w ≈ 2n a factorisation costs O(N w²) and a solve
O(N w): linear in the window length M. A basis is factorised once per LP; each pivot replaces
one row in place and appends an eta (the product form of the update, :func:`_push_eta`), so a
pivot costs two solves, O(N w + t N) after t updates, instead of a factorisation.
:func:`_solve_step` runs a whole step — the carry of every basis, the min-θ LP, the 2n box LPs
and their retries — in one compiled call.

Row codes: ``code = τ·R + slot`` with R = 3n + ny; slots [0, n) transition into τ, [n, n+ny)
measurement, [n+ny, 2n+ny) prior, [2n+ny, 3n+ny) artificial. Sorting by code sorts by time.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ubfmpc.estimators.base import EstimatorSettings

BIG = 1e8
"""Half-width h of the artificial bounds |ξ_{τ,i} − ξ̄_{τ,i}| ≤ BIG (scaled state units)."""
FEAS_TOL = 1e-9
"""Largest violation an optimal vertex may leave, in scaled state units (rows have unit
coefficients)."""
PIVOT_TOL = 1e-11
"""Smallest pivot the factorisation accepts; below it the column gets an artificial row."""
RATIO_TOL = 1e-7
"""Entries of α below RATIO_TOL·max(1, max|α|) are not pivots of the ratio test."""
DUAL_TOL = 1e-12
"""Harris's tolerance on μ ≥ 0 (relative to max μ)."""
THRESHOLD = 0.1
"""Threshold pivoting: a pooled row is preferred if its pivot is ≥ THRESHOLD × the largest."""

MAX_ITER_PER_COLUMN = 10
"""Iteration limit of one LP: this many per column of the window."""

# status codes of one LP solve
OPTIMAL, SINGULAR, INFEASIBLE, ITERATIONS, ARTIFICIAL = 0, 1, 2, 3, 4


@njit(cache=True)
def _row(code, s, n, ny, M, At, Ct, kap, buf):
    """Row ``code`` in the local columns of the window starting at time s.

    Writes the coefficients g into ``buf[:length]`` (columns ``lo … lo + length − 1``) and
    returns ``(lo, length, t)``: the row reads |g·ξ − c| ≤ tθ + h, with c and h those of
    :func:`_row_constants` (called per row in the factorisation, so it takes only the arrays
    it reads: each array argument costs a reference count).
    """
    R = 3 * n + ny
    tau = code // R
    slot = code - tau * R
    b = tau % (M + 1)
    base = n * (tau - s)
    if slot < n:  # ξ_{τ,i} − (Ã ξ_{τ−1})_i ∈ b̃_i ± θ
        for j in range(n):
            buf[j] = -At[b, slot, j]
        for j in range(slot):
            buf[n + j] = 0.0
        buf[n + slot] = 1.0
        return base - n, n + slot + 1, 1.0
    if slot < n + ny:  # (C̃ ξ_τ)_l ∈ ỹ_l ± κ_l θ
        m = slot - n
        for j in range(n):
            buf[j] = Ct[m, j]
        return base, n, kap[m]
    buf[0] = 1.0
    if slot < 2 * n + ny:  # ξ_{0,i} ∈ prior
        return base + slot - n - ny, 1, 0.0
    return base + slot - 2 * n - ny, 1, 0.0  # ξ_{τ,i} ∈ ξ̄_{τ,i} ± BIG


@njit(cache=True)
def _row_constants(s, k, M, n, ny, data, xbar, ex, tl, cl, hl):
    """For every local code (τ − s)·R + slot of the window s … k: whether the row exists
    (``ex``: 0 no (:func:`_exists`), 1 yes, 2 an artificial row) and its t, c, h
    (|g·ξ − c| ≤ tθ + h, as :func:`_row`), so that the loops over rows index arrays instead of
    calling a function with the data per row."""
    bt, yt, kap, pmid, phw = data[1], data[2], data[4], data[5], data[6]
    R = 3 * n + ny
    for tau in range(s, k + 1):
        b = tau % (M + 1)
        lc0 = (tau - s) * R
        for slot in range(R):
            lc = lc0 + slot
            ex[lc] = (2 if slot >= 2 * n + ny else 1) if _exists(tau, slot, s, n, ny) else 0
            if slot < n:
                tl[lc], cl[lc], hl[lc] = 1.0, bt[b, slot], 0.0
            elif slot < n + ny:
                tl[lc], cl[lc], hl[lc] = kap[slot - n], yt[b, slot - n], 0.0
            elif slot < 2 * n + ny:
                i = slot - n - ny
                tl[lc], cl[lc], hl[lc] = 0.0, pmid[i], phw[i]
            else:
                tl[lc], cl[lc], hl[lc] = 0.0, xbar[b, slot - 2 * n - ny], BIG


@njit(cache=True)
def _residuals(s, k, M, n, ny, At, bt, yt, Ct, pmid, xbar, z, gz, d, gd, with_d):
    """g_j·z − c_j into ``gz`` and (``with_d``) g_j·d into ``gd`` for every row of the window
    s … k, indexed by local code (τ − s)·R + slot; the same sums as over :func:`_row`'s
    coefficients, block by block (≈ (n² + n·ny)·(k − s + 1) multiply-adds)."""
    R = 3 * n + ny
    for tau in range(s, k + 1):
        b = tau % (M + 1)
        base = n * (tau - s)
        lc0 = (tau - s) * R
        if tau > s:  # ξ_{τ,i} − (Ã ξ_{τ−1})_i − b̃_i
            for i in range(n):
                g = -bt[b, i]
                gv = 0.0
                for j in range(n):
                    g += -At[b, i, j] * z[base - n + j]
                    if with_d:
                        gv += -At[b, i, j] * d[base - n + j]
                gz[lc0 + i] = g + z[base + i]
                if with_d:
                    gd[lc0 + i] = gv + d[base + i]
        if tau >= 1:  # (C̃ ξ_τ)_l − ỹ_l
            for m in range(ny):
                g = -yt[b, m]
                gv = 0.0
                for j in range(n):
                    g += Ct[m, j] * z[base + j]
                    if with_d:
                        gv += Ct[m, j] * d[base + j]
                gz[lc0 + n + m] = g
                if with_d:
                    gd[lc0 + n + m] = gv
        for i in range(n):
            if tau == 0 and s == 0:  # ξ_{0,i} − mid_i
                gz[lc0 + n + ny + i] = -pmid[i] + z[base + i]
                if with_d:
                    gd[lc0 + n + ny + i] = d[base + i]
            gz[lc0 + 2 * n + ny + i] = -xbar[b, i] + z[base + i]  # artificial: ξ − ξ̄
            if with_d:
                gd[lc0 + 2 * n + ny + i] = d[base + i]


@njit(cache=True)
def _row_start(code, s, n, ny):
    """First block column of row ``code`` (nondecreasing along sorted codes)."""
    R = 3 * n + ny
    tau = code // R
    base = n * (tau - s)
    return base - n if code - tau * R < n else base


@njit(cache=True)
def _factor(pool_code, pool_sign, pool_prio, P, ncol, has_theta, s, n, ny, M, data, xbar, ws):
    """Factorise the rows of the pool (sorted by code) into a basis; returns (status, P).

    Gaussian elimination column by column (θ last): the pivot of column j is taken among the
    live rows covering j, largest first, a basis row (prio 0) preferred to a spare one
    (prio 1) if within THRESHOLD. A column with no pivot ≥ PIVOT_TOL gets an artificial row
    (appended to the pool); rows never chosen are dependent and leave the basis. ``ws``
    keeps the factors: ``piv[j]`` the pivot row of column j, the rows' values ``V`` in a
    circular buffer over columns, and the elimination ``row_r −= l·row_p`` as ops.
    """
    At, Ct, kap = data[0], data[3], data[4]
    V, lo, hi, tv, used, piv, op_r, op_p, op_l, nops, buf, live = ws
    W = V.shape[1] - 1  # a mask: the width is a power of two
    for r in range(P):
        code = pool_code[r]
        lo_r, length, t = _row(code, s, n, ny, M, At, Ct, kap, buf)
        for j in range(length):
            V[r, (lo_r + j) & W] = buf[j]
        lo[r] = lo_r
        hi[r] = lo_r + length - 1
        tv[r] = -pool_sign[r] * t if has_theta else 0.0  # F row (g_j, −σ_j t_j)
        used[r] = False
    nlive = 0
    nxt = 0
    k_ops = 0
    for j in range(ncol):
        while nxt < P and _row_start(pool_code[nxt], s, n, ny) <= j:
            live[nlive] = nxt
            nlive += 1
            nxt += 1
        best, best_v = -1, 0.0
        for a in range(nlive):
            r = live[a]
            if lo[r] <= j <= hi[r]:
                v = abs(V[r, j & W])
                if v > best_v:
                    best, best_v = r, v
        if best_v < PIVOT_TOL:  # rank repair: an artificial row ξ_j ∈ ξ̄_j ± BIG
            if pool_code.shape[0] <= P:
                return SINGULAR, P
            tau = s + j // n
            pool_code[P] = tau * (3 * n + ny) + 2 * n + ny + (j % n)
            pool_sign[P] = 1
            pool_prio[P] = 0
            V[P, j & W] = 1.0
            lo[P] = j
            hi[P] = j
            tv[P] = 0.0
            used[P] = False
            best = P
            P += 1
        else:  # threshold pivoting: a basis row before a spare one, then the largest
            vbest = 0.0
            best = -1
            for a in range(nlive):
                r = live[a]
                if lo[r] <= j <= hi[r]:
                    v = abs(V[r, j & W])
                    if v >= THRESHOLD * best_v and (
                        best < 0
                        or pool_prio[r] < pool_prio[best]
                        or (pool_prio[r] == pool_prio[best] and v > vbest)
                    ):
                        best, vbest = r, v
        p = best
        used[p] = True
        piv[j] = p
        vp = V[p, j & W]
        hp = hi[p]
        m = 0
        for a in range(nlive):
            r = live[a]
            if r == p:
                continue
            if lo[r] <= j <= hi[r]:
                vr = V[r, j & W]
                V[r, j & W] = 0.0
                lo[r] = j + 1
                if vr != 0.0:
                    lr = vr / vp
                    if hp > hi[r]:
                        if hp - lo[r] > W:  # the span would exceed the width W + 1
                            return SINGULAR, P
                        for col in range(hi[r] + 1, hp + 1):
                            V[r, col & W] = 0.0
                        hi[r] = hp
                    for col in range(j + 1, hp + 1):
                        V[r, col & W] -= lr * V[p, col & W]
                    tv[r] -= lr * tv[p]
                    op_r[k_ops] = r
                    op_p[k_ops] = p
                    op_l[k_ops] = lr
                    k_ops += 1
            live[m] = r
            m += 1
        nlive = m
    if has_theta:
        while nxt < P:
            live[nlive] = nxt
            nlive += 1
            nxt += 1
        best_v = 0.0
        for a in range(nlive):
            r = live[a]
            if not used[r]:
                best_v = max(best_v, abs(tv[r]))
        if best_v < PIVOT_TOL:
            return SINGULAR, P
        best, vbest = -1, 0.0
        for a in range(nlive):  # threshold pivoting as for the other columns
            r = live[a]
            v = abs(tv[r])
            if (
                not used[r]
                and v >= THRESHOLD * best_v
                and (
                    best < 0
                    or pool_prio[r] < pool_prio[best]
                    or (pool_prio[r] == pool_prio[best] and v > vbest)
                )
            ):
                best, vbest = r, v
        used[best] = True
        piv[ncol] = best
    nops[0] = k_ops
    return OPTIMAL, P


@njit(cache=True)
def _apply_etas(y, eta_q, eta_a, neta, first, P):
    """y ← E_t⁻¹ ⋯ E_{first+1}⁻¹ y, E⁻¹x: x_q ← x_q/α_q, x_r −= α_r x_q (r ≠ q)."""
    for i in range(first, neta[0]):
        q = eta_q[i]
        yq = y[q] / eta_a[i, q]
        for r in range(P):
            y[r] -= eta_a[i, r] * yq
        y[q] = yq


@njit(cache=True)
def _tsolve_eta(
    cvec, ncol, has_theta, V, hi, tv, piv, op_r, op_p, op_l, nops, ct, y, eta_q, eta_a, neta, P
):
    """y = F_t⁻ᵀ c for the basis after t row replacements (y indexed by pool row, 0 off the
    basis). F_tᵀ = F_0ᵀ E_1 ⋯ E_t (see :func:`_push_eta`), so y = E_t⁻¹ ⋯ E_1⁻¹ F_0⁻ᵀ c, and
    F_0⁻ᵀ c is Uᵀν = c, then y = Eᵀν. The factors (:func:`_factor`) and the eta file are
    passed array by array: unpacking a tuple per call costs a reference count per array."""
    W = V.shape[1] - 1  # a mask: the width is a power of two
    N = ncol + 1 if has_theta else ncol
    for j in range(N):
        ct[j] = cvec[j]
    for r in range(P):
        y[r] = 0.0
    for j in range(ncol):
        p = piv[j]
        nu = ct[j] / V[p, j & W]
        y[p] = nu
        for col in range(j + 1, hi[p] + 1):
            ct[col] -= V[p, col & W] * nu
        if has_theta:
            ct[ncol] -= tv[p] * nu
    if has_theta:
        p = piv[ncol]
        y[p] = ct[ncol] / tv[p]
    for a in range(nops[0] - 1, -1, -1):  # y_p −= l y_r in reverse order
        y[op_p[a]] -= op_l[a] * y[op_r[a]]
    _apply_etas(y, eta_q, eta_a, neta, 0, P)


@njit(cache=True)
def _fsolve_eta(
    rhs, ncol, has_theta, V, hi, tv, piv, op_r, op_p, op_l, nops, w, z, eta_q, eta_a, neta, P
):
    """z = F_t⁻¹ rhs = F_0⁻¹ E_1⁻ᵀ ⋯ E_t⁻ᵀ rhs (rhs indexed by pool row; ``w`` a work copy);
    E⁻ᵀx: x_q ← (x_q − Σ_{r≠q} α_r x_r)/α_q; then F_0⁻¹: the ops, then back substitution."""
    W = V.shape[1] - 1  # a mask: the width is a power of two
    for r in range(P):
        w[r] = rhs[r]
    for i in range(neta[0] - 1, -1, -1):
        q = eta_q[i]
        acc = 0.0
        for r in range(P):
            acc += eta_a[i, r] * w[r]
        acc -= eta_a[i, q] * w[q]  # Σ_{r≠q} α_r x_r
        w[q] = (w[q] - acc) / eta_a[i, q]
    for a in range(nops[0]):  # w_r −= l w_p in elimination order
        w[op_r[a]] -= op_l[a] * w[op_p[a]]
    zt = 0.0
    if has_theta:
        p = piv[ncol]
        zt = w[p] / tv[p]
        z[ncol] = zt
    for j in range(ncol - 1, -1, -1):  # U z = w
        p = piv[j]
        acc = w[p] - tv[p] * zt
        for col in range(j + 1, hi[p] + 1):
            acc -= V[p, col & W] * z[col]
        z[j] = acc / V[p, j & W]


@njit(cache=True)
def _push_eta(eta, q, alpha, P):
    """Record the replacement of basis slot q by a row with α = F_{t−1}⁻ᵀ F_new (pool-row
    index): F_tᵀ = F_{t−1}ᵀ E_t, E_t = I + (α − e_q) e_qᵀ (the product form of the basis
    update); False when the file is full or the pivot α_q is below PIVOT_TOL·max(1, max|α|)
    (a nearly singular update): then the basis is refactorised, with rank repair."""
    eta_q, eta_a, neta = eta
    t = neta[0]
    if t >= eta_q.shape[0]:
        return False
    amax = 1.0
    for r in range(P):
        amax = max(amax, abs(alpha[r]))
    if abs(alpha[q]) < PIVOT_TOL * amax:
        return False
    eta_q[t] = q
    eta_a[t, :P] = alpha[:P]
    neta[0] = t + 1
    return True


@njit(cache=True)
def _sort_rows(code, sign, prio, P):
    """Sort the first P pool entries by (code, sign), stably, in place: an insertion sort, as a
    pool is nearly sorted (a carried basis keeps its order and gains rows of the newest time;
    a solved one holds a few rows replaced in place), so it costs O(P + inversions)."""
    for a in range(1, P):
        c, sg, pr = code[a], sign[a], prio[a]
        key = 2 * c + (1 if sg > 0 else 0)
        b = a - 1
        while b >= 0 and 2 * code[b] + (1 if sign[b] > 0 else 0) > key:
            code[b + 1], sign[b + 1], prio[b + 1] = code[b], sign[b], prio[b]
            b -= 1
        code[b + 1], sign[b + 1], prio[b + 1] = c, sg, pr


@njit(cache=True)
def _compact(code, sign, prio, used, P, q, q_code, q_sign):
    """Keep the pivot rows of the pool (row q replaced by (q_code, q_sign)), sorted; → count."""
    m = 0
    for r in range(P):
        if used[r]:
            if r == q:
                code[m], sign[m] = q_code, q_sign
            else:
                code[m], sign[m] = code[r], sign[r]
            prio[m] = 0
            m += 1
    _sort_rows(code, sign, prio, m)
    return m


@njit(cache=True)
def _replace_row(code, sign, prio, used, P, q, q_code, q_sign, eta, alpha):
    """Basis slot q takes row (q_code, q_sign): in place with an eta (→ P), or, when the eta
    file is full, compacted for a new factorisation (→ −count)."""
    if _push_eta(eta, q, alpha, P):
        code[q], sign[q], prio[q] = q_code, q_sign, 0
        return P
    return -_compact(code, sign, prio, used, P, q, q_code, q_sign)


MAX_ETA = 64
"""Row replacements between two factorisations of a basis."""


def _eta_file(Pmax: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, α, count) of up to MAX_ETA row replacements of bases with up to Pmax pool rows."""
    return np.zeros(MAX_ETA, np.int64), np.zeros((MAX_ETA, Pmax)), np.zeros(1, np.int64)


@njit(cache=True)
def _workspace(N, nspare, n):
    """Arrays of one LP solve (pool rows ≤ 2N + nspare + 2, circular row width ≥ 8n + 2)."""
    Pmax = 2 * N + nspare + 2
    W = 1 << int(np.ceil(np.log2(8 * n + 2)))  # ≥ 8n + 2, a power of two (index by mask)
    return (
        np.zeros((Pmax, W)),  # V: row values, circular over columns
        np.zeros(Pmax, np.int64),  # lo: first column a row may be nonzero in
        np.zeros(Pmax, np.int64),  # hi: last column
        np.zeros(Pmax),  # tv: θ entry of F
        np.zeros(Pmax, np.bool_),  # used: the row is a pivot row (in the basis)
        np.zeros(N, np.int64),  # piv: pivot row of each column
        np.zeros(Pmax * W, np.int64),  # op_r
        np.zeros(Pmax * W, np.int64),  # op_p
        np.zeros(Pmax * W),  # op_l
        np.zeros(1, np.int64),  # nops
        np.zeros(2 * n),  # buf
        np.zeros(Pmax, np.int64),  # live
    )


@njit(cache=True)
def _exists(tau, slot, s, n, ny):
    """Whether row (τ, slot) belongs to the window starting at s."""
    if slot < n:
        return tau > s  # transitions into every block but the first
    if slot < n + ny:
        return tau >= 1  # no y_0
    if slot < 2 * n + ny:
        return tau == 0 and s == 0  # the prior while x_0 is in the window
    return True


@njit(cache=True)
def _primal_ratio(
    s, k, M, n, ny, data, xbar, has_theta, theta, z, q, delta, sign, P, ws, inb, skip, rhs, wv, d,
    eta, gz, gd, ex, tl, hl,
):  # fmt: skip
    """Phase 1's step: along the edge B d = δ e_q, the first row to become active.

    slack_j(t) = h_j + t_j θ(t) − σ(g_j·ξ(t) − c_j) falls at the rate σ g_j·d_ξ − t_j d_θ;
    Harris's two passes (bounds relaxed by FEAS_TOL, then the largest rate). Rows in the
    basis, skipped rows and artificial rows do not block. Returns (code, side) or (−1, 0).
    """
    At, bt, yt, Ct, _kap, pmid, _phw = data
    V, hi, tv, piv, op_r, op_p, op_l, nops = ws[0], ws[2], ws[3], ws[5], ws[6], ws[7], ws[8], ws[9]
    eta_q, eta_a, neta = eta
    R = 3 * n + ny
    ncol = n * (k - s + 1)
    nloc = (k - s + 1) * R
    rhs[:P] = 0.0
    rhs[q] = delta * sign[q]  # F d = δ σ_q e_q
    _fsolve_eta(
        rhs, ncol, has_theta, V, hi, tv, piv, op_r, op_p, op_l, nops, wv, d, eta_q, eta_a, neta, P
    )
    dth = d[ncol] if has_theta else 0.0
    rtol = RATIO_TOL * np.max(np.abs(d[: ncol + 1 if has_theta else ncol]))
    _residuals(s, k, M, n, ny, At, bt, yt, Ct, pmid, xbar, z, gz, d, gd, True)
    best_t, best_rate, j_code, j_sign = np.inf, 0.0, -1, 0
    for pass_ in range(2):
        for lc_ in range(nloc):
            if skip[lc_] or ex[lc_] != 1:  # artificial rows (ex = 2) do not block
                continue
            t, h = tl[lc_], hl[lc_]
            g = gz[lc_]
            for sg in (-1, 1):
                if inb[lc_, 1 if sg > 0 else 0]:
                    continue
                rate = sg * gd[lc_] - t * dth
                if rate <= rtol:
                    continue
                slack = max(h + t * theta - sg * g, 0.0)
                if pass_ == 0:  # Harris: the step with the bounds relaxed by FEAS_TOL
                    best_t = min(best_t, (slack + FEAS_TOL) / rate)
                elif slack / rate <= best_t and rate > best_rate:
                    best_rate, j_code, j_sign = rate, s * R + lc_, sg
    return j_code, j_sign


@njit(cache=True)
def solve_window_lp(
    s, k, M, n, ny, data, xbar, has_theta, theta_1, theta_2, obj_col, obj_sign,
    bcode, bsign, nb, spare, nspare, z, max_iter, phase_1, ws, eta,
):  # fmt: skip
    """One window LP from the basis ``bcode, bsign`` (``nb[0]`` rows); returns (status, its).

    ``has_theta``: min θ over z = (ξ, θ); else max obj_sign·ξ[obj_col] with θ = θ_b.

    ``phase_1`` = 0 (a cold basis): the sides are set for dual feasibility (bound flipping,
    Stiefel's signs) and the dual simplex runs. ``phase_1`` ≥ 1 (a basis carried over from
    the previous step, whose vertex is ``xbar`` (ξ̄, and θ when ``has_theta``) with the box
    bound θ_b = ``theta_1``): *phase 1*, a primal simplex that starts at that vertex
    (the artificial rows the factorisation adds are centred there) and ignores the rows it
    violates. It first releases each artificial row along its edge (the direction that does
    not lower cᵀz) up to the first blocking row; with ``phase_1`` = 2 it then leaves each row
    of negative multiplier until μ ≥ 0. *Phase 2* is the dual simplex with θ_b = ``theta_2``
    and all rows (box LP: after bound flipping for the new objective). ``spare``: rows the
    factorisation may take besides the basis (at lower priority), each on the side its
    residual has at ``xbar``. On return the basis arrays
    hold the final basis and z its vertex.

    ``ws`` (:func:`_workspace`, sized for the full window) and ``eta`` (:func:`_eta_file`)
    are the caller's, reused across calls. The basis is factorised once (again only after a
    change of Stiefel's sides or when the eta file is full); each pivot replaces one row in
    place and appends one eta (:func:`_push_eta`).
    """
    At, bt, yt, Ct, kap, pmid, _phw = data
    V, hi, tv, piv, op_r, op_p, op_l, nops = ws[0], ws[2], ws[3], ws[5], ws[6], ws[7], ws[8], ws[9]
    eta_q, eta_a, neta = eta
    ncol = n * (k - s + 1)
    N = ncol + 1 if has_theta else ncol
    R = 3 * n + ny
    Pmax = ws[0].shape[0]
    used, buf = ws[4], ws[10]
    code = np.zeros(Pmax, np.int64)
    sign = np.zeros(Pmax, np.int64)
    prio = np.zeros(Pmax, np.int64)
    P = nb[0]
    code[:P] = bcode[:P]
    sign[:P] = bsign[:P]
    for a in range(nspare):  # the side of its residual at the carried vertex ξ̄ (−10 % pivots)
        sc = spare[a]
        tau_a = sc // R
        m = sc - tau_a * R - n
        ba = tau_a % (M + 1)
        res = -yt[ba, m]
        for j in range(n):
            res += Ct[m, j] * xbar[ba, j]
        code[P], sign[P], prio[P] = sc, 1 if res > 0 else -1, 1
        P += 1
    _sort_rows(code, sign, prio, P)
    cvec = np.zeros(N)
    if has_theta:
        cvec[ncol] = -1.0  # max −θ
    else:
        cvec[obj_col] = obj_sign
    rhs, wv, y, alpha = np.zeros(Pmax), np.zeros(Pmax), np.zeros(Pmax), np.zeros(Pmax)
    alpha_f = np.zeros(Pmax)
    ct, ap, d = np.zeros(N), np.zeros(N), np.zeros(N)
    cen, hw, tt = np.zeros(Pmax), np.zeros(Pmax), np.zeros(Pmax)
    nloc = (k - s + 1) * R
    inb = np.zeros((nloc, 2), np.bool_)  # (local code, side) in the basis
    skip = np.zeros(nloc, np.bool_)  # phase 1: rows violated at its start
    gz, gd = np.zeros(nloc), np.zeros(nloc)  # residuals g·z − c and rates g·d of every row
    ex = np.zeros(nloc, np.int64)
    tl, cl, hl = np.zeros(nloc), np.zeros(nloc), np.zeros(nloc)
    _row_constants(s, k, M, n, ny, data, xbar, ex, tl, cl, hl)
    phase = 1 if phase_1 > 0 else 2
    theta_b = theta_1 if phase == 1 else theta_2
    first = True  # phase 1 has not yet marked the rows it skips
    signfix = True  # phase 2 has not yet set the sides
    it = 0
    need_factor = True
    lam = np.zeros(Pmax)  # λ = F⁻ᵀc of the current basis (pool-row index)
    lam_etas = -1  # etas applied to lam; −1: not computed for this factorisation
    while True:
        if need_factor:
            lam_etas = -1
            status, P = _factor(code, sign, prio, P, ncol, has_theta, s, n, ny, M, data, xbar, ws)
            if status != OPTIMAL:
                return status, it
            eta[2][0] = 0
            need_factor = False
        for r in range(P):
            if used[r]:
                lc = code[r] - s * R
                h = hl[lc]
                if phase == 1 and code[r] - (code[r] // R) * R >= 2 * n + ny:
                    h = 0.0  # phase 1: an artificial row pins ξ_j at ξ̄_j
                cen[r], hw[r], tt[r] = cl[lc], h, tl[lc]
        if lam_etas < 0:  # λ = F⁻ᵀc, μ = σλ
            _tsolve_eta(
                cvec,
                ncol,
                has_theta,
                V,
                hi,
                tv,
                piv,
                op_r,
                op_p,
                op_l,
                nops,
                ct,
                lam,
                eta_q,
                eta_a,
                neta,
                P,
            )
        else:  # the etas since: λ ← E⁻¹λ (the same operations as a solve from scratch)
            _apply_etas(lam, eta_q, eta_a, neta, lam_etas, P)
        lam_etas = eta[2][0]
        y[:P] = lam[:P]
        if signfix and phase == 2:
            signfix = False
            if has_theta and phase_1 == 0:  # sides σ = ε sign λ (Stiefel), ε: the larger θ
                lc = 0.0
                for r in range(P):
                    lc += y[r] * cen[r]
                eps = -1 if lc > 0 else 1
                flip = False
                for r in range(P):
                    if used[r] and y[r] != 0.0:
                        sg = eps if y[r] > 0 else -eps
                        flip = flip or sg != sign[r]
                        sign[r] = sg
                if flip:  # the θ column of F holds −σt: factorise again
                    P = _compact(code, sign, prio, used, P, -1, 0, 0)
                    need_factor = True
                    continue
            elif not has_theta:  # bound flipping: σ = sign λ makes μ = σλ ≥ 0
                for r in range(P):
                    if y[r] * sign[r] < 0:
                        sign[r] = -sign[r]
        # the vertex: F z = σ(h + tθ_b) + c  (min θ: σh + c, θ a column)
        for r in range(P):
            extra = 0.0 if has_theta else tt[r] * theta_b
            rhs[r] = sign[r] * (hw[r] + extra) + cen[r]
        _fsolve_eta(
            rhs,
            ncol,
            has_theta,
            V,
            hi,
            tv,
            piv,
            op_r,
            op_p,
            op_l,
            nops,
            wv,
            z,
            eta_q,
            eta_a,
            neta,
            P,
        )
        theta = z[ncol] if has_theta else theta_b
        inb[:, :] = False
        for r in range(P):
            if used[r]:
                inb[code[r] - s * R, 1 if sign[r] > 0 else 0] = True
        if phase == 1:
            if first:  # the rows violated at the start of phase 1 wait for phase 2
                first = False
                _residuals(s, k, M, n, ny, At, bt, yt, Ct, pmid, xbar, z, gz, d, gd, False)
                for lc_ in range(nloc):
                    skip[lc_] = False
                    if ex[lc_] == 1:
                        skip[lc_] = abs(gz[lc_]) - tl[lc_] * theta - hl[lc_] > FEAS_TOL
            # the row to leave: an artificial one, else (phase_1 = 2) the most negative μ
            q, delta = -1, 0.0
            for r in range(P):
                if used[r] and code[r] - (code[r] // R) * R >= 2 * n + ny:
                    q = r
                    delta = 1.0 if sign[r] * y[r] >= 0.0 else -1.0
                    break
            if q < 0 and phase_1 == 2:
                mumin = -DUAL_TOL
                for r in range(P):
                    if used[r] and sign[r] * y[r] < mumin:
                        q, mumin = r, sign[r] * y[r]
                delta = -1.0
            if q < 0:
                phase = 2
                theta_b = theta_2
                continue
            if it >= max_iter:
                return ITERATIONS, it
            it += 1
            artificial = code[q] - (code[q] // R) * R >= 2 * n + ny
            j_code, j_sign = -1, 0
            for _attempt in range(2 if artificial else 1):  # an artificial edge: either way
                j_code, j_sign = _primal_ratio(
                    s,
                    k,
                    M,
                    n,
                    ny,
                    data,
                    xbar,
                    has_theta,
                    theta,
                    z,
                    q,
                    delta,
                    sign,
                    P,
                    ws,
                    inb,
                    skip,
                    rhs,
                    wv,
                    d,
                    eta,
                    gz,
                    gd,
                    ex,
                    tl,
                    hl,
                )
                if j_code >= 0:
                    break
                delta = -delta
            if j_code < 0:
                return INFEASIBLE, it
            enter_code, enter_sign = j_code, j_sign
        else:  # phase 2: the most violated inequality enters
            best_v, best_code, best_sign = FEAS_TOL, -1, 0
            _residuals(s, k, M, n, ny, At, bt, yt, Ct, pmid, xbar, z, gz, d, gd, False)
            for lc_ in range(nloc):
                if ex[lc_] == 0:
                    continue
                code_j = s * R + lc_
                t, h = tl[lc_], hl[lc_]
                g = gz[lc_]
                viol = abs(g) - t * theta - h
                sg = 1 if g > 0 else -1
                if viol > best_v and not inb[lc_, 1 if sg > 0 else 0]:
                    best_v, best_code, best_sign = viol, code_j, sg
            if best_code < 0:  # optimal
                P = _compact(code, sign, prio, used, P, -1, 0, 0)
                for r in range(P):  # an artificial bound may not be active at the optimum
                    if code[r] - (code[r] // R) * R >= 2 * n + ny:
                        return ARTIFICIAL, it
                nb[0] = P
                bcode[:P] = code[:P]
                bsign[:P] = sign[:P]
                return OPTIMAL, it
            if it >= max_iter:
                return ITERATIONS, it
            it += 1
            enter_code, enter_sign = best_code, best_sign
        # α = B⁻ᵀa_p = σ_p σ_B F⁻ᵀF_p: the entering row (g_p, −σ_p t_p) in terms of the basis rows
        lo_p, length, t = _row(enter_code, s, n, ny, M, At, Ct, kap, buf)
        ap[:] = 0.0
        for a in range(length):
            ap[lo_p + a] = buf[a]
        if has_theta:
            ap[ncol] = -enter_sign * t
        _tsolve_eta(
            ap, ncol, has_theta, V, hi, tv, piv, op_r, op_p, op_l, nops, ct, alpha_f, eta_q, eta_a,
            neta, P,
        )  # fmt: skip
        if phase == 2:  # the dual ratio test picks the row q to leave (phase 1 has its q)
            alpha[:P] = alpha_f[:P]
            amax, mumax = 0.0, 0.0
            for r in range(P):
                alpha[r] *= sign[r] * enter_sign
                y[r] *= sign[r]  # μ = σλ
                amax = max(amax, alpha[r])
                mumax = max(mumax, y[r])
            if amax <= 0.0:
                return INFEASIBLE, it
            atol = RATIO_TOL * max(1.0, amax)
            dtol = DUAL_TOL * max(1.0, mumax)
            tmax = np.inf
            for r in range(P):  # Harris, pass 1: the step with μ relaxed by dtol
                if alpha[r] > atol:
                    tmax = min(tmax, (max(y[r], 0.0) + dtol) / alpha[r])
            q, qa = -1, 0.0
            for r in range(P):  # pass 2: the largest pivot within that step
                if alpha[r] > atol and max(y[r], 0.0) / alpha[r] <= tmax and alpha[r] > qa:
                    q, qa = r, alpha[r]
        P = _replace_row(code, sign, prio, used, P, q, enter_code, enter_sign, eta, alpha_f)
        need_factor = P < 0
        P = abs(P)


@njit(cache=True)
def _cold_basis(codes, sides, counts, lp, s, k, n, ny):
    """The prior (s = 0) or artificial rows of x_s and every transition of the window."""
    R = 3 * n + ny
    first = (n + ny if s == 0 else 2 * n + ny) + s * R
    m = 0
    for i in range(n):
        codes[lp, m], sides[lp, m] = first + i, 1
        m += 1
    for tau in range(s + 1, k + 1):
        for i in range(n):
            codes[lp, m], sides[lp, m] = tau * R + i, 1
            m += 1
    counts[lp, 0] = m


@njit(cache=True)
def _carry(codes, sides, counts, centres, At, bt, lp, s, k, theta, n, ny, M):
    """Drop the rows of the time that left (τ < s, and the transitions into s), add the
    n transitions into k, each on the side of the transition into k − 1 of the same state if
    that one is in the basis (the disturbance of a state tends to keep its sign at a bound;
    box LPs: ≈ 15 % fewer pivots), else +1; the centre of block k is that vertex's ξ_k."""
    R = 3 * n + ny
    kept = 0
    for a in range(counts[lp, 0]):
        tau, slot = codes[lp, a] // R, codes[lp, a] % R
        if tau > s or (tau == s and slot >= n):
            codes[lp, kept], sides[lp, kept] = codes[lp, a], sides[lp, a]
            kept += 1
    side = np.ones(n, np.int64)
    for a in range(kept):  # the side of the newest transition into k − 1, if active
        tau, slot = codes[lp, a] // R, codes[lp, a] % R
        if tau == k - 1 and slot < n:
            side[slot] = sides[lp, a]
    for i in range(n):
        codes[lp, kept + i], sides[lp, kept + i] = k * R + i, side[i]
    counts[lp, 0] = kept + n
    b, bp = k % (M + 1), (k - 1) % (M + 1)
    for i in range(n):  # ξ_k = Ãξ_{k−1} + b̃ ± θ
        acc = 0.0
        for j in range(n):
            acc += At[b, i, j] * centres[lp, bp, j]
        centres[lp, b, i] = acc + bt[b, i] + side[i] * theta


@njit(cache=True)
def _deviation(s, k, M, n, ny, data, xbar):
    """The window's data in the deviation δ = ξ − ξ̄ from the vertex ξ̄ = ``xbar`` (ring):
    → (data with the centres c_j − g_j·ξ̄, the centres ξ̄ − ξ̄ = 0, ξ̄ in local columns).

    Why: a state in ρ̄ units is large (0.1 m / 10⁻⁶ = 10⁵) while a strip of noise-free data is
    narrow (θ_b ≥ THETA_FLOOR = 10⁻⁶): rounding of order 10⁻¹⁶·|ξ|·cond(B) in the vertex and
    the residuals then exceeds the strip and the tolerances, and the simplex sees a row violated
    on both sides (a false proof of infeasibility). In δ the vertex and the residuals are of the
    size of the step's change, and c_j − g_j·ξ̄ is formed once, to the data's own rounding."""
    At, bt, yt, Ct, kap, pmid, phw = data
    R = 3 * n + ny
    zbar = np.empty(n * (k - s + 1))
    for tau in range(s, k + 1):
        for i in range(n):
            zbar[n * (tau - s) + i] = xbar[tau % (M + 1), i]
    gz = np.zeros((k - s + 1) * R)  # g_j·ξ̄ − c_j; with_d off: d, gd are not read
    _residuals(s, k, M, n, ny, At, bt, yt, Ct, pmid, xbar, zbar, gz, zbar, gz, False)
    bt_d, yt_d, pmid_d = np.zeros_like(bt), np.zeros_like(yt), pmid.copy()
    for tau in range(s, k + 1):
        b, lc0 = tau % (M + 1), (tau - s) * R
        for i in range(n):
            bt_d[b, i] = -gz[lc0 + i]
        for m in range(ny):
            yt_d[b, m] = -gz[lc0 + n + m]
    if s == 0:
        for i in range(n):
            pmid_d[i] = -gz[n + ny + i]
    return (At, bt_d, yt_d, Ct, kap, pmid_d, phw), np.zeros_like(xbar), zbar


@njit(cache=True)
def _lp(lp, s, k, M, n, ny, data, codes, sides, counts, centres, z, ws, eta, t1, t2, phase_1):
    """Solve LP ``lp`` of the window s … k into ``z``, in the deviation from its centre (the
    vertex carried from the previous step, :func:`_deviation`); its vertex becomes its centre."""
    R = 3 * n + ny
    ncol = n * (k - s + 1)
    nspare = ny if lp == 0 else 0
    spare = np.empty(nspare, np.int64)
    for a in range(nspare):
        spare[a] = k * R + n + a
    obj_col = ncol - n + (lp - 1) // 2
    obj_sign = 1.0 if lp % 2 == 1 else -1.0
    data_d, xbar_d, zbar = _deviation(s, k, M, n, ny, data, centres[lp])
    status, _ = solve_window_lp(
        s, k, M, n, ny, data_d, xbar_d, lp == 0, t1, t2, obj_col, obj_sign, codes[lp],
        sides[lp], counts[lp], spare, nspare, z, MAX_ITER_PER_COLUMN * ncol, phase_1, ws, eta,
    )  # fmt: skip
    z[:ncol] += zbar
    if status == OPTIMAL:
        for tau in range(s, k + 1):
            b = tau % (M + 1)
            for i in range(n):
                centres[lp, b, i] = z[n * (tau - s) + i]
    return status


@njit(cache=True)
def _solve_step(
    k, M, n, ny, data, codes, sides, counts, centres, z, ws, eta, cold, theta_prev,
    theta_b_prev, inflation, floor, ends,
):  # fmt: skip
    """All LPs of the window ending at k in one call: the min-θ LP, then the 2n box LPs (each
    from its basis of the previous step, or the cold basis; a failed warm start is retried
    cold). Fills ``ends`` (scaled units: max in row 0, min in row 1); → (status, θ*, θ_b)."""
    s = max(0, k - M)
    At, bt = data[0], data[1]
    for lp in range(2 * n + 1):
        if cold:
            _cold_basis(codes, sides, counts, lp, s, k, n, ny)
        else:
            th = theta_prev if lp == 0 else theta_b_prev
            _carry(codes, sides, counts, centres, At, bt, lp, s, k, th, n, ny, M)
    theta, theta_b = 0.0, 0.0
    for lp in range(2 * n + 1):
        warm_phase = 2 if lp == 0 else 1  # phase 1 of a carried basis (see solve_window_lp)
        t1, t2 = (0.0, 0.0) if lp == 0 else (theta_b_prev, theta_b)
        status = OPTIMAL
        for attempt in range(2):  # a failed warm start is retried from the cold basis
            if attempt == 1:
                if cold or status == OPTIMAL:
                    break
                _cold_basis(codes, sides, counts, lp, s, k, n, ny)
            phase_1 = 0 if cold or attempt == 1 else warm_phase
            status = _lp(
                lp, s, k, M, n, ny, data, codes, sides, counts, centres, z, ws, eta, t1, t2,
                phase_1,
            )  # fmt: skip
        if status != OPTIMAL:
            return status, 0.0, 0.0
        if lp == 0:
            theta = max(z[n * (k - s + 1)], 0.0)
            theta_b = (1.0 + inflation) * theta + floor
        else:
            ends[(lp - 1) % 2, (lp - 1) // 2] = z[n * (k - s) + (lp - 1) // 2]
    return OPTIMAL, theta, theta_b


class DualWindow:
    """The books of the dual-simplex WIN: the window's data in a ring, one basis per LP.

    Ring layout: time τ lives in block τ mod (M+1) of ``At`` (Ã_{τ−1}, (M+1, n, n)), ``bt``
    (B_{τ−1}u_{τ−1}/ρ̄, (M+1, n)) and ``yt`` (κ y_τ/r̄, (M+1, ny)). LP 0 is the min-θ LP, LP
    1 + 2i + side the max (side 0) or min (side 1) of ξ_{k,i}; each keeps its basis (codes and
    sides) and its last vertex ξ in ``centres[lp]`` (ring, (M+1, n)), where the next step's
    phase 1 starts.
    """

    def __init__(self, settings: EstimatorSettings, M: int):
        s = settings
        self.M, self.n, self.ny = M, s.n, s.ny
        n, ny = s.n, s.ny
        self.rho, self.r = s.rho, s.r
        Ct = s.C * s.rho[None, :] / s.r[:, None]  # C̃ = diag(1/r̄) C diag(ρ̄)
        peak = np.abs(Ct).max(axis=1)
        self.kap = 1.0 / np.where(peak > 0, peak, 1.0)  # κ: unit rows κ C̃
        self.Ct = Ct * self.kap[:, None]
        pmid = 0.5 * (s.prior_lo + s.prior_hi) / s.rho
        phw = 0.5 * (s.prior_hi - s.prior_lo) / s.rho
        self.At = np.zeros((M + 1, n, n))
        self.bt = np.zeros((M + 1, n))
        self.yt = np.zeros((M + 1, ny))
        self.data = (self.At, self.bt, self.yt, self.Ct, self.kap, pmid, phw)
        n_lp = 2 * n + 1
        size = n * (M + 1) + 1 + n + ny
        self.codes = np.zeros((n_lp, size), np.int64)
        self.sides = np.ones((n_lp, size), np.int64)
        self.counts = np.zeros((n_lp, 1), np.int64)
        self.centres = np.zeros((n_lp, M + 1, n))
        self.z = np.zeros(n * (M + 1) + 1)
        self.ws = _workspace(self.z.size, ny, n)
        self.eta = _eta_file(self.ws[0].shape[0])
        self.reset()

    def reset(self) -> None:
        """Every LP's basis: the prior rows of x_0; no data, no vertices; the previous θ,
        θ_b = 0 (nothing of an earlier run stays: the same data give the same estimates)."""
        self.counts[:] = 0
        self.centres[:] = 0.0
        self.theta = 0.0
        self.theta_b = 0.0
        self.cold = True

    def push(self, k: int, A: np.ndarray, Bu: np.ndarray, y: np.ndarray) -> None:
        """Store the data of time k: Ã_{k−1}, B_{k−1}u_{k−1}/ρ̄ and κ y_k/r̄."""
        b = k % (self.M + 1)
        rho = self.rho
        self.At[b] = A * rho[None, :] / rho[:, None]
        self.bt[b] = Bu / rho
        self.yt[b] = self.kap * y / self.r

    def solve(self, k: int, inflation: float, floor: float, warm: bool) -> tuple | None:
        """θ* and the window-end box (x_lo, x_hi) of the window ending at k, or None if an LP
        failed (after a retry from the cold basis). ``warm=False``: always the cold basis."""
        cold = self.cold or not warm
        ends = np.empty((2, self.n))
        status, theta, theta_b = _solve_step(
            k, self.M, self.n, self.ny, self.data, self.codes, self.sides, self.counts,
            self.centres, self.z, self.ws, self.eta, cold, self.theta, self.theta_b,
            inflation, floor, ends,
        )  # fmt: skip
        if status != OPTIMAL:
            self.cold = True
            return None
        self.theta, self.theta_b, self.cold = theta, theta_b, False
        ends *= self.rho
        return theta, ends[1], ends[0]
