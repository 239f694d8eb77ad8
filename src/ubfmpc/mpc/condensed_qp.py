"""The constrained MPC problem in condensed form, solved on the QR factor by DAQP (extension).

With the constraint rows of :class:`~ubfmpc.mpc.constraints.StageRows` on every stage
j = 0 … N−1 (u_{−1} = u_prev, the input applied at k−1),

    lo_j ≤ E_u u_j + E_p u_{j−1} + E_x x_{j+1} ≤ hi_j,  x_{j+1} = A^{j+1} x̂ + Σ_{i≤j} A^{j−i} B u_i,

the rows of all stages are affine in U = (u_0, …, u_{N−1}): ``r = G U + g`` (N m rows), with G
block lower triangular and block Toeplitz, block (j, i) = E_x A^{j−i} B + [i = j] E_u +
[i = j−1] E_p, and ``g_j = E_x A^{j+1} x̂ (+ E_p u_prev for j = 0)``. The problem is

    min_U  ‖R₁U − c₁‖² + ‖c_z‖² + Σ_{soft rows} weight·s + quadratic·s²
    s.t.   lo ≤ r ≤ hi on the hard rows,   s = distance of r from [lo, hi] on the soft ones,

since ‖𝒜U − b‖² = ‖R₁U − c₁‖² + ‖c_z‖² for every U (eq. 24–28, ``R₁, c₁, c_z`` from the QR that
the unconstrained solver computes anyway).

How it is solved, and why (measured on the robot's models at N = 10, 20, 40, 1–25 % of the rows
binding, against Clarabel at 1e-12):

- **On the QR factor, in V = R₁U − c₁.** The cost becomes ‖V‖² (H = 2I for DAQP's ½xᵀHx) and
  the rows ``M V + d`` with ``M = G R₁⁻¹`` (one triangular solve) and ``d = G U_free + g`` the
  rows of the unconstrained plan. Giving DAQP ``H = 2 R₁ᵀR₁`` instead would have it factorise
  R₁ᵀR₁ again, squaring the condition number; in V it factorises the identity. With nothing
  outside its bounds the unconstrained plan is returned unchanged (no QP solved).
- **DAQP** (a dual active-set solver made for MPC): on these problems its plans have a lower
  cost than Clarabel's and KKT residuals 1e-12 … 1e-18 (Clarabel, condensed form, 1e-4 …
  1e-10), at ≈ 25–160 iterations; an active-set method of our own on R₁ would have to match
  that and DAQP's C speed before it could pay.
- **Soft rows exactly, without slack variables.** Slacks with a linear penalty leave the
  Hessian singular in s: DAQP's proximal mode then cycled (exit flag −2) on most soft robot
  problems, and each slack adds a variable. DAQP's own soft constraints penalise a violation s
  by ``w·s + s²/(2ρ)`` (measured); a pure ℓ1 penalty needs ρ = ∞, and a stiff ρ (≥ 1e8 ‖M_i‖²)
  made DAQP return wrong plans. So each soft row gets ``ρ_i = min(1/(2 quadratic_i),
  κ ‖M_i‖²)`` with κ = ``KAPPA`` (1e4; a second, cold try at ``RETRY_KAPPA`` = 1e2 when DAQP
  cycles), and the linear weight is corrected until the multiplier of a
  violated row is exactly ``weight + 2·quadratic·s``: ``w' = weight + s (2 quadratic − 1/ρ)``,
  re-solved warm (one DAQP iteration each; the error shrinks ≈ 1/κ per correction, two or three
  suffice). The fixed point is the KKT point of the exact problem.
- **Input boxes alone** (``controller.u_max``) used to be solved by BVLS on R₁ U ≈ c₁
  (``scipy.optimize.lsq_linear``): the QP keeps them as exactly (KKT to rounding; the plan is
  clipped to the box by at most the primal tolerance) and was faster at every horizon measured
  (N = 10: ≈ 0.3 ms for the whole step against ≈ 0.7 ms for BVLS alone; N = 40: 6 vs 25 ms).
- **Infeasible hard rows** (DAQP exit flag −1): the step solves ``rows.fallback()`` (every hard
  row but the input boxes made soft) on the same rows and reports it.
- **Warm start across steps**: the previous step's working set on the hard rows, shifted by one
  stage (what was active at stage j + 1 is marked active at stage j, on the same side; the last
  stage keeps its own), is passed in DAQP's ``sense`` flags. Measured along the robot's path
  (torque limits binding on ≈ 30 % of the rows): 30–60 % fewer iterations at N = 10–40 and up
  to 40 % less time at N = 40. With soft rows it cost iterations (+15–25 % at N = 10, 20; the
  weight corrections move the set), so problems with soft rows start cold.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numpy as np
from scipy.linalg import blas, lapack

from ubfmpc.mpc.condensing import output_powers, toeplitz_index
from ubfmpc.mpc.constraints import StageRows

__all__ = ["CondensedQP", "QPSolution", "condensed_rows"]

#: DAQP's primal tolerance: hard rows hold to this in their own units (the robust tightening
#: (controller.robust) moves bounds by ≈ 1e-6, so constrained plans are solved far tighter).
PRIMAL_TOL = 1e-12
#: Stiffness of the quadratic part DAQP needs on an ℓ1 soft row, relative to the row's own
#: curvature ‖M_i‖² (the weight correction removes its effect; ≥ 1e8 made DAQP fail).
KAPPA = 1e4
#: The stiffness of a second try when DAQP cycles or hits its iteration limit: the fallback of a
#: robot step at N = 40 (a hard corridor and a torque box) cycled at KAPPA and solved at 1e3 and
#: below to the interior point's plan; the weight correction then needs a few more rounds.
RETRY_KAPPA = 1e2
#: Weight corrections at most per solve (each shrinks the error of an ℓ1 row by ≈ 1/KAPPA).
MAX_CORRECTIONS = 10
#: DAQP's sense flags.
_ACTIVE, _LOWER, _SOFT = 1, 2, 8
#: Warm start problems without soft rows from the previous step's shifted working set.
WARM_START = True


@dataclass(frozen=True)
class QPSolution:
    """The constrained plan of one step.

    Attributes
    ----------
    U : ndarray, shape (N nu,)
    J : float
        ‖R₁U − c₁‖² + ‖c_z‖² + the soft penalties (eq. 13 plus penalties).
    infeasible : bool
        The hard rows could not all be met: this is the plan of the fallback rows.
    active : ndarray of bool, shape (N, m)
        Rows in DAQP's final working set: at a bound, or (soft) beyond it.
    iterations : int
        DAQP iterations, weight corrections and fallback included (0: the unconstrained plan).
    """

    U: np.ndarray
    J: float
    infeasible: bool
    active: np.ndarray
    iterations: int


def condensed_rows(
    A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, u_prev: np.ndarray, rows: StageRows, N: int
) -> tuple[np.ndarray, np.ndarray]:
    """The rows of all N stages as ``r = G U + g`` (module docstring).

    Returns
    -------
    G : ndarray, shape (N m, N nu)
    g : ndarray, shape (N m,)
    """
    m, nu = rows.m, B.shape[1]
    return _fill_rows(A, B, x_hat, u_prev, rows, toeplitz_index(N, m, nu, base=1),
                      np.empty(((N + 1) * m, A.shape[0])), np.empty((N * m, N * nu)))  # fmt: skip


def _fill_rows(A, B, x_hat, u_prev, rows: StageRows, idx, P, G) -> tuple[np.ndarray, np.ndarray]:
    """:func:`condensed_rows` into the buffers P ((N+1) m, n) and G, with the gather index."""
    m = rows.m
    N = P.shape[0] // m - 1
    output_powers(A, rows.E_x, N, P)  # E_x A^j, j = 0 … N
    K = P[:-m] @ B  # E_x A^j B, j = 0 … N−1: block j below the diagonal
    K[:m] += rows.E_u  # u_j enters stage j directly
    if N > 1:
        K[m : 2 * m] += rows.E_p  # u_{j−1} enters stage j
    np.take(np.concatenate([[0.0], K.ravel()]), idx, out=G)
    g = P[m:] @ x_hat  # E_x A^{j+1} x̂
    g[:m] += rows.E_p @ u_prev  # u_{−1} = u_prev
    return G, g


class CondensedQP:
    """The constrained condensed QP of a run: buffers, DAQP's workspace and the warm start.

    Parameters
    ----------
    rows : StageRows
        The constraint rows of one stage (at least one row).
    N : int
        Horizon.
    n, nu : int
        Numbers of states and inputs.
    """

    def __init__(self, rows: StageRows, N: int, n: int, nu: int) -> None:
        self.rows, self.N = rows, N
        m = rows.m
        self._idx = toeplitz_index(N, m, nu, base=1)
        self._P = np.empty(((N + 1) * m, n))
        self._G = np.empty((N * m, N * nu))
        self._H = 2.0 * np.eye(N * nu)  # ‖V‖² = ½ Vᵀ (2I) V
        self._f = np.zeros(N * nu)
        self._problem = _Penalties.of(rows, N)
        self._fallback = _Penalties.of(rows.fallback(), N)
        self._warm = np.zeros(N * m, dtype=np.int32)  # active/lower flags of the last plan
        self._hard = np.tile(rows.hard, N)
        # one DAQP workspace for the problem and one for its fallback, each set up at its first
        # use with its own sense flags (a workspace set up without soft rows has no room for
        # their weights), with the arrays it reads in place kept alive beside it
        self._models: dict[bool, tuple[daqp.Model, list[np.ndarray]]] = {}

    def rows_of(
        self, A: np.ndarray, B: np.ndarray, x_hat: np.ndarray, u_prev: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(G, g)`` of :func:`condensed_rows`, in this object's buffers (G is overwritten by
        the next call)."""
        return _fill_rows(A, B, x_hat, u_prev, self.rows, self._idx, self._P, self._G)

    def solve(
        self,
        R1: np.ndarray,
        c1: np.ndarray,
        U_free: np.ndarray,
        J_free: float,
        G: np.ndarray,
        g: np.ndarray,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> QPSolution:
        """The constrained plan from the QR factor.

        Parameters
        ----------
        R1 : ndarray, shape (N nu, N nu) or larger, Fortran order
            Its leading upper triangle is R₁ (what lies below it is not read).
        c1 : ndarray, shape (N nu,)
        U_free : ndarray, shape (N nu,)
            The unconstrained plan, R₁⁻¹ c₁.
        J_free : float
            ‖c_z‖², its cost.
        G, g : the rows r = G U + g (:meth:`rows_of`).
        lo, hi : ndarray, shape (N, m)
            The bounds of each stage (``rows.bounds(W)``, or tightened ones).
        """
        N, m = self.N, self.rows.m
        lo, hi = np.ravel(lo), np.ravel(hi)
        d = G @ U_free + g  # rows of the unconstrained plan
        if np.all((lo <= d) & (d <= hi)):
            self._warm[:] = 0
            return QPSolution(U_free, J_free, False, np.zeros((N, m), dtype=bool), 0)
        nU = U_free.size
        R = R1[:nU, :nU]
        M = blas.dtrsm(1.0, R, G.T, trans_a=1).T  # G R₁⁻¹ = (R₁⁻ᵀ Gᵀ)ᵀ (R's upper triangle)
        b_lo, b_hi = lo - d, hi - d
        x, lam, flag, its = self._daqp(M, b_lo, b_hi, self._problem)
        infeasible = flag == -1
        if infeasible:
            x, lam, flag, more = self._daqp(M, b_lo, b_hi, self._fallback)
            its += more
        if flag < -1:  # cycling or the iteration limit: once more, cold, at a softer stiffness
            penalties = self._fallback if infeasible else self._problem
            x, lam, flag, more = self._daqp(M, b_lo, b_hi, penalties, RETRY_KAPPA)
            its += more
        if flag < 0:
            raise RuntimeError(f"DAQP failed on the constrained MPC problem (exit flag {flag})")
        penalties = self._fallback if infeasible else self._problem
        s = _outside(M @ x, b_lo, b_hi)
        J = float(x @ x + J_free + penalties.cost(s))
        U, info = lapack.dtrtrs(R, x + c1, lower=0)  # R₁ U = V + c₁
        if info != 0:
            raise np.linalg.LinAlgError(f"R₁ is singular (dtrtrs info = {info})")
        active = lam != 0.0
        self._remember(active, lam < 0.0)
        return QPSolution(U, J, bool(infeasible), active.reshape(N, m), its)

    def _daqp(
        self,
        M: np.ndarray,
        b_lo: np.ndarray,
        b_hi: np.ndarray,
        pen: _Penalties,
        kappa: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, int, int]:
        """Solve with DAQP, correcting the soft rows' linear weights (module docstring):
        (x, λ, exit flag, iterations). ``kappa``: a stiffness other than :data:`KAPPA`, and a
        cold start."""
        warm = WARM_START and not pen.any_soft and kappa is None
        sense = pen.sense | self._warm if warm else pen.sense
        fallback = pen is self._fallback
        if fallback in self._models:
            model, keep = self._models[fallback]
            model.update(A=M, bupper=b_hi, blower=b_lo, sense=sense)
        else:
            model, keep = daqp.Model(), []
            model.setup(self._H, self._f, M, b_hi, b_lo, sense)
            model.settings = {"primal_tol": PRIMAL_TOL}
            self._models[fallback] = (model, keep)
        rho = pen.rho(M, KAPPA if kappa is None else kappa)
        w_lo = w_hi = pen.weight
        keep[:] = [M, b_hi, b_lo, sense, rho]  # DAQP reads these arrays in place
        its = 0
        for _ in range(MAX_CORRECTIONS + 1):
            if pen.any_soft:
                model.soft_weights(rho_l=rho, rho_u=rho, w_l=w_lo, w_u=w_hi)
                keep[5:] = [w_lo, w_hi]
            x, _, flag, info = model.solve()
            its += int(info["iterations"])
            if flag < 0 or not pen.any_soft:
                break
            r = M @ x
            w_hi_new, w_lo_new = pen.corrected(
                np.maximum(r - b_hi, 0.0), np.maximum(b_lo - r, 0.0), rho
            )
            if np.array_equal(w_hi_new, w_hi) and np.array_equal(w_lo_new, w_lo):
                break
            w_lo, w_hi = w_lo_new, w_hi_new
        return x, info["lam"], flag, its

    def _remember(self, active: np.ndarray, lower: np.ndarray) -> None:
        """Keep this plan's working set on the hard rows, shifted one stage on, for the next
        step's start."""
        m = self.rows.m
        active = active & self._hard
        flags = (active * _ACTIVE | (active & lower) * _LOWER).astype(np.int32)
        self._warm[:-m] = flags[m:]
        self._warm[-m:] = flags[-m:]


@dataclass(frozen=True)
class _Penalties:
    """The soft rows of all N stages as DAQP takes them (one entry per row)."""

    sense: np.ndarray  # int32, _SOFT on the soft rows
    weight: np.ndarray  # linear weight (0 on hard rows)
    quadratic: np.ndarray
    soft: np.ndarray  # bool

    @classmethod
    def of(cls, rows: StageRows, N: int) -> _Penalties:
        weight, quadratic = np.tile(rows.weight, N), np.tile(rows.quadratic, N)
        soft = weight > 0.0
        sense = np.where(soft, _SOFT, 0).astype(np.int32)
        return cls(sense, weight, quadratic, soft)

    @property
    def any_soft(self) -> bool:
        return bool(self.soft.any())

    def rho(self, M: np.ndarray, kappa: float) -> np.ndarray:
        """DAQP's ρ per row: 1/(2 quadratic), at most kappa ‖M_i‖² (1 on hard rows)."""
        rho = np.ones(self.soft.size)
        if self.any_soft:
            curv = np.einsum("ij,ij->i", M[self.soft], M[self.soft])
            curv = np.maximum(curv, 1e-16 * curv.max())  # rows that U does not move
            q = self.quadratic[self.soft]
            with np.errstate(divide="ignore"):
                exact = np.where(q > 0.0, 0.5 / q, np.inf)
            rho[self.soft] = np.minimum(exact, kappa * curv)
        return rho

    def corrected(self, s_hi: np.ndarray, s_lo: np.ndarray, rho: np.ndarray):
        """Linear weights under which DAQP's multiplier of a violated row is the exact one."""
        slope = np.where(self.soft, 2.0 * self.quadratic - 1.0 / rho, 0.0)
        return self.weight + s_hi * slope, self.weight + s_lo * slope

    def cost(self, s: np.ndarray) -> float:
        """Σ weight·s + quadratic·s² over the soft rows, s ≥ 0 the distances outside."""
        s = np.where(self.soft, s, 0.0)
        return float(self.weight @ s + self.quadratic @ (s * s))


def _outside(r: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Distance of each row value from its interval [lo, hi] (0 inside)."""
    return np.maximum(np.maximum(lo - r, r - hi), 0.0)
