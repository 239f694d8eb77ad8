"""The uniform Bayesian filter (UBF): paper Sec. III-A, docs/estimators.md §2.

The posterior is kept as a uniform pdf on a box [x_lo, x_hi] (paper eq. 11), held internally in
centre–radius form c = (x_lo + x_hi)/2, d = (x_hi − x_lo)/2.

* ``update="paper"``: the two-stage scheme. Time update by interval arithmetic (eq. 9–10)::

      c⁺ = A c + B u,    d⁺ = |A| d + ρ                                  (docs/estimators.md §2.4)

  then the data update: the tight axis-aligned bounding box of
  P = [c⁺ − d⁺, c⁺ + d⁺] ∩ {x : y − r ≤ C x ≤ y + r}, the KL-optimal orthotope (§2.3, §2.5).
  Closed form when every row of C has a single non-zero entry (unit rows, scaled or repeated),
  otherwise 2n small LPs.
* ``update="joint"``: the bounding box of the exact one-step posterior (§2.7)::

      {A x + B u + ν : x ∈ [c − d, c + d], ν ∈ [−ρ, ρ], y − r ≤ C(A x + B u + ν) ≤ y + r}

  2n LPs in 2n variables; it is never looser than ``paper`` and also tightens the unmeasured
  coordinates (velocities).

The point estimate is the box centre (eq. 12). An empty intersection (data inconsistent with the
model and bounds, §2.6) is handled by the ``on_empty`` policy and counted in ``Estimate.events``.

All LPs are written around the predicted centre, in the deviation δ from it, as

    bbox of { F δ : −d ≤ δ ≤ d,  s − r ≤ G δ ≤ s + r },   s = y − C c⁺   (the residual)

and solved with HiGHS (``highspy``) on a model built once and modified in place.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import highspy
import numpy as np
from numba import njit

from ubfmpc.estimators.base import (
    EmptyIntersectionError,
    Estimate,
    EstimatorSettings,
    prior_estimate,
)
from ubfmpc.estimators.highs import quiet_highs, run_highs
from ubfmpc.options import check_options
from ubfmpc.sets import Box as BoxSet

FEAS_TOL = 1e-9
"""Relative feasibility tolerance: a box inverted by less than ``FEAS_TOL·(1 + |x|)`` is collapsed
to its midpoint instead of being declared empty; also the LP feasibility tolerance."""

INFLATE_MARGIN = 1e-9
"""After ``inflate_r`` the update is redone with λ*·(1 + INFLATE_MARGIN)·r, so that the
intersection is not a degenerate point lost to rounding."""

Edges = tuple[np.ndarray, np.ndarray]  # (lo, hi) of a box, (n,) each


# --------------------------------------------------------------------------- time update


@njit(cache=True)
def _time_update(lo, hi, A, Bu, rho):
    n = lo.shape[0]
    lo_n, hi_n = np.empty(n), np.empty(n)
    for i in range(n):
        c, d = Bu[i], rho[i]
        for j in range(n):
            c += A[i, j] * (0.5 * (lo[j] + hi[j]))
            d += abs(A[i, j]) * (0.5 * (hi[j] - lo[j]))
        lo_n[i], hi_n[i] = c - d, c + d
    return lo_n, hi_n


def ubf_time_update(
    lo: np.ndarray, hi: np.ndarray, A: np.ndarray, Bu: np.ndarray, rho: np.ndarray
) -> Edges:
    """Interval-arithmetic time update, paper eq. (9)–(10), docs/estimators.md §2.4.

    Centre–radius form ``c⁺ = A c + B u``, ``d⁺ = |A| d + ρ``; this is exactly the bounding box
    of the zonotope A·[lo, hi] ⊕ {B u} ⊕ [−ρ, ρ]. (A numba kernel: it runs every step.)

    Parameters
    ----------
    lo, hi : (n,) the previous box.
    A : (n, n) discrete state matrix A_{k−1}.
    Bu : (n,) the input term B_{k−1} u_{k−1}.
    rho : (n,) state-disturbance bound ρ.

    Returns
    -------
    (lo⁺, hi⁺) : the predicted box, each (n,).
    """
    return _time_update(lo, hi, A, Bu, rho)


# --------------------------------------------------------------------------- data update


def unit_rows(C: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """``(idx, coef)`` with ``C[k] = coef[k]·e_{idx[k]}ᵀ`` for every row, or ``None``.

    Rows of this kind make box ∩ strip itself a box (closed form, docs/estimators.md §2.5 case 1).
    """
    nonzero = C != 0
    if not np.all(nonzero.sum(axis=1) == 1):
        return None
    idx = np.argmax(nonzero, axis=1)
    return idx, C[np.arange(C.shape[0]), idx]


@njit(cache=True)
def _close(lo, hi, tol):
    """In place: False when the box is inverted beyond ``tol``; else True, with coordinates
    inverted by rounding collapsed to their midpoint."""
    for j in range(lo.shape[0]):
        if lo[j] - hi[j] > tol * (1.0 + abs(lo[j]) + abs(hi[j])):
            return False
    for j in range(lo.shape[0]):
        if lo[j] > hi[j]:
            lo[j] = hi[j] = 0.5 * (lo[j] + hi[j])
    return True


@njit(cache=True)
def _clip(lo, hi, idx, coef, y, r, tol):
    lo, hi = lo.copy(), hi.copy()
    for k in range(idx.shape[0]):
        j = idx[k]
        centre, half = y[k] / coef[k], r[k] / abs(coef[k])
        lo[j] = max(lo[j], centre - half)
        hi[j] = min(hi[j], centre + half)
    return _close(lo, hi, tol), lo, hi


def _close_box(lo: np.ndarray, hi: np.ndarray, tol: float) -> Edges | None:
    """``None`` when the box is inverted beyond ``tol``; else the box with rounding-inverted
    coordinates collapsed to their midpoint (never an inverted box)."""
    lo, hi = np.array(lo, dtype=float), np.array(hi, dtype=float)
    return (lo, hi) if _close(lo, hi, tol) else None


def clip_unit_rows(
    lo: np.ndarray,
    hi: np.ndarray,
    idx: np.ndarray,
    coef: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    tol: float = FEAS_TOL,
) -> Edges | None:
    """Closed-form data update for unit-row C (docs/estimators.md §2.5 case 1), paper eq. (11).

    Row k reads ``y_k − r_k ≤ coef_k x_{idx_k} ≤ y_k + r_k``, i.e. x_{idx_k} lies in
    ``[(y_k ∓ r_k)/coef_k]`` (ends swapped when coef_k < 0); the new box is the intersection.
    Several rows may measure the same coordinate. Unmeasured coordinates are unchanged.

    Returns the new box, or ``None`` when the intersection is empty (beyond ``tol``).
    """
    ok, lo, hi = _clip(lo, hi, idx, coef, y, r, tol)
    return (lo, hi) if ok else None


class BoxPolytopeBBox:
    """Bounding box of linear images of the polytope P = {δ : −d ≤ δ ≤ d, a ≤ G δ ≤ b}.

    For each row f of F, solves ``min fᵀδ`` and ``max fᵀδ`` over P with HiGHS' simplex. The
    model (N columns, m rows) is built once; each call only changes the column bounds, the row
    bounds, the changed coefficients of G and the objective. With ``warm_start`` (default) each
    LP starts from the previous basis; without it, the solver is cleared before every LP. The
    optimal values are unique, so the result does not depend on the start beyond rounding.
    """

    def __init__(self, N: int, m: int, *, warm_start: bool = True, tol: float = FEAS_TOL):
        self.N, self.m, self.warm_start = N, m, warm_start
        h = quiet_highs()
        h.setOptionValue("presolve", "off")
        h.setOptionValue("solver", "simplex")
        h.setOptionValue("primal_feasibility_tolerance", tol)
        h.setOptionValue("dual_feasibility_tolerance", tol)
        self._cols = np.arange(N, dtype=np.int32)
        self._rows = np.arange(m, dtype=np.int32)
        h.addVars(N, -np.ones(N), np.ones(N))
        for _ in range(m):
            h.addRow(-highspy.kHighsInf, highspy.kHighsInf, 0, np.empty(0, np.int32), np.empty(0))
        self._G = np.zeros((m, N))
        self._h = h

    def _set_matrix(self, G: np.ndarray) -> None:
        for k, j in zip(*np.nonzero(G != self._G), strict=True):
            self._h.changeCoeff(int(k), int(j), float(G[k, j]))
        self._G[...] = G

    def solve(
        self, d: np.ndarray, G: np.ndarray, a: np.ndarray, b: np.ndarray, F: np.ndarray
    ) -> Edges | None:
        """``(min_P Fδ, max_P Fδ)``, each (rows of F,), or ``None`` when P is empty.

        Parameters: d (N,) ≥ 0 box radius; G (m, N); a, b (m,) row bounds; F (K, N).
        Raises ``RuntimeError`` when HiGHS neither solves nor proves infeasibility.
        """
        h = self._h
        h.changeColsBounds(self.N, self._cols, -d, d)
        h.changeRowsBounds(self.m, self._rows, a, b)  # type: ignore[attr-defined]
        self._set_matrix(G)
        K = F.shape[0]
        out = np.empty((2, K))
        for i in range(K):
            for side, sign in enumerate((1.0, -1.0)):
                h.changeColsCost(self.N, self._cols, sign * F[i])
                if not self.warm_start:
                    h.clearSolver()
                run_highs(h)
                status = h.getModelStatus()
                if status == highspy.HighsModelStatus.kInfeasible:
                    return None
                if status != highspy.HighsModelStatus.kOptimal:
                    raise RuntimeError(f"HiGHS: {h.modelStatusToString(status)}")
                out[side, i] = sign * h.getObjectiveValue()
        return out[0], out[1]


def min_inflation(d: np.ndarray, G: np.ndarray, s: np.ndarray, r: np.ndarray) -> float:
    """The minimal common inflation λ* ≥ 1 of r making the data consistent (§2.6)::

        λ* = max(1, min λ  s.t.  −d ≤ δ ≤ d,  |G δ − s| ≤ λ r)

    An LP in (δ, λ) solved by ``scipy.optimize.linprog`` (HiGHS); it runs only on an event,
    so scipy.optimize is imported here rather than at start-up.
    """
    from scipy.optimize import linprog

    N = G.shape[1]
    cost = np.r_[np.zeros(N), 1.0]
    A_ub = np.block([[G, -r[:, None]], [-G, -r[:, None]]])
    b_ub = np.r_[s, -s]
    bounds = [*zip(-d, d, strict=True), (0.0, None)]
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if res.status != 0:
        raise RuntimeError(f"inflation LP failed: {res.message}")
    return max(1.0, float(res.x[-1]))


def _bbox(
    c: np.ndarray,
    d: np.ndarray,
    G: np.ndarray,
    F: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    lp: BoxPolytopeBBox,
    tol: float,
) -> Edges | None:
    """``c + bbox{F δ : −d ≤ δ ≤ d, s − r ≤ G δ ≤ s + r}``, or ``None`` when empty."""
    mm = lp.solve(d, G, s - r, s + r, F)
    if mm is None:
        return None
    return _close_box(c + mm[0], c + mm[1], tol)


def ubf_data_update(
    lo: np.ndarray,
    hi: np.ndarray,
    C: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    *,
    lp: BoxPolytopeBBox | None = None,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = FEAS_TOL,
) -> Edges | None:
    """Data update, paper eq. (11), docs/estimators.md §2.5: bbox([lo, hi] ∩ {|y − C x| ≤ r}).

    Closed form for unit-row C (:func:`clip_unit_rows`; ``rows = unit_rows(C)`` may be passed
    precomputed), otherwise 2n LPs (exact for any C; per-row clipping is not tight for coupled
    rows, §2.5). ``lp`` is an optional reusable solver ``BoxPolytopeBBox(n, ny)``.
    Returns the box (each (n,)) or ``None`` when empty.
    """
    rows = rows if rows is not None else unit_rows(C)
    if rows is not None:
        return clip_unit_rows(lo, hi, rows[0], rows[1], y, r, tol)
    n = C.shape[1]
    c, d = 0.5 * (lo + hi), 0.5 * (hi - lo)
    lp = lp or BoxPolytopeBBox(n, C.shape[0], tol=tol)
    return _bbox(c, d, C, np.eye(n), y - C @ c, r, lp, tol)


def _joint_problem(
    lo: np.ndarray, hi: np.ndarray, A: np.ndarray, Bu: np.ndarray, rho: np.ndarray, C: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The joint LP data in the deviations δ = (x − c, ν): centre c⁺ = A c + B u, radius (d, ρ),
    G = [C A, C] and F = [A, I] (x⁺ − c⁺ = F δ)."""
    c = A @ (0.5 * (lo + hi)) + Bu
    d = np.concatenate((0.5 * (hi - lo), rho))
    F = np.hstack((A, np.eye(A.shape[0])))
    return c, d, C @ F, F


def ubf_joint_update(
    lo: np.ndarray,
    hi: np.ndarray,
    A: np.ndarray,
    Bu: np.ndarray,
    rho: np.ndarray,
    C: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    *,
    lp: BoxPolytopeBBox | None = None,
    rows: tuple[np.ndarray, np.ndarray] | None = None,
    tol: float = FEAS_TOL,
) -> Edges | None:
    """Joint one-step update, docs/estimators.md §2.7: the bounding box of

        {A x + B u + ν : lo ≤ x ≤ hi, −ρ ≤ ν ≤ ρ, y − r ≤ C(A x + B u + ν) ≤ y + r},

    the KL-optimal box of the exact one-step posterior; 2n LPs in 2n variables, each with ny
    two-sided rows. ``lp`` is an optional reusable ``BoxPolytopeBBox(2n, ny)``. The result lies
    inside the paper box (time update, then data update) exactly; it is intersected with it
    (for unit-row C; with the time-update box otherwise) to remove rounding.
    Returns the box (each (n,)) or ``None`` when empty.
    """
    pred = ubf_time_update(lo, hi, A, Bu, rho)
    rows = rows if rows is not None else unit_rows(C)
    paper = clip_unit_rows(*pred, *rows, y, r, tol) if rows is not None else pred
    if paper is None:
        return None
    c, d, G, F = _joint_problem(lo, hi, A, Bu, rho, C)
    lp = lp or BoxPolytopeBBox(F.shape[1], C.shape[0], tol=tol)
    box = _bbox(c, d, G, F, y - C @ c, r, lp, tol)
    if box is None:
        return None
    return _close_box(np.maximum(box[0], paper[0]), np.minimum(box[1], paper[1]), tol)


# --------------------------------------------------------------------------- the filter


@dataclass(frozen=True)
class UBFOptions:
    """The UBF's own options (``estimator.ubf`` in a config)."""

    update: Literal["paper", "joint"] = field(
        default="paper",
        metadata={"doc": "paper: two-stage time + data update (eq. 9–11); joint: the bounding "
                         "box of the exact one-step posterior (docs/estimators.md §2.7)"},
    )  # fmt: skip
    on_empty: Literal["inflate_r", "skip", "raise"] = field(
        default="inflate_r",
        metadata={"doc": "policy when the data contradict the box (docs/estimators.md §2.6)"},
    )

    def __post_init__(self) -> None:
        check_options(self)


class UBF:
    """The uniform Bayesian filter; keeps the box, the LP models and the event books.

    Parameters
    ----------
    settings : ``rho``, ``r``, the prior box and ``C``.
    options : the UBF's own (:class:`UBFOptions`: ``update``, ``on_empty``).
    tol : relative feasibility tolerance (see ``FEAS_TOL``).
    warm_start : LPs start from the previous basis (results agree to rounding either way).

    Attributes
    ----------
    k : the time index of the current estimate.
    n_events : empty-intersection events so far.
    last_inflation : λ* of the most recent ``inflate_r`` event (1.0 if none yet).
    """

    Options = UBFOptions

    def __init__(
        self,
        settings: EstimatorSettings,
        options: UBFOptions | None = None,
        *,
        tol: float = FEAS_TOL,
        warm_start: bool = True,
    ):
        self.settings = settings
        self.options = UBFOptions() if options is None else options
        self.tol = tol
        n, ny = settings.n, settings.ny
        self._rows = unit_rows(settings.C)
        joint = self.options.update == "joint"
        self._lp: BoxPolytopeBBox | None = None
        if joint or self._rows is None:
            self._lp = BoxPolytopeBBox(2 * n if joint else n, ny, warm_start=warm_start, tol=tol)
        self.initial()

    def initial(self) -> Estimate:
        """The prior centre and box at k = 0 (y_0 is not assimilated); resets the filter."""
        s = self.settings
        self.k = 0
        self.n_events = 0
        self.last_inflation = 1.0
        self._lo, self._hi = s.prior_lo.copy(), s.prior_hi.copy()
        return prior_estimate(s)

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """One cycle k−1 → k from u_{k−1}, A_{k−1}, B_{k−1} and y_k; see the module docstring."""
        s, joint = self.settings, self.options.update == "joint"
        self.k += 1
        Bu = B @ u_prev
        pred = ubf_time_update(self._lo, self._hi, A, Bu, s.rho)
        lp, rows, tol = self._lp, self._rows, self.tol

        def solve(r: np.ndarray) -> Edges | None:
            if joint:
                lo, hi = self._lo, self._hi
                return ubf_joint_update(lo, hi, A, Bu, s.rho, s.C, y, r, lp=lp, rows=rows, tol=tol)
            return ubf_data_update(*pred, s.C, y, r, lp=lp, rows=rows, tol=tol)

        box = solve(s.r)
        events = 0
        if box is None:
            events = 1
            self.n_events += 1
            if joint:
                c, d, G, _ = _joint_problem(self._lo, self._hi, A, Bu, s.rho, s.C)
            else:
                c, d, G = 0.5 * (pred[0] + pred[1]), 0.5 * (pred[1] - pred[0]), s.C
            box = self._on_empty(solve, pred, d, G, y - s.C @ c)
        self._lo, self._hi = box
        return Estimate(0.5 * (box[0] + box[1]), BoxSet(box[0].copy(), box[1].copy()), events)

    def _on_empty(
        self,
        solve: Callable[[np.ndarray], Edges | None],
        pred: Edges,
        d: np.ndarray,
        G: np.ndarray,
        residual: np.ndarray,
    ) -> Edges:
        """Apply the ``on_empty`` policy (§2.6); the fallback of every policy is ``pred``."""
        s, policy = self.settings, self.options.on_empty
        if policy == "raise":
            reach = np.abs(G) @ d + self.tol * (1.0 + np.abs(residual))
            bad = np.flatnonzero(np.abs(residual) > reach + s.r)
            which = (
                f"output(s) {bad.tolist()} lie outside their predicted range"
                if bad.size
                else f"outputs {list(range(s.ny))} are jointly inconsistent"
            )
            raise EmptyIntersectionError(
                f"UBF step k={self.k}: empty box ∩ strip ({self.options.update} update): {which} "
                f"(residual y − C x̂⁻ = {residual.tolist()}, r = {s.r.tolist()})"
            )
        if policy == "inflate_r":
            self.last_inflation = min_inflation(d, G, residual, s.r)
            box = solve(self.last_inflation * (1.0 + INFLATE_MARGIN) * s.r)
            if box is not None:
                return box
        return pred[0].copy(), pred[1].copy()
