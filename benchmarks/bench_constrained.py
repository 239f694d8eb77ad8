"""The constrained MPC step (both solver paths) against DAQP, OSQP and Clarabel, N = 10 … 80.

Run: ``.venv/bin/python benchmarks/bench_constrained.py`` (or as part of ``make bench``). Not a
test: :func:`run` returns the figures, ``main`` prints them.

The problems: configs/exp1.yaml replayed (the recorded A_k, B_k, x̂_k, u_{k−1} of ``BLOCKS``
blocks of ``BLOCK`` consecutive steps spread over the path, with the previews w_{k+1…k+N}),
InCF with the paper's weights, at N ∈ ``HORIZONS``, in two cases:

- ``box``: a hard torque box |u| ≤ u_max on every drive, u_max (per N) the ``1 − BINDING``
  quantile of the largest |u| of the steps' unconstrained plans, so that it binds at
  ≈ ``BINDING`` of the steps (more with the corridor, which asks for torque);
- ``corridor``: that box and the soft tool-point corridor of configs/exp1-corridor.yaml
  (|C x − w| ≤ 1.5 mm on x_TCP, y_TCP, an ℓ1 penalty of weight 1e4) — the issue's case, the
  one the targets are judged on.

Every solver sees the same problem, the steps in their recorded order (the warm starts carry
over from one step to the next, as in the loop), each step timed on its own
(:func:`bench_harness.median_time`, medians over the steps and ``passes(N)`` passes):

- ``qr``, ``riccati``: the whole controller step ``mpc.solve(A_k, B_k, estimate, W_k, u_{k−1})``
  of :func:`ubfmpc.mpc.make_mpc` with ``solver`` set — the condensed QP on the QR factor by DAQP
  (primal tolerance 1e-12, exact on its active set), and the stage-wise interior point (row and
  stationarity residuals 1e-10 relative);
- ``daqp``: DAQP's set-up and solve alone on the condensed QP in U, ``½ UᵀHU + fᵀU`` with
  H = 2 𝒜ᵀ𝒜, f = −2 𝒜ᵀb and the rows ``lo − g ≤ G U ≤ hi − g`` formed beforehand (primal
  tolerance 1e-12, cold). Soft rows in DAQP's own soft form with the linear weight and the
  stiffness ``qr`` gives it (``condensed_qp.KAPPA``), one solve: the exact ℓ1 problem up to
  the O(1/KAPPA) that ``qr``'s weight corrections remove, so a lower bound of DAQP's work;
- ``osqp``: OSQP on the sparse stage-wise QP in z = [U; x_1 … x_N; slacks] (the dynamics as
  equality rows), set up once; per step ``update(q, l, u, Ax)`` (A_k, B_k move the dynamics
  rows, so OSQP refactorises) and ``solve()``, warm-started from the previous step's solution;
  eps_abs = eps_rel = 1e-8 with polishing (ADMM does not reach 1e-10 in a bounded number of
  iterations), at most ``OSQP_MAX_ITER`` iterations (on the exact ℓ1 corridor it does not
  converge: its last iterate is timed, and its first move is far off);
- ``clarabel``: Clarabel (an interior point) on the same sparse QP, set up once; per step
  ``update(q, A, b)`` and ``solve()`` (it has no warm start); gap and feasibility tolerances
  1e-10, as the stage-wise interior point's.

Also per N and case: iterations a step (mean; DAQP's iterations are its active-set changes,
and ``qr``'s count its weight corrections and fallbacks), the share of steps at which the
torque box binds and the corridor is active in the plan, the rows whose activity changes from
one step to the next (the previous plan's set shifted one stage: what a warm start has to
repair), and how far each first move is from ``qr``'s (the largest over the steps, relative to the
largest |u|).
With the torque box alone, ``qr`` from a cold start (no working set carried over) as well.
One BLAS thread (``threadpoolctl``).
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import clarabel
import daqp
import numpy as np
import osqp
import scipy.sparse as sp
from scipy.linalg import solve_triangular

from bench_harness import ROOT, Recording, load, median_time, record_closed_loop
from bench_mpc import DAQP_TARGETS, GROWTH_TARGET, single_blas_thread, stacked
from ubfmpc.config import mpc_settings, reference_of
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import InputBox, MPCSettings, make_mpc, solver_for
from ubfmpc.mpc import condensed_qp as cq
from ubfmpc.mpc.condensed_qp import condensed_rows
from ubfmpc.mpc.constraints import StageRows, stage_rows
from ubfmpc.mpc.tightening import tightened_bounds
from ubfmpc.sets import Box

HORIZONS = (10, 20, 40, 80)
BLOCKS, BLOCK = 8, 8  # blocks of consecutive recorded steps replayed, steps a block
BINDING = 0.35  # the torque box binds on ≈ this share of the steps' unconstrained plans
CORRIDOR = ROOT / "configs" / "exp1-corridor.yaml"
CASES = ("box", "corridor")
SOLVERS = ("qr", "riccati")
PEERS = ("daqp", "osqp", "clarabel")
OSQP_TOL = {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": True}
OSQP_MAX_ITER = 4000  # ADMM on the exact ℓ1 corridor: ≥ 5000 iterations, and still off
CLARABEL_TOL = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}
DAQP_TOL = cq.PRIMAL_TOL
ACTIVE_TOL = 1e-9  # a row within this of its bound is active
TUBE_TARGET = 1.2  # a step with robust: tube ≤ 1.2× the same constrained step without it

Step = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # A, B, x̂, W, u_prev


def passes(N: int) -> int:
    """Timed passes over the steps at horizon N (warm-up: one step)."""
    return 2 if N <= 20 else 1


@dataclass(frozen=True)
class Case:
    """One horizon and case: the settings (constraints included), the steps and their rows."""

    N: int
    name: str
    settings: MPCSettings
    C: np.ndarray
    steps: list[Step]
    rows: StageRows
    u_max: float
    boxes: list[Box]  # the recorded estimate's box at each step (what `robust` tightens by)
    rho: np.ndarray  # the estimator's disturbance bound


def replayed_steps(K: int) -> list[int]:
    """``BLOCKS`` blocks of ``BLOCK`` consecutive steps, spread evenly over the path's motion
    (from K/12 to 10 K/12: past the lead-in, before the final hold)."""
    starts = np.linspace(K // 12, 10 * K // 12 - BLOCK, BLOCKS).astype(int)
    return [int(k) for k0 in starts for k in range(k0, k0 + BLOCK)]


def cases(rec: Recording, N: int) -> list[Case]:
    """The ``box`` and ``corridor`` cases at horizon N on the replayed steps (module
    docstring)."""
    plant = rec.result.plant  # type: ignore[attr-defined]
    C, nu = plant.C, plant.nu
    ref = reference_of(rec.cfg)  # type: ignore[arg-type]
    s = replace(mpc_settings(rec.cfg, plant.ny, nu), horizon=N)  # type: ignore[arg-type]
    replayed = replayed_steps(rec.steps)
    steps = [(rec.A[k], rec.B[k], rec.x_hat[k], ref.preview(k, N), rec.u[k - 1])
             for k in replayed]  # fmt: skip
    res = rec.result
    boxes = [Box(res.x_lo[k], res.x_hi[k]) for k in replayed]  # type: ignore[attr-defined]
    rho = np.asarray(rec.cfg.estimator.rho, dtype=float)  # type: ignore[attr-defined]
    free = make_mpc(replace(s, solver="riccati"), C, nu)
    peaks = [np.abs(free.solve(A, B, Estimate.point(x), W).U).max() for A, B, x, W, _ in steps]
    u_max = float(np.quantile(peaks, 1.0 - BINDING))
    corridor = mpc_settings(load(CORRIDOR)).constraints
    out = []
    for name, cons in (("box", (InputBox.symmetric(u_max),)),
                       ("corridor", (InputBox.symmetric(u_max), *corridor))):  # fmt: skip
        sc = replace(s, constraints=cons)
        out.append(Case(N, name, sc, C, steps, stage_rows(cons, C, nu), u_max, boxes, rho))
    return out


# --------------------------------------------------------------------------------------------
# the solvers, each as fn(i) -> (first move, iterations) on step i (cyclic)

Solve = Callable[[int], tuple[np.ndarray, int]]


def ours(case: Case, solver: str) -> Solve:
    """``mpc.solve`` of the named solver, the estimates built outside the timed call."""
    mpc = make_mpc(replace(case.settings, solver=solver), case.C, case.rows.E_u.shape[1])
    ready = [(A, B, Estimate.point(x), W, up) for A, B, x, W, up in case.steps]

    def step(i: int) -> tuple[np.ndarray, int]:
        sol = mpc.solve(*ready[i % len(ready)])
        return sol.U, sol.iterations

    return step


def daqp_alone(case: Case) -> Solve:
    """DAQP's set-up and solve of the condensed QP in U, the data formed beforehand."""
    s, rows, N = case.settings, case.rows, case.N
    soft = np.tile(rows.weight, N) > 0.0
    sense = np.where(soft, 8, 0).astype(np.int32)
    data = []
    for A, B, x, W, up in case.steps:
        A_st, b = stacked(s, case.C, (A, B, x, W))
        H, f = 2.0 * A_st.T @ A_st, -2.0 * A_st.T @ b
        G, g = condensed_rows(A, B, x, up, rows, N)
        lo, hi = (np.clip(v.ravel() - g, -1e30, 1e30) for v in rows.bounds(W))
        R1 = np.linalg.qr(A_st, mode="r")
        M = solve_triangular(R1, G.T, trans="T").T  # G R₁⁻¹: the rows' curvature in V
        rho = np.where(soft, cq.KAPPA * np.einsum("ij,ij->i", M, M), 1.0)
        data.append((np.ascontiguousarray(H), f, np.ascontiguousarray(G), hi, lo, rho))
    weight = np.tile(rows.weight, N)

    def solve(i: int) -> tuple[np.ndarray, int]:
        H, f, G, hi, lo, rho = data[i % len(data)]
        model = daqp.Model()
        model.setup(H, f, G, hi, lo, sense)
        model.settings = {"primal_tol": DAQP_TOL}
        if soft.any():
            model.soft_weights(rho_l=rho, rho_u=rho, w_l=weight, w_u=weight)
        x, _, flag, info = model.solve()
        if flag < 0:
            raise RuntimeError(f"DAQP failed on the constrained MPC problem (exit flag {flag})")
        return x, int(info["iterations"])

    return solve


@dataclass(frozen=True)
class SparseQP:
    """The stage-wise QP of a case in z = [U; x_1 … x_N; S] as ``½ zᵀPz + qᵀz``,
    ``l ≤ A z ≤ u``: P is the same at every step, the values of A move with (A_k, B_k) only.

    ``A_pattern`` has its entries in triplet order; ``Ax(A, B)`` gives them in CSC order."""

    P: sp.csc_matrix
    L_T: sp.csr_matrix  # Lᵀ of the least-squares cost ‖L z − l‖²
    lin: np.ndarray  # the soft penalties' linear weights on z
    A_pattern: sp.csc_matrix
    rows: np.ndarray  # triplets of A: row, column, constant value, slot of A_k (−1) / B_k (−1)
    cols: np.ndarray
    vals: np.ndarray
    a_slot: np.ndarray
    b_slot: np.ndarray
    order: np.ndarray  # triplet index of each CSC entry

    def Ax(self, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        v = self.vals.copy()
        a, b = self.a_slot >= 0, self.b_slot >= 0
        v[a] = -A.ravel()[self.a_slot[a]]
        v[b] = -B.ravel()[self.b_slot[b]]
        return v[self.order]


def sparse_qp(case: Case) -> tuple[SparseQP, Callable[[Step], tuple]]:
    """The case's stage-wise QP (:class:`SparseQP`) and ``data(step) -> (q, l, u, Ax)``."""
    s, rows, N, C = case.settings, case.rows, case.N, case.C
    ny, n = C.shape
    nu = rows.E_u.shape[1]
    soft = np.flatnonzero(rows.weight > 0.0)
    ms = soft.size
    nU, nX = N * nu, N * n
    nz = nU + nX + N * ms

    def iu(j: int) -> int:
        return j * nu

    def ix(j: int) -> int:  # x_j, j = 1 … N
        return nU + (j - 1) * n

    # cost ‖L z − l‖²: per stage Q_yw C x_j, Q_Δy C (x_j − x_{j−1}), Q_u u_{j−1}
    q_yw, q_dy, q_u = (np.asarray(v, dtype=float) for v in (s.q_yw, s.q_dy, s.q_u))
    L = sp.lil_matrix((N * (2 * ny + nu), nz))
    for j in range(1, N + 1):
        r0 = (j - 1) * (2 * ny + nu)
        L[r0 : r0 + ny, ix(j) : ix(j) + n] = q_yw[:, None] * C
        L[r0 + ny : r0 + 2 * ny, ix(j) : ix(j) + n] = q_dy[:, None] * C
        if j > 1:
            L[r0 + ny : r0 + 2 * ny, ix(j - 1) : ix(j - 1) + n] = -q_dy[:, None] * C
        L[r0 + 2 * ny : r0 + 2 * ny + nu, iu(j - 1) : iu(j - 1) + nu] = np.diag(q_u)
    L = L.tocsr()
    lin, quad = np.zeros(nz), np.zeros(nz)
    for j in range(N):
        for t, r in enumerate(soft):
            k = nU + nX + j * ms + t
            quad[k], lin[k] = 2.0 * rows.quadratic[r], rows.weight[r]
    P = sp.triu(2.0 * L.T @ L + sp.diags(quad)).tocsc()  # constant: its pattern never changes

    # A's triplets: the dynamics, the stage rows (two per soft row: a − s ≤ hi, a + s ≥ lo),
    # the slacks s ≥ 0
    R: list[int] = []
    K: list[int] = []
    V: list[float] = []
    a_slot: list[int] = []
    b_slot: list[int] = []

    def add(r: int, c: int, v: float = 0.0, a: int = -1, b: int = -1) -> None:
        R.append(r), K.append(c), V.append(v), a_slot.append(a), b_slot.append(b)

    for j in range(N):  # x_{j+1} − A x_j − B u_j = A x̂ [j = 0]
        for p in range(n):
            add(j * n + p, ix(j + 1) + p, 1.0)
            if j:
                for c in range(n):
                    add(j * n + p, ix(j) + c, a=p * n + c)
            for c in range(nu):
                add(j * n + p, iu(j) + c, b=p * nu + c)
    row = N * n
    stage_row: list[tuple[int, int, int, int]] = []  # (A row, stage j, row r, side)
    for j in range(N):
        for r in range(rows.m):
            sides = (0,) if rows.weight[r] == 0.0 else (1, -1)  # 0: both; 1: ≤ hi; −1: ≥ lo
            for side in sides:
                for c in np.flatnonzero(rows.E_u[r]):
                    add(row, iu(j) + c, rows.E_u[r, c])
                for c in np.flatnonzero(rows.E_x[r]):
                    add(row, ix(j + 1) + c, rows.E_x[r, c])
                if j:
                    for c in np.flatnonzero(rows.E_p[r]):
                        add(row, iu(j - 1) + c, rows.E_p[r, c])
                if side:
                    add(row, nU + nX + j * ms + int(np.flatnonzero(soft == r)[0]), -float(side))
                stage_row.append((row, j, r, side))
                row += 1
    slack_rows = np.arange(row, row + nz - nU - nX)
    for k in range(nU + nX, nz):
        add(row, k, 1.0)
        row += 1
    n_rows = row
    Rr, Kk = np.array(R), np.array(K)
    pattern = sp.coo_matrix((np.arange(1.0, Rr.size + 1), (Rr, Kk)), shape=(n_rows, nz)).tocsc()
    order = pattern.data.astype(np.intp) - 1
    qp = SparseQP(
        P=P, L_T=L.T.tocsr(), lin=lin, A_pattern=pattern, rows=Rr, cols=Kk,
        vals=np.array(V), a_slot=np.array(a_slot), b_slot=np.array(b_slot), order=order,
    )  # fmt: skip

    def data(step: Step) -> tuple:
        A, B, x_hat, W, u_prev = step
        l_cost = np.zeros(N * (2 * ny + nu))
        for j in range(1, N + 1):
            r0 = (j - 1) * (2 * ny + nu)
            l_cost[r0 : r0 + ny] = q_yw * W[j - 1]
            if j == 1:
                l_cost[r0 + ny : r0 + 2 * ny] = q_dy * (C @ x_hat)
        q = -2.0 * (qp.L_T @ l_cost) + lin
        lo_b, hi_b = rows.bounds(W)
        shift = np.zeros(rows.m)
        shift[:] = rows.E_p @ u_prev
        lower, upper = np.empty(n_rows), np.empty(n_rows)
        lower[: N * n] = upper[: N * n] = 0.0
        lower[:n] = upper[:n] = A @ x_hat
        for r_, j, r, side in stage_row:
            sh = shift[r] if j == 0 else 0.0
            lower[r_] = lo_b[j, r] - sh if side in (0, -1) else -np.inf
            upper[r_] = hi_b[j, r] - sh if side in (0, 1) else np.inf
        lower[slack_rows], upper[slack_rows] = 0.0, np.inf
        return q, lower, upper, qp.Ax(A, B)

    return qp, data


def osqp_warm(case: Case) -> Solve:
    """OSQP on the sparse stage-wise QP: ``update(q, l, u, Ax)`` and ``solve()`` per step."""
    qp, data = sparse_qp(case)
    prepared = [data(st) for st in case.steps]
    q0, l0, u0, Ax0 = prepared[0]
    A0 = qp.A_pattern.copy()
    A0.data = Ax0
    solver = osqp.OSQP()
    solver.setup(qp.P, q0, A0, np.maximum(l0, -1e30), np.minimum(u0, 1e30), warm_starting=True,
                 verbose=False, max_iter=OSQP_MAX_ITER, **OSQP_TOL)  # fmt: skip
    nU = case.N * case.rows.E_u.shape[1]

    def solve(i: int) -> tuple[np.ndarray, int]:
        q, lo, hi, Ax = prepared[i % len(prepared)]
        solver.update(q=q, l=np.maximum(lo, -1e30), u=np.minimum(hi, 1e30), Ax=Ax)
        res = solver.solve(raise_error=False)  # at the iteration cap: its last iterate
        return res.x[:nU], int(res.info.iter)

    return solve


def clarabel_update(case: Case) -> Solve:
    """Clarabel on the sparse stage-wise QP: ``update(q, A, b)`` and ``solve()`` per step.

    ``l ≤ A z ≤ u`` as Clarabel's ``A' z + s = b``: the equality rows (zero cone), then
    ``A z ≤ u`` and ``−A z ≤ −l`` on the finite sides (non-negative cone)."""
    qp, data = sparse_qp(case)
    prepared = [data(st) for st in case.steps]
    _, l0, u0, _ = prepared[0]
    eq = l0 == u0
    up, lo = ~eq & np.isfinite(u0), ~eq & np.isfinite(l0)
    groups = [(eq, 1.0), (up, 1.0), (lo, -1.0)]
    new_row, src, sign, offset = [], [], [], 0
    for mask, sg in groups:
        pos = np.full(mask.size, -1)
        pos[mask] = offset + np.arange(mask.sum())
        keep = np.flatnonzero(mask[qp.rows])
        new_row.append(pos[qp.rows[keep]]), src.append(keep), sign.append(np.full(keep.size, sg))
        offset += int(mask.sum())
    rows_, src_, sign_ = np.concatenate(new_row), np.concatenate(src), np.concatenate(sign)
    # from A's triplet values to Clarabel's CSC entries
    pat = sp.coo_matrix((np.arange(1.0, rows_.size + 1), (rows_, qp.cols[src_])),
                        shape=(offset, qp.A_pattern.shape[1])).tocsc()  # fmt: skip
    pick = pat.data.astype(np.intp) - 1
    inv = np.empty_like(qp.order)
    inv[qp.order] = np.arange(qp.order.size)  # triplet → CSC position in A_pattern

    def clarabel_data(q, l, u, Ax):
        vals = (Ax[inv] * 1.0)[src_][pick] * sign_[pick]
        b = np.concatenate([l[eq], u[up], -l[lo]])
        return q, vals, b

    cl = [clarabel_data(*d) for d in prepared]
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.presolve_enable = False
    settings.input_sparse_dropzeros = False
    for key, value in CLARABEL_TOL.items():
        setattr(settings, key, value)
    settings.max_iter = 500
    A0 = pat.copy()
    A0.data = cl[0][1]
    cones = [clarabel.ZeroConeT(int(eq.sum())), clarabel.NonnegativeConeT(int(up.sum() + lo.sum()))]
    solver = clarabel.DefaultSolver(qp.P, cl[0][0], A0, cl[0][2], cones, settings)
    nU = case.N * case.rows.E_u.shape[1]

    def solve(i: int) -> tuple[np.ndarray, int]:
        q, vals, b = cl[i % len(cl)]
        solver.update(q=q, A=vals, b=b)
        sol = solver.solve()
        if "Solved" not in str(sol.status):
            raise RuntimeError(f"Clarabel: {sol.status} on the constrained MPC problem")
        return np.asarray(sol.x[:nU]), int(sol.iterations)

    return solve


# --------------------------------------------------------------------------------------------
# measuring


@dataclass(frozen=True)
class ConstrainedBench:
    """``figures`` in SI units (s, ratios, shares, counts), keyed as ``MATRIX`` and ``ROWS``;
    ``details`` per case: iterations (mean, max), first-move differences, u_max, tolerances."""

    figures: dict[str, float]
    details: dict[str, object]


def measure(fn: Solve, n_steps: int, n_passes: int) -> tuple[float, list[tuple[np.ndarray, int]]]:
    """The median time of ``fn`` over ``n_passes`` passes of the steps in order, after one
    warm-up call, and its answers on the last pass."""
    out: list[tuple[np.ndarray, int]] = [(np.zeros(0), 0)] * n_steps

    def call(i: int) -> None:
        out[i % n_steps] = fn(i)

    return median_time(call, n_steps * n_passes, warmup=1).median_s, out


def activity(case: Case, plans: Sequence[np.ndarray]) -> dict[str, float]:
    """From the plans: the shares of steps with the torque box binding and the corridor active
    (at a bound within ``ACTIVE_TOL``, or beyond it), and the mean number of rows whose activity
    changed against the previous step's set shifted one stage."""
    rows, N = case.rows, case.N
    sets = []
    for (A, B, x, W, up), U in zip(case.steps, plans, strict=True):
        G, g = condensed_rows(A, B, x, up, rows, N)
        r = (G @ U + g).reshape(N, rows.m)
        lo, hi = rows.bounds(W)
        sets.append((r <= lo + ACTIVE_TOL) | (r >= hi - ACTIVE_TOL))
    on = np.array([[s[:, rows.source == c].any() for c in (0, 1)] for s in sets])
    changes = [np.sum(b[:-1] != a[1:]) for a, b in itertools.pairwise(sets)]
    return {
        "torque": float(on[:, 0].mean()),
        "corridor": float(on[:, 1].mean()) if len(case.settings.constraints) > 1 else 0.0,
        "changes": float(np.mean(changes)),
    }


def _cold_qr(case: Case) -> Solve:
    """``qr`` without the working set carried over (``condensed_qp.WARM_START`` off while it
    runs)."""
    warm = ours(case, "qr")

    def step(i: int) -> tuple[np.ndarray, int]:
        cq.WARM_START = False
        try:
            return warm(i)
        finally:
            cq.WARM_START = True

    return step


def run_case(case: Case) -> tuple[dict[str, float], dict[str, object]]:
    """Every solver on one case (module docstring): figures keyed ``{name}_s``, ``{name}_its``
    and the activity, and the details."""
    solvers: dict[str, Callable[[], Solve]] = {
        "qr": lambda: ours(case, "qr"),
        "riccati": lambda: ours(case, "riccati"),
        "daqp": lambda: daqp_alone(case),
        "osqp": lambda: osqp_warm(case),
        "clarabel": lambda: clarabel_update(case),
    }
    if case.name == "box":
        solvers["qr_cold"] = lambda: _cold_qr(case)
    n = len(case.steps)
    fig: dict[str, float] = {}
    det: dict[str, object] = {"u_max": case.u_max, "steps": n, "passes": passes(case.N)}
    answers = {}
    for name, make in solvers.items():
        t, out = measure(make(), n, passes(case.N))
        answers[name] = out
        its = [it for _, it in out]
        fig[f"{name}_n{case.N}_s"] = t
        fig[f"{name}_n{case.N}_its"] = float(np.mean(its))
        det[f"{name}_iterations_max"] = int(max(its))
    nu = case.rows.E_u.shape[1]
    U_qr = [U for U, _ in answers["qr"]]
    scale = max(float(np.abs(U).max()) for U in U_qr)
    for name, out in answers.items():
        fig[f"{name}_n{case.N}_diff"] = max(
            float(np.abs(U[:nu] - Uq[:nu]).max()) / scale
            for (U, _), Uq in zip(out, U_qr, strict=True)
        )
    fig.update({f"{k}_n{case.N}": v for k, v in activity(case, U_qr).items()})
    fig[f"tighten_n{case.N}_s"] = tightening_time(case)
    return fig, det


def tightening_time(case: Case) -> float:
    """The median time of ``controller.robust: tube``'s margins on a step (the recorded UBF box
    and ρ): what tightening adds to a constrained step (its support evaluations)."""
    n = len(case.steps)

    def call(i: int) -> None:
        A, _, x_hat, W, _ = case.steps[i % n]
        tightened_bounds(case.rows, W, A, x_hat, case.boxes[i % n], "tube", case.rho, 3.0)

    return median_time(call, n * passes(case.N), warmup=1).median_s


def run(rec: Recording | None = None) -> ConstrainedBench:
    """Both cases at every N of ``HORIZONS`` (module docstring)."""
    rec = rec if rec is not None else record_closed_loop()
    figures: dict[str, float] = {}
    details: dict[str, object] = {
        "tolerances": {"daqp_primal": DAQP_TOL, "osqp": OSQP_TOL, "clarabel": CLARABEL_TOL},
        "binding": BINDING,
    }
    with single_blas_thread():
        for N in HORIZONS:
            for case in cases(rec, N):
                fig, det = run_case(case)
                figures.update({f"cmpc_{case.name}_{k}": v for k, v in fig.items()})
                details[f"{case.name}_n{N}"] = det | {"auto": solver_for(case.settings)}
    for case in CASES:
        for name in (*SOLVERS, "osqp", "clarabel"):
            for N in HORIZONS:
                figures[f"ratio_cmpc_{case}_{name}_daqp_n{N}"] = (
                    figures[f"cmpc_{case}_{name}_n{N}_s"] / figures[f"cmpc_{case}_daqp_n{N}_s"]
                )
            figures[f"ratio_cmpc_{case}_{name}_n40_over_n10"] = (
                figures[f"cmpc_{case}_{name}_n40_s"] / figures[f"cmpc_{case}_{name}_n10_s"]
            )
        for N in HORIZONS:  # the step `auto` runs, with tube's margins added, over the step
            step = figures[f"cmpc_{case}_{_auto(N)}_n{N}_s"]
            figures[f"ratio_cmpc_{case}_tube_n{N}"] = (
                step + figures[f"cmpc_{case}_tighten_n{N}_s"]
            ) / step
    return ConstrainedBench(figures=figures, details=details)


# --------------------------------------------------------------------------------------------
# make bench's rows (the fields of bench.Row) and the per-horizon tables of docs/benchmarks.md

# the targets on the corridor case are the unconstrained ones (bench_mpc): the step of the
# solver "auto" runs ≤ 2× DAQP's solve alone at N = 10 and ≤ 1× from N = 20 on; the stage-wise
# path grows ≤ 6× from N = 10 to 40
CASE_LABELS = {"box": "torque box", "corridor": "torque box + soft corridor"}
LABELS = {
    "qr": "qr: condensed QP, DAQP on R₁",
    "riccati": "riccati: stage-wise interior point",
    "daqp": "DAQP set-up + solve alone, H given",
    "osqp": "OSQP warm, update + solve",
    "clarabel": "Clarabel, update + solve",
    "qr_cold": "qr from a cold start",
}


def _auto(N: int) -> str:
    """The solver ``solver="auto"`` picks at horizon N for the ``corridor`` case (a torque box
    and the soft corridor), the case whose rows say "auto picks it"."""
    none = np.zeros(0)
    cons = (InputBox.symmetric(1.0), *mpc_settings(load(CORRIDOR)).constraints)
    return solver_for(MPCSettings(horizon=N, q_yw=none, q_dy=none, q_u=none, constraints=cons))


def _row(label: str, key: str, unit: str, target: float | None = None, note: str = "") -> dict:
    op = None if target is None else "<="
    return dict(section="mpc constrained", label=label, key=key, unit=unit, op=op,
                target=target, note=note)  # fmt: skip


ROWS: tuple[dict, ...] = (
    *(
        _row(
            f"N = {N}, torque box + corridor: {name} step / DAQP solve alone",
            f"ratio_cmpc_corridor_{name}_daqp_n{N}",
            "x",
            DAQP_TARGETS[N] if name == _auto(N) else None,
            "auto picks it" if name == _auto(N) else "",
        )
        for N in HORIZONS
        for name in SOLVERS
    ),
    _row(
        "torque box + corridor: riccati N = 40 / N = 10",
        "ratio_cmpc_corridor_riccati_n40_over_n10",
        "x",
        GROWTH_TARGET,
        "linear: 4",
    ),
    _row("torque box + corridor: qr N = 40 / N = 10", "ratio_cmpc_corridor_qr_n40_over_n10", "x"),
    *(
        _row(
            f"N = {N}, torque box + corridor: (step + tube's margins) / step",
            f"ratio_cmpc_corridor_tube_n{N}",
            "x",
            TUBE_TARGET,
            f"{_auto(N)}; the recorded UBF box",
        )
        for N in HORIZONS
    ),
)


def matrix(case: str) -> tuple[tuple[str, str, str], ...]:
    """The per-horizon table of one case: (label, figure key with ``{N}``, unit) per line."""
    names = (*SOLVERS, *PEERS, *(("qr_cold",) if case == "box" else ()))
    return (
        *((f"{LABELS[n]}", f"cmpc_{case}_{n}_n{{N}}_s", "µs") for n in names),
        *(
            (f"{n} / DAQP solve alone", f"ratio_cmpc_{case}_{n}_daqp_n{{N}}", "x")
            for n in (*SOLVERS, "osqp", "clarabel")
        ),
        *((f"iterations a step: {n}", f"cmpc_{case}_{n}_n{{N}}_its", "") for n in names),
        ("steps with the torque box binding", f"cmpc_{case}_torque_n{{N}}", "%"),
        *(
            (("steps with the corridor active", f"cmpc_{case}_corridor_n{{N}}", "%"),)
            if case == "corridor"
            else ()
        ),
        ("rows changing activity a step", f"cmpc_{case}_changes_n{{N}}", ""),
        *((f"first move off qr's: {n}", f"cmpc_{case}_{n}_n{{N}}_diff", "rel") for n in names[1:]),
    )


def main() -> None:
    import time

    t0 = time.perf_counter()
    rec = record_closed_loop()
    t1 = time.perf_counter()
    r = run(rec)
    t2 = time.perf_counter()
    for key, v in r.figures.items():
        print(f"  {key:<44} {v * 1e6 if key.endswith('_s') else v:12.3f}")
    for key, v in r.details.items():
        print(f"  {key}: {v}")
    print(f"recording {t1 - t0:.1f} s, constrained section {t2 - t1:.1f} s")


if __name__ == "__main__":
    main()
