"""The moving-window estimator (WIN): docs/estimators.md §3.3 (b), §3.4.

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
over the window polytope with the bounds relaxed to θ_b = (1 + δ)θ* + THETA_FLOOR (δ =
``box_inflation``, default 0.1; 2n more LPs, §3.4)::

    x_lo,i = min x_{k,i},  x_hi,i = max x_{k,i}   s.t.
        (x_τ − A_{τ−1} x_{τ−1} − B_{τ−1} u_{τ−1}) / ρ̄ ∈ [−θ_b, θ_b]     (τ = k−W+1 … k)
        (y_τ − C x_τ) / r̄ ∈ [−θ_b, θ_b]                                 (τ = k−W … k, τ ≥ 1)
        prior_lo ≤ x_0 ≤ prior_hi                                        (while k−W = 0)

x̂_k is the centre of that box. Reason: the min-θ LP fixes θ* but in general not the whole
trajectory — its optimal set is a face, and the simplex vertex returned depends on the solver's
path (warm start, history). The box centre of the near-optimal set is unique, so the estimate is
independent of warm starts, and the box is a set estimate of the states consistent with the
window under bounds θ_b ρ̄, θ_b r̄ (an enclosure of the true state whenever θ_b ≥ the true scale).
If an LP fails, the estimate is the prediction A x̂ + B u with the previous box propagated by
interval arithmetic (with ρ = θ*ρ̄ of the last success), and the event is counted.

Implementation: two HiGHS models of fixed size are built once, both in the same ring layout. The
state of time τ lives in column block τ mod (M+1), the transition into x_τ in row slot
(τ−1) mod M; unused blocks are fixed at 0 and unused rows are free. A step therefore only
rewrites one transition slot (coefficients −A_{k−1} and I), the bounds of one state block and
of its measurement rows.

* The θ model (``_RingLP(scaled=True)``) has the column θ and each two-sided constraint as two
  one-sided rows ``a·x − θ ≤ c``, ``a·x + θ ≥ c``; it solves only the min-θ LP, always from its
  own basis of the previous step (primal simplex: a new sample leaves most of it feasible).
* The box model (``_RingLP(scaled=False)``) has θ fixed at θ_b, so each constraint is a single
  ranged row ``c − θ_b ≤ a·x ≤ c + θ_b``: half the rows, a basis half the size. Each of its 2n
  LPs restarts from the basis the same LP ended with one step earlier (the ring keeps a time
  at its place, so that basis is nearly optimal: typically 0–2 simplex iterations).

With ``WINOptions.solver = "dual"`` (the default) the same LPs are solved by
:class:`win_lp.DualWindow` instead of the two HiGHS models (a dual simplex on the window's banded
basis, numba; see ``win_lp``); the estimate and the fallback are the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import highspy
import numpy as np

from ubfmpc.estimators.base import Estimate, EstimatorSettings, prior_estimate
from ubfmpc.estimators.highs import HIGHS_THREADS, quiet_highs, run_highs
from ubfmpc.estimators.ubf import ubf_time_update
from ubfmpc.estimators.win_lp import DualWindow
from ubfmpc.options import check_options
from ubfmpc.sets import Box

INF = highspy.kHighsInf
__all__ = ["BOX_INFLATION", "HIGHS_THREADS", "THETA_FLOOR", "WIN"]
BOX_INFLATION = 0.1
"""δ: the window-end box is computed with the bounds (1 + δ)·θ*ρ̄, (1 + δ)·θ*r̄."""
THETA_FLOOR = 1e-6
"""Added to (1 + δ)θ* so that noise-free data (θ* = 0) leave a non-degenerate polytope."""


class _RingLP:
    """One HiGHS model of the window polytope in ring layout (see the module docstring).

    ``scaled=True``: column 0 is θ (cost 1), then block b holds columns 1 + n·b …; each
    constraint ``|a·x − c| ≤ θ`` is the row pair ``a·x − θ ≤ c``, ``a·x + θ ≥ c``.
    ``scaled=False``: block b holds columns n·b …; each constraint is one ranged row
    ``c − θ_b ≤ a·x ≤ c + θ_b`` with θ_b set by ``set_theta``. Rows: the measurement rows of
    block b, then those of transition slot j (``meas_row``, ``trans_row``).
    """

    def __init__(self, settings: EstimatorSettings, M: int, *, scaled: bool):
        self.settings, self.M, self.scaled = settings, M, scaled
        n, ny = settings.n, settings.ny
        self.off, self.per = (1, 2) if scaled else (0, 1)
        self.nrows = self.per * (ny * (M + 1) + n * M)
        self.ncols = self.off + n * (M + 1)
        self.centre = np.zeros(self.nrows)  # c of each constraint (ranged form; unused rows: 0)
        self.used = np.zeros(self.nrows, dtype=bool)
        self.slot_blocks = np.full((M, 2), -1)  # (from, to) block of each transition slot
        h = self.h = quiet_highs()
        h.setOptionValue("presolve", "off")
        h.setOptionValue("solver", "simplex")
        h.setOptionValue("simplex_strategy", 4)  # primal: warm bases stay (nearly) feasible
        h.setOptionValue("primal_feasibility_tolerance", 1e-9)
        h.setOptionValue("dual_feasibility_tolerance", 1e-9)
        if scaled:
            h.addVar(0.0, INF)
            h.changeColCost(0, 1.0)
        nx = n * (M + 1)
        h.addVars(nx, np.zeros(nx), np.zeros(nx))
        Cs = settings.C / settings.r[:, None]
        theta_col = np.array([0], np.int32)
        for b in range(M + 1):
            cols = self.col(b) + np.arange(n, dtype=np.int32)
            for k in range(ny):  # C x/r̄ − θ ≤ y/r̄, C x/r̄ + θ ≥ y/r̄ or one ranged row (free)
                if scaled:
                    for sign in (-1.0, 1.0):
                        h.addRow(-INF, INF, n + 1, np.r_[theta_col, cols], np.r_[sign, Cs[k]])
                else:
                    h.addRow(-INF, INF, n, cols, Cs[k])
        for _ in range(n * M):  # transition rows: only θ until their slot is used
            if scaled:
                for sign in (-1.0, 1.0):
                    h.addRow(-INF, INF, 1, theta_col, np.array([sign]))
            else:
                h.addRow(-INF, INF, 0, np.empty(0, np.int32), np.empty(0))

    def col(self, block: int) -> int:
        return self.off + self.settings.n * block

    def meas_row(self, block: int) -> int:
        return self.per * self.settings.ny * block

    def trans_row(self, slot: int) -> int:
        s = self.settings
        return self.per * (s.ny * (self.M + 1) + s.n * slot)

    def reset(self) -> None:
        """All rows free, all blocks fixed at 0 but block 0 (x_0 ∈ prior box), no transitions."""
        s, h, n = self.settings, self.h, self.settings.n
        for slot in range(self.M):
            self.set_transition(slot, -1, -1, np.zeros((n, n)), np.zeros(n))
        self.used[:] = False
        self.centre[:] = 0.0
        rows = np.arange(self.nrows, dtype=np.int32)
        h.changeRowsBounds(  # type: ignore[attr-defined]
            self.nrows, rows, np.full(self.nrows, -INF), np.full(self.nrows, INF)
        )
        nx = n * (self.M + 1)
        idx = self.off + np.arange(nx, dtype=np.int32)
        h.changeColsBounds(nx, idx, np.zeros(nx), np.zeros(nx))
        self.set_block_bounds(0, s.prior_lo, s.prior_hi)
        h.clearSolver()

    def set_block_bounds(self, block: int, lo: np.ndarray, hi: np.ndarray) -> None:
        n = self.settings.n
        self.h.changeColsBounds(n, self.col(block) + np.arange(n, dtype=np.int32), lo, hi)

    def _set_constraints(self, first: int, c: np.ndarray) -> None:
        """Constraints |a·x − c_i| ≤ θ in rows from ``first`` on (c scaled like a)."""
        m = c.size
        if self.scaled:
            rows = first + np.arange(2 * m, dtype=np.int32)
            lo = np.c_[np.full(m, -INF), c].ravel()
            hi = np.c_[c, np.full(m, INF)].ravel()
            self.h.changeRowsBounds(2 * m, rows, lo, hi)  # type: ignore[attr-defined]
        else:  # bounds c ± θ_b are set by set_theta
            self.centre[first : first + m] = c
            self.used[first : first + m] = True

    def set_measurement(self, block: int, ys: np.ndarray) -> None:
        """|C x_b / r̄ − y / r̄| ≤ θ, with ys = y / r̄."""
        self._set_constraints(self.meas_row(block), ys)

    def set_transition(self, slot: int, frm: int, to: int, A: np.ndarray, Bus: np.ndarray) -> None:
        """Rows of slot: |(x_to − A x_from)/ρ̄ − Bu/ρ̄| ≤ θ (Bus = Bu/ρ̄); frm < 0 clears the
        slot. The previous from/to coefficients are zeroed unless overwritten (in the sliding
        ring the old ``from`` block is the new ``to`` block)."""
        h, n, rho = self.h, self.settings.n, self.settings.rho
        old_from, old_to = self.slot_blocks[slot]
        first = self.trans_row(slot)
        a = (-A / rho[:, None]).tolist()
        inv_rho = (1.0 / rho).tolist()
        for i in range(n):
            coeffs: dict[int, float] = {}  # column → coefficient of the rows of x_to,i
            if old_from >= 0:
                c0 = self.col(old_from)
                coeffs.update(zip(range(c0, c0 + n), [0.0] * n, strict=True))
                coeffs[self.col(old_to) + i] = 0.0
            if frm >= 0:
                c0 = self.col(frm)
                coeffs.update(zip(range(c0, c0 + n), a[i], strict=True))
                coeffs[self.col(to) + i] = inv_rho[i]
            for row in range(first + self.per * i, first + self.per * (i + 1)):
                for col, value in coeffs.items():
                    h.changeCoeff(row, col, value)
        self.slot_blocks[slot] = (frm, to)
        if frm >= 0:
            self._set_constraints(first, Bus)

    def set_theta(self, theta: float) -> None:
        """Ranged form: the bounds c ± θ of all used rows."""
        lo = np.where(self.used, self.centre - theta, -INF)
        hi = np.where(self.used, self.centre + theta, INF)
        rows = np.arange(self.nrows, dtype=np.int32)
        self.h.changeRowsBounds(self.nrows, rows, lo, hi)  # type: ignore[attr-defined]


@dataclass(frozen=True)
class WINOptions:
    """WIN's own options (``estimator.win`` in a config)."""

    window: int = field(
        default=20, metadata={"doc": "M: the window holds M+1 samples [-]", "ge": 1}
    )
    solver: Literal["dual", "highs"] = field(
        default="dual",
        metadata={"doc": "LP solver of the window: dual (our dual simplex on the window's banded "
                         "basis, the default) or highs (HiGHS, the reference)"},
    )  # fmt: skip

    def __post_init__(self) -> None:
        check_options(self)


class WIN:
    """Moving-window LP estimator; keeps the two HiGHS models, their bases and the window data.

    Parameters
    ----------
    settings : ``rho`` (= ρ̄), ``r`` (= r̄), the prior box and ``C``.
    options : WIN's own (:class:`WINOptions`: ``window`` (= M), ``solver`` (``"dual"`` or
        ``"highs"``)).
    warm_start : start each LP from its basis of the previous step (default); without it the
        solvers are cleared before every solve. The estimate agrees to solver tolerance either
        way whenever the window is observable (θ* and the box optima are unique).
    box_inflation : δ of the window-end box (see the module docstring).

    Attributes
    ----------
    k : time index of the current estimate.  n_events : failed LPs so far.
    theta : θ* of the last successful step.
    The window's data live in the two LP models: transition (τ−1) mod M holds A_{τ−1} and
    B_{τ−1}u_{τ−1}, state block τ mod (M+1) the measurement y_τ.
    """

    Options = WINOptions

    def __init__(
        self,
        settings: EstimatorSettings,
        options: WINOptions | None = None,
        *,
        warm_start: bool = True,
        box_inflation: float = BOX_INFLATION,
    ):
        self.settings = settings
        self.options = WINOptions() if options is None else options
        self.warm_start = warm_start
        self.box_inflation = box_inflation
        M = int(self.options.window)
        self.M = M
        self._dual = DualWindow(settings, M) if self.options.solver == "dual" else None
        if self._dual is None:
            self._theta_lp = _RingLP(settings, M, scaled=True)
            self._box_lp = _RingLP(settings, M, scaled=False)
            self._h = self._theta_lp.h
        self.initial()

    def initial(self) -> Estimate:
        """The prior centre and box at k = 0; resets the window (x_0 ∈ prior box only)."""
        s, n = self.settings, self.settings.n
        self.k = 0
        self.n_events = 0
        self.theta = 0.0
        self._box_bases: list[highspy.HighsBasis | None] = [None] * (2 * n)
        if self._dual is not None:
            self._dual.reset()
        else:
            self._theta_lp.reset()
            self._box_lp.reset()
        est = prior_estimate(s, rho_hat=np.zeros(n), r_hat=np.zeros(s.ny))
        self._last = est
        return est

    def _run(self, h: highspy.Highs) -> bool:
        """One LP solve from the basis in ``h`` (or from scratch); True when optimal. A warm
        start that does not end optimal (e.g. from a degenerate basis) is retried from scratch."""
        optimal = highspy.HighsModelStatus.kOptimal
        if not self.warm_start:
            h.clearSolver()
        run_highs(h)
        if h.getModelStatus() != optimal and self.warm_start:
            h.clearSolver()
            run_highs(h)
        return h.getModelStatus() == optimal

    def _solve_highs(self, block: int) -> tuple[float, np.ndarray, np.ndarray] | None:
        """Stage 1: θ* = min θ. Stage 2: the window-end bbox of the window polytope with
        θ_b = (1 + box_inflation)·θ* + THETA_FLOOR (2n LPs). None if an LP failed."""
        n = self.settings.n
        ends = np.empty((2, n))
        ok = self._run(self._h)
        if ok:
            theta = max(self._h.getObjectiveValue(), 0.0)
            box = self._box_lp
            hb, cols = box.h, box.col(block) + np.arange(n, dtype=np.int32)
            box.set_theta((1.0 + self.box_inflation) * theta + THETA_FLOOR)
            for i in range(n):
                for side, sign in enumerate((1.0, -1.0)):
                    lp = 2 * i + side
                    basis = self._box_bases[lp]
                    if self.warm_start and basis is not None:
                        hb.setBasis(basis)
                    hb.changeColCost(int(cols[i]), sign)
                    ok = ok and self._run(hb)
                    ends[side, i] = sign * hb.getObjectiveValue()
                    hb.changeColCost(int(cols[i]), 0.0)
                    self._box_bases[lp] = hb.getBasis() if ok else None
        if ok:
            return theta, np.minimum(ends[0], ends[1]), np.maximum(ends[0], ends[1])
        for ring in (self._theta_lp, self._box_lp):  # do not warm-start from a failed solve
            ring.h.clearSolver()
        self._box_bases = [None] * (2 * n)
        return None

    def _estimate(
        self, solved: tuple[float, np.ndarray, np.ndarray] | None, A: np.ndarray, Bu: np.ndarray
    ) -> Estimate:
        """x̂ = the box centre; if an LP failed, the prediction A x̂ + B u with the previous
        box propagated by interval arithmetic (ρ = θ*ρ̄ of the last success)."""
        s = self.settings
        if solved is not None:
            theta, lo, hi = solved
            self.theta = theta
            return Estimate(0.5 * (lo + hi), Box(lo, hi), 0, theta * s.rho, theta * s.r)
        self.n_events += 1
        last = self._last
        lo, hi = ubf_time_update(last.x_lo, last.x_hi, A, Bu, self.theta * s.rho)
        x_hat = A @ last.x_hat + Bu
        return Estimate(
            x_hat,
            Box(np.minimum(lo, x_hat), np.maximum(hi, x_hat)),
            1,
            self.theta * s.rho,
            self.theta * s.r,
        )

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """Slide the window to k (data u_{k−1}, A_{k−1}, B_{k−1}, y_k) and solve the LPs."""
        s, M, n = self.settings, self.M, self.settings.n
        self.k += 1
        k = self.k
        block, prev_block, slot = k % (M + 1), (k - 1) % (M + 1), (k - 1) % M
        Bu = B @ u_prev
        if self._dual is not None:
            self._dual.push(k, A, Bu, y)
            solved = self._dual.solve(k, self.box_inflation, THETA_FLOOR, self.warm_start)
        else:
            free = np.full(n, INF)
            for ring in (self._theta_lp, self._box_lp):
                # the new state block (it held x_{k−M−1}, possibly x_0 with the prior box): free
                ring.set_block_bounds(block, -free, free)
                ring.set_measurement(block, y / s.r)
                ring.set_transition(slot, prev_block, block, A, Bu / s.rho)
            solved = self._solve_highs(block)
        est = self._estimate(solved, A, Bu)
        self._last = est
        return est
