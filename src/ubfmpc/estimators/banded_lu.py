"""A banded LU of a simplex basis with a dense last column, and its eta file (numba).

The basis matrix F (N × N, N = ncol or ncol + 1) holds one *pool row* per active inequality: a
band part, nonzero only in the columns ``lo[r] … hi[r]`` (a span of at most W = ``V.shape[1]``
columns; W a power of two, so column c is stored at ``V[r, c & (W − 1)]``), and, with
``has_theta``, a dense last column ``tv[r]`` (the θ column, column ``ncol``). The rows are
loaded by the caller (:class:`BandedLU`'s ``V``, ``lo``, ``hi``, ``tv``, ``start``), in the
order of their first column ``start`` (nondecreasing), with more rows than N allowed: the pool.

:func:`factor` eliminates column by column (the θ column last) with threshold partial pivoting,
F = L U in the form ``P_r L⁻¹ F = U``: the pivot of column j is row ``piv[j]``, the eliminations
``row_r −= l · row_p`` are kept as ops ``(op_r, op_p, op_l)``, and U is what is left in ``V`` and
``tv`` of the pivot rows. A column without a pivot gets a unit row (rank repair, appended to the
pool); pool rows never chosen are dependent (``used[r]`` False). With band width w a
factorisation costs O(N w²), a solve (:func:`tsolve`, :func:`fsolve`) O(N w).

A pivot of the simplex replaces one basis row in place and appends an *eta* (:func:`push_eta`,
the product form of the update): after t replacements Fₜᵀ = F₀ᵀ E₁ ⋯ Eₜ with
Eᵢ = I + (αᵢ − e_q) e_qᵀ, so a solve costs O(N w + t P) until :data:`MAX_ETA` replacements, when
the caller factorises again. All vectors of a solve are indexed by pool row (0 off the basis).

The solves are inlined into their callers (``inline="always"``): a compiled call increments
and decrements the reference count of every array of :class:`BandedLU` and :class:`EtaFile`,
and the simplex solves twice per pivot (≈ 1 % of a WIN step).

numba's on-disk cache keys each kernel on its own source file only: the kernels of ``win_lp``
that inline or call these keep their cached code when only this file changes, so after editing
it clear ``estimators/__pycache__/win_lp.*.nb[ic]`` too.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

PIVOT_TOL = 1e-11
"""Smallest pivot the factorisation accepts; below it the column gets an artificial row."""
THRESHOLD = 0.1
"""Threshold pivoting: a pooled row is preferred if its pivot is ≥ THRESHOLD × the largest."""
MAX_ETA = 64
"""Row replacements between two factorisations of a basis."""


class BandedLU(NamedTuple):
    """The pool rows and the factors of one basis (Pmax pool rows, N columns, band width W).

    ``V`` (Pmax, W): the band values, circular over columns; ``lo``, ``hi`` (Pmax,): the first
    and last column a row may be nonzero in; ``tv`` (Pmax,): its θ entry; ``start`` (Pmax,): the
    column from which the row takes part in the elimination (its first block column; loaded by
    the caller); ``used`` (Pmax,): the row is a pivot row; ``piv`` (N,): the pivot row of each
    column; ``op_r``, ``op_p``, ``op_l`` (Pmax·W,) and ``nops`` (1,): the eliminations
    row_r −= l·row_p in order; ``live`` (Pmax,): work list of the rows covering a column.
    """

    V: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    tv: np.ndarray
    start: np.ndarray
    used: np.ndarray
    piv: np.ndarray
    op_r: np.ndarray
    op_p: np.ndarray
    op_l: np.ndarray
    nops: np.ndarray
    live: np.ndarray


class EtaFile(NamedTuple):
    """Up to MAX_ETA row replacements since the last factorisation: replacement i put a row
    with α = ``alpha[i]`` (Pmax,) into pool slot ``q[i]``; ``filled[0]`` of them are in use."""

    q: np.ndarray
    alpha: np.ndarray
    filled: np.ndarray


def new_lu(Pmax: int, N: int, width: int) -> BandedLU:
    """Zeroed factors for up to Pmax pool rows, N columns and rows spanning ≤ ``width``
    columns (W = the next power of two ≥ width)."""
    W = 1 << int(np.ceil(np.log2(width)))
    i64 = np.int64
    return BandedLU(
        V=np.zeros((Pmax, W)),
        lo=np.zeros(Pmax, i64),
        hi=np.zeros(Pmax, i64),
        tv=np.zeros(Pmax),
        start=np.zeros(Pmax, i64),
        used=np.zeros(Pmax, np.bool_),
        piv=np.zeros(N, i64),
        op_r=np.zeros(Pmax * W, i64),
        op_p=np.zeros(Pmax * W, i64),
        op_l=np.zeros(Pmax * W),
        nops=np.zeros(1, i64),
        live=np.zeros(Pmax, i64),
    )


def new_eta_file(Pmax: int) -> EtaFile:
    """An empty eta file for bases of up to Pmax pool rows."""
    return EtaFile(np.zeros(MAX_ETA, np.int64), np.zeros((MAX_ETA, Pmax)), np.zeros(1, np.int64))


@njit(cache=True)
def factor(lu, prio, P, ncol, has_theta):
    """Factorise the P loaded pool rows into a basis of ncol (+ θ) columns; → (ok, P).

    Column j's pivot is taken among the live rows covering j (``start ≤ j``, ``lo ≤ j ≤ hi``):
    the largest |V| first, then, among those ≥ THRESHOLD × the largest, a basis row
    (``prio`` 0) before a spare one (1), the largest within a priority. A column with no pivot
    ≥ PIVOT_TOL gets a unit row e_j at pool index P (``prio[P] = 0``; P grows by one: the
    caller names it). ok is False when the pool is full, a row's span would exceed W, or the θ
    column has no pivot.
    """
    V, lo, hi, tv, used, piv, live = lu.V, lu.lo, lu.hi, lu.tv, lu.used, lu.piv, lu.live
    op_r, op_p, op_l, start = lu.op_r, lu.op_p, lu.op_l, lu.start
    W = V.shape[1] - 1  # a mask: the width is a power of two
    for r in range(P):
        used[r] = False
    nlive = 0
    nxt = 0
    k_ops = 0
    for j in range(ncol):
        while nxt < P and start[nxt] <= j:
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
        if best_v < PIVOT_TOL:  # rank repair: a unit row e_j
            if V.shape[0] <= P:
                return False, P
            prio[P] = 0
            V[P, j & W] = 1.0
            lo[P] = j
            hi[P] = j
            tv[P] = 0.0
            start[P] = j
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
                        best < 0 or prio[r] < prio[best] or (prio[r] == prio[best] and v > vbest)
                    ):
                        best, vbest = r, v
        p = best
        used[p] = True
        piv[j] = p
        vp = V[p, j & W]
        hp = hi[p]
        m = 0
        for a in range(nlive):  # row_r −= l·row_p, l = V[r, j] / V[p, j]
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
                            return False, P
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
            return False, P
        best, vbest = -1, 0.0
        for a in range(nlive):  # threshold pivoting as for the other columns
            r = live[a]
            v = abs(tv[r])
            if (
                not used[r]
                and v >= THRESHOLD * best_v
                and (best < 0 or prio[r] < prio[best] or (prio[r] == prio[best] and v > vbest))
            ):
                best, vbest = r, v
        used[best] = True
        piv[ncol] = best
    lu.nops[0] = k_ops
    return True, P


@njit(cache=True)
def apply_etas(eta, y, first, P):
    """y ← Eₜ⁻¹ ⋯ E_{first+1}⁻¹ y (y (Pmax,), by pool row), where E⁻¹x: x_q ← x_q/α_q,
    x_r −= α_r x_q (r ≠ q)."""
    eta_q, eta_a = eta.q, eta.alpha
    for i in range(first, eta.filled[0]):
        q = eta_q[i]
        yq = y[q] / eta_a[i, q]
        for r in range(P):
            y[r] -= eta_a[i, r] * yq
        y[q] = yq


@njit(cache=True, inline="always")
def tsolve(lu, eta, ncol, has_theta, P, c, work, y):
    """y = Fₜ⁻ᵀ c for the basis after t row replacements: c (N,) by column, y (Pmax,) by pool
    row (0 off the basis), ``work`` (N,) scratch.

    Fₜᵀ = F₀ᵀ E₁ ⋯ Eₜ, so y = Eₜ⁻¹ ⋯ E₁⁻¹ F₀⁻ᵀ c; F₀⁻ᵀ c: Uᵀν = c by forward substitution, then
    the eliminations transposed, in reverse order (y_p −= l y_r).
    """
    V, hi, tv, piv, op_r, op_p, op_l = lu.V, lu.hi, lu.tv, lu.piv, lu.op_r, lu.op_p, lu.op_l
    W = V.shape[1] - 1  # a mask: the width is a power of two
    N = ncol + 1 if has_theta else ncol
    for j in range(N):
        work[j] = c[j]
    for r in range(P):
        y[r] = 0.0
    for j in range(ncol):
        p = piv[j]
        nu = work[j] / V[p, j & W]
        y[p] = nu
        for col in range(j + 1, hi[p] + 1):
            work[col] -= V[p, col & W] * nu
        if has_theta:
            work[ncol] -= tv[p] * nu
    if has_theta:
        p = piv[ncol]
        y[p] = work[ncol] / tv[p]
    for a in range(lu.nops[0] - 1, -1, -1):  # y_p −= l y_r in reverse order
        y[op_p[a]] -= op_l[a] * y[op_r[a]]
    apply_etas(eta, y, 0, P)


@njit(cache=True, inline="always")
def fsolve(lu, eta, ncol, has_theta, P, rhs, work, z):
    """z = Fₜ⁻¹ rhs = F₀⁻¹ E₁⁻ᵀ ⋯ Eₜ⁻ᵀ rhs: rhs (Pmax,) by pool row, z (N,) by column,
    ``work`` (Pmax,) scratch. E⁻ᵀx: x_q ← (x_q − Σ_{r≠q} α_r x_r)/α_q; then F₀⁻¹: the
    eliminations in order (w_r −= l w_p), then back substitution U z = w."""
    V, hi, tv, piv, op_r, op_p, op_l = lu.V, lu.hi, lu.tv, lu.piv, lu.op_r, lu.op_p, lu.op_l
    eta_q, eta_a = eta.q, eta.alpha
    W = V.shape[1] - 1  # a mask: the width is a power of two
    w = work
    for r in range(P):
        w[r] = rhs[r]
    for i in range(eta.filled[0] - 1, -1, -1):
        q = eta_q[i]
        acc = 0.0
        for r in range(P):
            acc += eta_a[i, r] * w[r]
        acc -= eta_a[i, q] * w[q]  # Σ_{r≠q} α_r x_r
        w[q] = (w[q] - acc) / eta_a[i, q]
    for a in range(lu.nops[0]):  # w_r −= l w_p in elimination order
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
def push_eta(eta, q, alpha, P):
    """Record the replacement of basis slot q by a row with α = F_{t−1}⁻ᵀ F_new (alpha (Pmax,),
    by pool row): Fₜᵀ = F_{t−1}ᵀ Eₜ, Eₜ = I + (α − e_q) e_qᵀ. → False when the file is full or
    the pivot α_q is below PIVOT_TOL·max(1, max|α|) (a nearly singular update): then the
    caller factorises the basis again, with rank repair."""
    t = eta.filled[0]
    if t >= eta.q.shape[0]:
        return False
    amax = 1.0
    for r in range(P):
        amax = max(amax, abs(alpha[r]))
    if abs(alpha[q]) < PIVOT_TOL * amax:
        return False
    eta.q[t] = q
    eta.alpha[t, :P] = alpha[:P]
    eta.filled[0] = t + 1
    return True
