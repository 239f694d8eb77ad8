"""Benchmark of one MPC step (n = 6, ny = 3, nu = 4, N = 10) against OSQP and numpy's lstsq.

Run: ``.venv/bin/python benchmarks/bench_mpc.py``. Not a test: it prints medians and ratios and
returns them from :func:`run`.

The system is the PKM-shaped double integrator A = [[I, Ts I], [0, I]], B = [[Ts²/2 g], [Ts g]]
with Ts = 0.01 and the paper's tuning (Q_yw = I, Q_Δy = 3 I, Q_u = 1e-2 I). A, B stay fixed while
x̂ and W move along a short trajectory, as in a closed loop, so OSQP's warm start helps it as much
as it would in practice and no run repeats the same problem.

What each time covers:
- ``prediction_matrices``: F, G, F_Δ, G_Δ (eq. 16, 18) as standalone arrays;
- ``MPC.solve``: the whole MPC step — rebuilding the prediction blocks inside ``[𝒜 | b]``, the
  QR, the triangular solve and the result object;
- OSQP: only ``update(q=…)`` and ``solve()`` on a problem set up once with P = 𝒜ᵀ𝒜 (in a real
  loop P changes with A, B every step, so this favours OSQP);
- OSQP closed-loop: what OSQP would cost in the loop, where A, B change every step: the
  prediction matrices, the stacked (𝒜, b), P = 𝒜ᵀ𝒜, q, ``update(Px=…, q=…)`` (refactorisation)
  and ``solve()`` — the same work ``MPC.solve`` does;
- lstsq: ``numpy.linalg.lstsq`` on the prebuilt stacked (𝒜, b) (favours lstsq the same way).

OSQP checks termination every 25 iterations by default, so a warm-started solve runs at least 25
iterations whatever the tolerance; the tight and default times are therefore close.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
import osqp
import scipy.sparse as sp

from ubfmpc.mpc import MPC, MPCSettings, prediction_matrices, stacked_system

TARGET_STEP_US = 60.0  # MPC step median [µs]
TARGET_OSQP_RATIO = 1.0 / 3.0  # MPC time / OSQP (warm, tight) time


def robot_like_problem(seed: int = 0, K: int = 64):
    """(A, B, C, settings, list of (x̂, W)) for K consecutive steps of a smooth trajectory."""
    rng = np.random.default_rng(seed)
    Ts, N = 0.01, 10
    g = rng.standard_normal((3, 4))
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    A = np.block([[I3, Ts * I3], [Z3, I3]])
    B = np.vstack([Ts**2 / 2 * g, Ts * g])
    C = np.hstack([I3, Z3])
    s = MPCSettings(horizon=N, q_yw=np.ones(3), q_dy=np.full(3, 3.0), q_u=np.full(4, 1e-2))
    t = Ts * np.arange(K + N + 1)
    w = 0.05 * np.column_stack([np.sin(t), np.cos(2 * t) - 1.0, 0.5 * np.sin(3 * t)])
    steps = []
    for k in range(K):
        x_hat = np.concatenate([w[k], (w[k + 1] - w[k]) / Ts]) + rng.uniform(-1e-3, 1e-3, 6)
        steps.append((x_hat, w[k + 1 : k + 1 + N].copy()))
    return A, B, C, s, steps


def median_us(fn: Callable[[int], object], reps: int, warmup: int = 200) -> float:
    """Median wall time of ``fn(i)`` in µs, after ``warmup`` calls, by ``time.perf_counter_ns``."""
    for i in range(warmup):
        fn(i)
    times = np.empty(reps)
    for i in range(reps):
        t0 = time.perf_counter_ns()
        fn(i)
        times[i] = time.perf_counter_ns() - t0
    return float(np.median(times)) / 1e3


def upper_csc(P: np.ndarray) -> sp.csc_matrix:
    """The full upper triangle of P as CSC, every entry stored (a pattern fixed for updates)."""
    n = P.shape[0]
    rows = np.concatenate([np.arange(c + 1) for c in range(n)])
    indptr = np.concatenate([[0], np.cumsum(np.arange(1, n + 1))])
    cols = np.repeat(np.arange(n), np.arange(1, n + 1))
    return sp.csc_matrix((P[rows, cols], rows, indptr), shape=(n, n))


def make_osqp(P: np.ndarray, q: np.ndarray, **tol) -> osqp.OSQP:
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


def run(reps: int = 5000, reps_osqp: int = 1000) -> dict[str, float | bool]:
    """Medians [µs] of the MPC step and its rivals on the same stacked problem, and the ratios."""
    A, B, C, s, steps = robot_like_problem()
    K = len(steps)
    mpc = MPC(s, C, B.shape[1])
    pm = prediction_matrices(A, B, C, s.horizon)
    stacked = [stacked_system(pm, s, x_hat, W) for x_hat, W in steps]
    A_st = stacked[0][0]
    P = A_st.T @ A_st
    qs = [-A_st.T @ b for _, b in stacked]

    def osqp_step(solver: osqp.OSQP) -> Callable[[int], object]:
        def step(i: int) -> object:
            solver.update(q=qs[i % K])
            return solver.solve()

        return step

    tight = make_osqp(P, qs[0], eps_abs=1e-8, eps_rel=1e-8, polishing=False)
    default = make_osqp(P, qs[0])
    loop = make_osqp(P, qs[0], eps_abs=1e-8, eps_rel=1e-8, polishing=False)
    iu = np.triu_indices_from(P)
    order = np.lexsort((iu[0], iu[1]))  # CSC order of the upper triangle: by column, then row
    iu_csc = (iu[0][order], iu[1][order])

    def osqp_closed_loop(i: int) -> object:
        pm_i = prediction_matrices(A, B, C, s.horizon)
        A_i, b_i = stacked_system(pm_i, s, *steps[i % K])
        P_i = A_i.T @ A_i
        loop.update(Px=P_i[iu_csc], q=-A_i.T @ b_i)
        return loop.solve()

    out: dict[str, float | bool] = {
        "prediction_matrices_us": median_us(lambda i: prediction_matrices(A, B, C, 10), reps),
        "mpc_solve_us": median_us(lambda i: mpc.solve(A, B, *steps[i % K]), reps),
        "osqp_tight_us": median_us(osqp_step(tight), reps_osqp),
        "osqp_default_us": median_us(osqp_step(default), reps_osqp),
        "osqp_closed_loop_us": median_us(osqp_closed_loop, reps_osqp),
        "lstsq_us": median_us(lambda i: np.linalg.lstsq(*stacked[i % K], rcond=None), reps),
    }

    # bounded extension: a bound that the unconstrained solution violates on this trajectory
    U_all = np.array([mpc.solve(A, B, *st).U for st in steps])
    u_max = 0.5 * np.abs(U_all).reshape(-1, 4).max(axis=0)
    bounded = MPC(MPCSettings(s.horizon, s.q_yw, s.q_dy, s.q_u, u_max=u_max), C, 4)
    out["mpc_bounded_us"] = median_us(lambda i: bounded.solve(A, B, *steps[i % K]), reps // 10)

    # the three solutions agree on the same problem
    i = K // 2
    U_mpc = mpc.solve(A, B, *steps[i]).U
    U_ls = np.linalg.lstsq(*stacked[i], rcond=None)[0]
    tight.update(q=qs[i])
    res = tight.solve()
    scale = np.abs(U_ls).max()
    out["max_rel_diff_lstsq"] = float(np.abs(U_mpc - U_ls).max() / scale)
    out["max_rel_diff_osqp_tight"] = float(np.abs(U_mpc - res.x).max() / scale)
    out["osqp_tight_iterations"] = float(res.info.iter)
    res_loop = osqp_closed_loop(i)
    out["max_rel_diff_osqp_closed_loop"] = float(np.abs(U_mpc - res_loop.x).max() / scale)
    out["solutions_agree"] = bool(
        out["max_rel_diff_lstsq"] < 1e-9
        and out["max_rel_diff_osqp_tight"] < 1e-4
        and out["max_rel_diff_osqp_closed_loop"] < 1e-4
    )

    out["ratio_mpc_osqp_tight"] = out["mpc_solve_us"] / out["osqp_tight_us"]
    out["ratio_mpc_osqp_closed_loop"] = out["mpc_solve_us"] / out["osqp_closed_loop_us"]
    out["ratio_mpc_osqp_default"] = out["mpc_solve_us"] / out["osqp_default_us"]
    out["ratio_mpc_lstsq"] = out["mpc_solve_us"] / out["lstsq_us"]
    out["target_step_met"] = out["mpc_solve_us"] <= TARGET_STEP_US
    out["target_osqp_met"] = out["ratio_mpc_osqp_tight"] <= TARGET_OSQP_RATIO
    return out


def main() -> None:
    r = run()
    print("MPC step, n = 6, ny = 3, nu = 4, N = 10 (InCF), medians:")
    for key in [
        "prediction_matrices_us",
        "mpc_solve_us",
        "mpc_bounded_us",
        "osqp_tight_us",
        "osqp_default_us",
        "osqp_closed_loop_us",
        "lstsq_us",
    ]:
        print(f"  {key:<24} {r[key]:9.1f} µs")
    print(f"  MPC / OSQP (eps 1e-8, warm)   {r['ratio_mpc_osqp_tight']:.3f}")
    print(f"  MPC / OSQP (default, warm)    {r['ratio_mpc_osqp_default']:.3f}")
    print(f"  MPC / OSQP closed-loop step   {r['ratio_mpc_osqp_closed_loop']:.3f}")
    print(f"  MPC / lstsq                   {r['ratio_mpc_lstsq']:.3f}")
    print(
        f"  agreement: |ΔU|/|U| lstsq {r['max_rel_diff_lstsq']:.1e}, "
        f"OSQP {r['max_rel_diff_osqp_tight']:.1e} ({r['osqp_tight_iterations']:.0f} iterations)"
    )
    print(
        f"targets: MPC ≤ {TARGET_STEP_US:.0f} µs: {'met' if r['target_step_met'] else 'MISSED'}; "
        f"MPC ≤ 1/3 OSQP: {'met' if r['target_osqp_met'] else 'MISSED'}; "
        f"solutions agree: {r['solutions_agree']}"
    )


if __name__ == "__main__":
    main()
