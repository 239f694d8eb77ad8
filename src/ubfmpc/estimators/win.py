"""The moving-window estimator (WIN): ``reference/estimators.md`` §3.3 (b), §3.4.

MAP of the uniform likelihood over the window τ = k−W … k (W = min(k, M), M+1 samples when
full) with bounds of known shape ρ = θρ̄, r = θr̄ (ρ̄ = ``settings.rho``, r̄ = ``settings.r``):
one LP, a weighted ℓ∞ (Chebyshev) moving-horizon fit::

    min θ  s.t.  −θρ̄ ≤ x_τ − A_{τ−1} x_{τ−1} − B_{τ−1} u_{τ−1} ≤ θρ̄    (τ = k−W+1 … k)
                 −θr̄ ≤ y_τ − C x_τ ≤ θr̄                                (τ = k−W … k, τ ≥ 1)
                 prior_lo ≤ x_0 ≤ prior_hi        (while the window still contains k = 0)
                 θ ≥ 0

The window grows from k = 0 (where it holds only the prior) until it has M+1 samples, then
slides. ``y_0`` is never given to an estimator (see ``base``), so x_0 is constrained by the prior
box only. Rows are scaled by 1/ρ̄_i and 1/r̄_k so that the solver's tolerances are relative to
the bounds.

Outputs: ``rho_hat = θ*ρ̄``, ``r_hat = θ*r̄`` and the window-end box: the bounding box of x_k
over the window polytope with the bounds relaxed to θ ≤ (1 + δ)θ* + THETA_FLOOR (δ =
``box_inflation``, default 0.1; 2n more LPs, §3.4). x̂_k is the centre of that box. Reason: the
min-θ LP fixes θ* but in general not the whole trajectory — its optimal set is a face, and the
simplex vertex returned depends on the solver's path (warm start, history). The box centre of
the near-optimal set is unique, so the estimate is independent of warm starts, and the box is a
set estimate of the states consistent with the window under bounds (1 + δ)θ*ρ̄, (1 + δ)θ*r̄
(an enclosure of the true state whenever (1 + δ)θ* ≥ the true scale). If an LP fails, the
estimate is the prediction A x̂ + B u with the previous box propagated by interval arithmetic
(with ρ = θ*ρ̄ of the last success), and the event is counted.

Implementation: one HiGHS model of fixed size is built once. The state of time τ lives in
column block τ mod (M+1), the transition into x_τ in row slot (τ−1) mod M; unused blocks are
fixed at 0 and unused rows are free. A step therefore only rewrites one transition slot
(coefficients −A_{k−1} and I), the bounds of one state block and of its measurement rows; the
dual simplex then starts from the previous basis (``warm_start``).
"""

from __future__ import annotations

import highspy
import numpy as np

from ubfmpc.estimators.base import Estimate, EstimatorSettings, prior_estimate
from ubfmpc.estimators.ubf import ubf_time_update

INF = highspy.kHighsInf
BOX_INFLATION = 0.1
"""δ: the window-end box is computed with the bounds (1 + δ)·θ*ρ̄, (1 + δ)·θ*r̄."""
THETA_FLOOR = 1e-6
"""Added to (1 + δ)θ* so that noise-free data (θ* = 0) leave a non-degenerate polytope."""


class WIN:
    """Moving-window LP estimator; keeps the HiGHS model and ring buffers of the window data.

    Parameters
    ----------
    settings : ``rho`` (= ρ̄), ``r`` (= r̄), the prior box, ``C`` and ``win_window`` (= M).
    warm_start : start each LP from the previous basis (default); without it the solver is
        cleared before every solve. The estimate agrees to solver tolerance either way whenever
        the window is observable (the box optima are unique).
    box_inflation : δ of the window-end box (see the module docstring).

    Attributes
    ----------
    k : time index of the current estimate.  n_events : failed LPs so far.
    A_buf (M, n, n), Bu_buf (M, n), y_buf (M+1, ny) : ring buffers of A_{τ−1}, B_{τ−1}u_{τ−1}
        (transition slot (τ−1) mod M) and y_τ (block τ mod (M+1)).
    """

    def __init__(
        self,
        settings: EstimatorSettings,
        *,
        warm_start: bool = True,
        box_inflation: float = BOX_INFLATION,
    ):
        self.settings = settings
        self.warm_start = warm_start
        self.box_inflation = box_inflation
        n, ny, M = settings.n, settings.ny, int(settings.win_window)
        self.M = M
        self.A_buf = np.zeros((M, n, n))
        self.Bu_buf = np.zeros((M, n))
        self.y_buf = np.zeros((M + 1, ny))
        self._h = highspy.Highs()
        self._build()
        self.initial()

    # -- model layout: column 0 is θ, block b holds columns 1 + n·b …; rows: measurement rows of
    # -- block b at 2·ny·b …, then transition slot j at 2·ny·(M+1) + 2·n·j …

    def _col(self, block: int) -> int:
        return 1 + self.settings.n * block

    def _meas_row(self, block: int) -> int:
        return 2 * self.settings.ny * block

    def _trans_row(self, slot: int) -> int:
        return 2 * self.settings.ny * (self.M + 1) + 2 * self.settings.n * slot

    def _build(self) -> None:
        """The fixed part: θ with cost 1; C x_b ∓ θ r̄ (scaled by 1/r̄) and x_to ∓ θρ̄ (by 1/ρ̄)."""
        s, h, M = self.settings, self._h, self.M
        n, ny = s.n, s.ny
        h.setOptionValue("output_flag", False)
        h.setOptionValue("presolve", "off")
        h.setOptionValue("solver", "simplex")
        h.setOptionValue("simplex_strategy", 4)  # primal: a step keeps most of the basis feasible
        h.setOptionValue("primal_feasibility_tolerance", 1e-9)
        h.setOptionValue("dual_feasibility_tolerance", 1e-9)
        h.addVar(0.0, INF)
        h.changeColCost(0, 1.0)
        h.addVars(n * (M + 1), np.zeros(n * (M + 1)), np.zeros(n * (M + 1)))
        Cs = s.C / s.r[:, None]
        for b in range(M + 1):
            cols = np.r_[0, self._col(b) + np.arange(n)].astype(np.int32)
            for k in range(ny):
                for sign in (-1.0, 1.0):  # C x − θ r̄ ≤ y and C x + θ r̄ ≥ y (free until used)
                    h.addRow(-INF, INF, n + 1, cols, np.r_[sign, Cs[k]])
        for _ in range(M):
            for _i in range(n):
                for sign in (-1.0, 1.0):
                    h.addRow(-INF, INF, 1, np.array([0], np.int32), np.array([sign]))
        self._slot_blocks = np.full((M, 2), -1)  # (from, to) block of each transition slot

    def initial(self) -> Estimate:
        """The prior centre and box at k = 0; resets the window (x_0 ∈ prior box only)."""
        s, h = self.settings, self._h
        n = s.n
        self.k = 0
        self.n_events = 0
        self.theta = 0.0
        for slot in range(self.M):
            self._set_transition(slot, -1, -1, np.zeros((n, n)))
        nrows = 2 * s.ny * (self.M + 1) + 2 * n * self.M
        h.changeRowsBounds(  # type: ignore[attr-defined]
            nrows, np.arange(nrows, dtype=np.int32), np.full(nrows, -INF), np.full(nrows, INF)
        )
        ncols = n * (self.M + 1)
        idx = np.arange(1, ncols + 1, dtype=np.int32)
        h.changeColsBounds(ncols, idx, np.zeros(ncols), np.zeros(ncols))
        self._set_block_bounds(0, s.prior_lo, s.prior_hi)
        h.clearSolver()
        est = prior_estimate(s, rho_hat=np.zeros(n), r_hat=np.zeros(s.ny))
        self._last = est
        return est

    def _set_block_bounds(self, block: int, lo: np.ndarray, hi: np.ndarray) -> None:
        n = self.settings.n
        self._h.changeColsBounds(n, self._col(block) + np.arange(n, dtype=np.int32), lo, hi)

    def _set_transition(self, slot: int, frm: int, to: int, A: np.ndarray) -> None:
        """Rows of slot: (x_to − A x_from)/ρ̄ ∓ θ; clears the previous from/to coefficients."""
        h, n = self._h, self.settings.n
        old_from, old_to = self._slot_blocks[slot]
        As = A / self.settings.rho[:, None]
        for i in range(n):
            for row in (self._trans_row(slot) + 2 * i, self._trans_row(slot) + 2 * i + 1):
                if old_from >= 0:
                    for j in range(n):
                        h.changeCoeff(row, self._col(old_from) + j, 0.0)
                    h.changeCoeff(row, self._col(old_to) + i, 0.0)
                if frm >= 0:
                    for j in range(n):
                        h.changeCoeff(row, self._col(frm) + j, -float(As[i, j]))
                    h.changeCoeff(row, self._col(to) + i, 1.0 / float(self.settings.rho[i]))
        self._slot_blocks[slot] = (frm, to)

    def _run(self) -> bool:
        """One LP solve from the current basis (or from scratch); True when optimal. A warm
        start that does not end optimal (e.g. from a degenerate basis) is retried from scratch."""
        h, optimal = self._h, highspy.HighsModelStatus.kOptimal
        if not self.warm_start:
            h.clearSolver()
        h.run()
        if h.getModelStatus() != optimal and self.warm_start:
            h.clearSolver()
            h.run()
        return h.getModelStatus() == optimal

    def _solve(self, block: int, A: np.ndarray, Bu: np.ndarray) -> Estimate:
        """Stage 1: θ* = min θ. Stage 2: the window-end bbox of the window polytope with
        θ ≤ (1 + box_inflation)·θ* + THETA_FLOOR (2n LPs); x̂ is its centre."""
        s, h, n = self.settings, self._h, self.settings.n
        cols = self._col(block) + np.arange(n, dtype=np.int32)
        ends = np.empty((2, n))
        ok = self._run()
        if ok:
            theta = max(h.getInfo().objective_function_value, 0.0)
            h.changeColCost(0, 0.0)
            h.changeColBounds(0, 0.0, (1.0 + self.box_inflation) * theta + THETA_FLOOR)
            for i in range(n):
                for side, sign in enumerate((1.0, -1.0)):
                    h.changeColCost(int(cols[i]), sign)
                    ok = ok and self._run()
                    ends[side, i] = sign * h.getInfo().objective_function_value
                    h.changeColCost(int(cols[i]), 0.0)
            h.changeColBounds(0, 0.0, INF)
            h.changeColCost(0, 1.0)
        if ok:
            self.theta = theta
            lo, hi = np.minimum(ends[0], ends[1]), np.maximum(ends[0], ends[1])
            return Estimate(0.5 * (lo + hi), lo, hi, 0, theta * s.rho, theta * s.r)
        self.n_events += 1
        h.clearSolver()  # do not warm-start from a failed solve
        last = self._last
        lo, hi = ubf_time_update(last.x_lo, last.x_hi, A, Bu, self.theta * s.rho)
        x_hat = A @ last.x_hat + Bu
        return Estimate(
            x_hat,
            np.minimum(lo, x_hat),
            np.maximum(hi, x_hat),
            1,
            self.theta * s.rho,
            self.theta * s.r,
        )

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """Slide the window to k (data u_{k−1}, A_{k−1}, B_{k−1}, y_k) and solve the LP."""
        s, h, M, n = self.settings, self._h, self.M, self.settings.n
        self.k += 1
        k = self.k
        block, prev_block, slot = k % (M + 1), (k - 1) % (M + 1), (k - 1) % M
        Bu = B @ u_prev
        self.A_buf[slot], self.Bu_buf[slot], self.y_buf[block] = A, Bu, y
        # the new state block (it held x_{k−M−1}, possibly x_0 with the prior box): free
        self._set_block_bounds(block, np.full(n, -INF), np.full(n, INF))
        ys = y / s.r
        mrows = self._meas_row(block) + np.arange(2 * s.ny, dtype=np.int32)
        h.changeRowsBounds(  # type: ignore[attr-defined]
            2 * s.ny,
            mrows,
            np.c_[np.full(s.ny, -INF), ys].ravel(),
            np.c_[ys, np.full(s.ny, INF)].ravel(),
        )
        self._set_transition(slot, prev_block, block, A)
        Bus = Bu / s.rho
        trows = self._trans_row(slot) + np.arange(2 * n, dtype=np.int32)
        h.changeRowsBounds(  # type: ignore[attr-defined]
            2 * n, trows, np.c_[np.full(n, -INF), Bus].ravel(), np.c_[Bus, np.full(n, INF)].ravel()
        )
        est = self._solve(block, A, Bu)
        self._last = est
        return est
