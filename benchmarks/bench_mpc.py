"""One MPC step (n = 6, ny = 3, nu = 4, N = 10, InCF) against OSQP and numpy's lstsq.

Run: ``.venv/bin/python benchmarks/bench_mpc.py`` (or as part of ``make bench``). Not a test:
:func:`run` returns the figures, ``main`` prints them.

The problem is the PKM at the paper's settings (configs/exp1.yaml: Q_yw = I, Q_Δy = 3 I,
Q_u = 1e-2 I, N = 10), replayed from a real closed-loop run: step k uses the recorded
``A_k, B_k, x̂_k`` and the preview ``W_k``. Every solver sees the same stacked problem
``𝒜 U = b`` (eq. 24), ``min ½ UᵀPU + qᵀU`` with ``P = 𝒜ᵀ𝒜``, ``q = −𝒜ᵀb`` for OSQP.

What each time covers:

- ``mpc_step``: ``MPC.solve`` on the loop sequence — the whole MPC step: the prediction blocks
  (eq. 16, 18) inside ``[𝒜 | b]``, the QR, ``R₁U = c₁`` and the result object;
- ``prediction_matrices``: F, G, F_Δ, G_Δ as standalone arrays (part of the step's work);
- ``mpc_step_fixed_model``: ``MPC.solve`` with A, B frozen at one step (only x̂, W move);
- ``osqp_q_only``: OSQP, warm-started, on that frozen-model problem set up once: per step only
  ``update(q=…)`` and ``solve()`` (P never changes, so OSQP never refactorises — this is *not*
  what the closed loop needs and favours OSQP);
- ``osqp_loop``: OSQP, warm-started, as it would run in the closed loop where A, B change every
  step: the prediction matrices, the stacked (𝒜, b), P = 𝒜ᵀ𝒜, q, ``update(Px=…, q=…)``
  (a new KKT factorisation) and ``solve()`` — the same work ``MPC.solve`` does. **The target
  "MPC step ≤ 1/3 of OSQP warm-started" is judged against this one**;
- ``osqp_loop_solver_only``: only ``update(Px=…, q=…)`` and ``solve()`` with P, q precomputed
  (OSQP's own share of ``osqp_loop``);
- ``lstsq``: ``numpy.linalg.lstsq`` on the prebuilt stacked (𝒜, b) of the loop sequence.

OSQP runs with eps_abs = eps_rel = 1e-8 and no polishing, so its answer agrees with the QR's to
~1e-6; it checks termination every 25 iterations, so a warm-started solve runs ≥ 25 iterations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from bench_harness import Recording, Timing, median_time, record_closed_loop
from ubfmpc.config import mpc_settings
from ubfmpc.mpc import MPC, prediction_matrices, stacked_system
from ubfmpc.plants.pkm4rrr import C_OUT, N_ARMS


def upper_csc(P: np.ndarray) -> sp.csc_matrix:
    """The full upper triangle of P as CSC, every entry stored (a pattern fixed for updates)."""
    n = P.shape[0]
    rows = np.concatenate([np.arange(c + 1) for c in range(n)])
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
    cols = np.repeat(np.arange(n), np.arange(1, n + 1))
    return sp.csc_matrix((P[rows, cols], rows, indptr), shape=(n, n))


def upper_csc_index(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the upper triangle of an n × n matrix in CSC order (by column, then row)."""
    cols = np.repeat(np.arange(n), np.arange(1, n + 1))
    rows = np.concatenate([np.arange(c + 1) for c in range(n)])
    return rows, cols


def make_osqp(P: np.ndarray, q: np.ndarray, **tol: object) -> osqp.OSQP:
    """OSQP on min ½UᵀPU + qᵀU with a vacuous box (OSQP needs a constraint matrix), warm start."""
    n = q.size
    solver = osqp.OSQP()
    solver.setup(
        upper_csc(P),
        q,
        sp.identity(n, format="csc"),
        np.full(n, -np.inf),
        np.full(n, np.inf),
        warm_starting=True,
        verbose=False,
        max_iter=100_000,
        **tol,
    )
    return solver


@dataclass(frozen=True)
class MPCBench:
    """Timings of the MPC step and its rivals, the ratios of the medians, agreement checks."""

    timings: dict[str, Timing]
    ratios: dict[str, float]
    checks: dict[str, float | int | bool]


TIGHT = {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": False}


def run(
    rec: Recording | None = None, reps: int = 5000, reps_osqp: int = 1000, warmup: int = 200
) -> MPCBench:
    """Timings of the MPC step and its rivals on the same problems, their ratios, checks."""
    rec = rec if rec is not None else record_closed_loop()
    s = mpc_settings(rec.cfg)  # type: ignore[arg-type]
    N, K = s.horizon, rec.steps
    C = C_OUT
    mpc = MPC(s, C, N_ARMS)
    A, B, x_hat, W = rec.A, rec.B, rec.x_hat, rec.W
    k0 = K // 2  # the frozen model: a state in the middle of the trajectory
    A0, B0 = A[k0], B[k0]

    # the loop problems (A_k, B_k change) and the frozen-model problems (only x̂, W move)
    loop = [
        stacked_system(prediction_matrices(A[k], B[k], C, N), s, x_hat[k], W[k]) for k in range(K)
    ]
    pm0 = prediction_matrices(A0, B0, C, N)
    fixed = [stacked_system(pm0, s, x_hat[k], W[k]) for k in range(K)]
    nU = loop[0][0].shape[1]
    iu = upper_csc_index(nU)
    P0 = fixed[0][0].T @ fixed[0][0]
    q_fixed = [-A_st.T @ b for A_st, b in fixed]
    Px_loop = [(A_st.T @ A_st)[iu] for A_st, _ in loop]
    q_loop = [-A_st.T @ b for A_st, b in loop]

    solver_q = make_osqp(P0, q_fixed[0], **TIGHT)
    solver_loop = make_osqp(loop[0][0].T @ loop[0][0], q_loop[0], **TIGHT)
    solver_own = make_osqp(loop[0][0].T @ loop[0][0], q_loop[0], **TIGHT)

    def osqp_q_only(i: int) -> object:
        solver_q.update(q=q_fixed[i % K])
        return solver_q.solve(raise_error=True)

    def osqp_loop(i: int) -> object:
        k = i % K
        A_i, b_i = stacked_system(prediction_matrices(A[k], B[k], C, N), s, x_hat[k], W[k])
        P_i = A_i.T @ A_i
        solver_loop.update(Px=P_i[iu], q=-A_i.T @ b_i)
        return solver_loop.solve(raise_error=True)

    def osqp_loop_solver_only(i: int) -> object:
        k = i % K
        solver_own.update(Px=Px_loop[k], q=q_loop[k])
        return solver_own.solve(raise_error=True)

    def step(i: int) -> object:
        k = i % K
        return mpc.solve(A[k], B[k], x_hat[k], W[k])

    def step_fixed(i: int) -> object:
        k = i % K
        return mpc.solve(A0, B0, x_hat[k], W[k])

    def pred(i: int) -> object:
        k = i % K
        return prediction_matrices(A[k], B[k], C, N)

    def lstsq(i: int) -> object:
        return np.linalg.lstsq(*loop[i % K], rcond=None)

    t: dict[str, Timing] = {
        "mpc_step": median_time(step, reps, warmup),
        "prediction_matrices": median_time(pred, reps, warmup),
        "mpc_step_fixed_model": median_time(step_fixed, reps, warmup),
        "osqp_q_only": median_time(osqp_q_only, reps_osqp, warmup),
        "osqp_loop": median_time(osqp_loop, reps_osqp, warmup),
        "osqp_loop_solver_only": median_time(osqp_loop_solver_only, reps_osqp, warmup),
        "lstsq": median_time(lstsq, reps, warmup),
    }

    # the three solvers agree on the same problem (relative to the largest |U|)
    k = K // 3
    U_mpc = mpc.solve(A[k], B[k], x_hat[k], W[k]).U
    U_ls = np.linalg.lstsq(*loop[k], rcond=None)[0]
    res_loop = osqp_loop(k)
    res_q = osqp_q_only(k)
    U_fixed = mpc.solve(A0, B0, x_hat[k], W[k]).U
    scale = float(np.abs(U_ls).max())
    checks: dict[str, float | int | bool] = {
        "max_rel_diff_lstsq": float(np.abs(U_mpc - U_ls).max() / scale),
        "max_rel_diff_osqp_loop": float(np.abs(U_mpc - res_loop.x).max() / scale),  # type: ignore[attr-defined]
        "max_rel_diff_osqp_q_only": float(np.abs(U_fixed - res_q.x).max() / scale),  # type: ignore[attr-defined]
        "osqp_loop_iterations": int(res_loop.info.iter),  # type: ignore[attr-defined]
        "osqp_q_only_iterations": int(res_q.info.iter),  # type: ignore[attr-defined]
    }
    checks["solutions_agree"] = bool(
        checks["max_rel_diff_lstsq"] < 1e-8
        and checks["max_rel_diff_osqp_loop"] < 1e-4
        and checks["max_rel_diff_osqp_q_only"] < 1e-4
    )
    m = t["mpc_step"].median_s
    ratios = {
        "mpc_over_osqp_loop": m / t["osqp_loop"].median_s,
        "mpc_over_osqp_loop_solver_only": m / t["osqp_loop_solver_only"].median_s,
        "mpc_fixed_over_osqp_q_only": t["mpc_step_fixed_model"].median_s
        / t["osqp_q_only"].median_s,
        "mpc_over_lstsq": m / t["lstsq"].median_s,
    }
    return MPCBench(timings=t, ratios=ratios, checks=checks)


def main() -> None:
    r = run()
    t = r.timings
    print("MPC step on the PKM (exp1, N = 10, InCF), medians:")
    for name, tm in t.items():
        print(f"  {name:<24} {tm.median_us:9.1f} µs   (p90 {tm.p90_s * 1e6:.1f})")
    for name, v in r.ratios.items():
        print(f"  {name:<32} {v:.3f}")
    print(f"  checks: {r.checks}")


if __name__ == "__main__":
    main()
