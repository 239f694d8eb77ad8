"""One MPC step (n = 6, ny = 3, nu = 4, InCF) against OSQP, DAQP and numpy's lstsq.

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

The horizon sweep (N ∈ ``HORIZONS``, the same PKM tuning) times, on a block of ``SWEEP_STEPS``
consecutive recorded steps (from K/3 on, the robot moving) with the previews w_{k+1…k+N}:

- ``mpc_qr_n{N}`` and ``mpc_riccati_n{N}``: ``solve`` of each solver (:func:`ubfmpc.mpc.make_mpc`
  with ``solver`` set), the controller step from (A_k, B_k, x̂_k, W_k) to the first move;
- ``osqp_loop_n{N}``: OSQP warm-started as in the loop (as ``osqp_loop`` above);
- ``daqp_n{N}``: ``daqp.solve`` alone on ``min ½ UᵀHU + fᵀU`` (no constraints) with
  H = 𝒜ᵀ𝒜, f = −𝒜ᵀb formed beforehand, the strongest dense peer (it factorises H each call).

Repetitions and warm-up of the O(N³) solvers (QR, OSQP, DAQP) shrink as 10/N above N = 10, so
they finish at N = 80; the Riccati keeps the full counts (a longer sample is steadier under load).
Everything here runs with one BLAS thread (``threadpoolctl``) when that package is installed.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from importlib.metadata import version

import daqp
import numpy as np
import osqp
import scipy.sparse as sp

from bench_harness import Recording, Timing, median_time, record_closed_loop
from ubfmpc.config import mpc_settings, reference_of
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import (
    MPC,
    MPCSettings,
    MPCSolver,
    make_mpc,
    prediction_matrices,
    solver_for,
    stacked_system,
)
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


Problem = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # A_k, B_k, x̂_k, W_k
Checks = dict[str, float | int | bool | str]

HORIZONS = (5, 10, 20, 40, 80)
SWEEP_STEPS = 64  # consecutive recorded steps each horizon cycles through
MIN_REPS = 20
TIGHT = {"eps_abs": 1e-8, "eps_rel": 1e-8, "polishing": False}


@dataclass(frozen=True)
class MPCBench:
    """Timings of the MPC step and its rivals, the ratios of the medians, agreement checks.

    ``horizons`` holds the figures of the horizon sweep in SI units (s, ratios), keyed as the
    rows of ``HORIZON_ROWS``.
    """

    timings: dict[str, Timing]
    ratios: dict[str, float]
    checks: Checks
    horizons: dict[str, float]


def single_blas_thread() -> contextlib.AbstractContextManager[object]:
    """Limit BLAS to one thread (threadpoolctl); a no-op when threadpoolctl is not installed."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def stacked(s: MPCSettings, C: np.ndarray, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """(𝒜, b) of eq. 24 for one recorded step."""
    A, B, x_hat, W = problem
    return stacked_system(prediction_matrices(A, B, C, s.horizon), s, x_hat, W)


def solve_on(mpc: MPCSolver, problems: Sequence[Problem]) -> Callable[[int], object]:
    """``fn(i)``: the controller step ``mpc.solve`` on problem i (cyclic), the estimates built
    outside the timed call."""
    ready = [(A, B, Estimate.point(x_hat), W) for A, B, x_hat, W in problems]

    def step(i: int) -> object:
        return mpc.solve(*ready[i % len(ready)])

    return step


def osqp_in_the_loop(
    s: MPCSettings, C: np.ndarray, problems: Sequence[Problem]
) -> Callable[[int], object]:
    """``fn(i)``: OSQP, warm-started, on problem i (cyclic) as the closed loop would run it.

    Per call: the prediction matrices, the stacked (𝒜, b), P = 𝒜ᵀ𝒜, q = −𝒜ᵀb,
    ``update(Px=…, q=…)`` (a new KKT factorisation) and ``solve()``.
    """
    A0, b0 = stacked(s, C, problems[0])
    solver = make_osqp(A0.T @ A0, -A0.T @ b0, **TIGHT)
    iu = upper_csc_index(A0.shape[1])

    def step(i: int) -> object:
        A_i, b_i = stacked(s, C, problems[i % len(problems)])
        P_i = A_i.T @ A_i
        solver.update(Px=P_i[iu], q=-A_i.T @ b_i)
        return solver.solve(raise_error=True)

    return step


def daqp_on(s: MPCSettings, C: np.ndarray, problems: Sequence[Problem]) -> Callable[[int], tuple]:
    """``fn(i)``: ``daqp.solve`` alone on problem i (cyclic); H = 𝒜ᵀ𝒜, f = −𝒜ᵀb formed here.

    ``min ½ UᵀHU + fᵀU`` without constraints: an empty constraint matrix and empty bounds.
    """
    HF = [(A_st.T @ A_st, -A_st.T @ b) for A_st, b in (stacked(s, C, p) for p in problems)]
    nU = HF[0][1].size
    no_rows, no_bounds, sense = np.zeros((0, nU)), np.zeros(0), np.zeros(0, dtype=np.int32)

    def solve(i: int) -> tuple:
        H, f = HF[i % len(HF)]
        return daqp.solve(H, f, no_rows, no_bounds, no_bounds, sense)

    return solve


def run(
    rec: Recording | None = None, reps: int = 5000, reps_osqp: int = 1000, warmup: int = 200
) -> MPCBench:
    """Timings of the MPC step and its rivals on the same problems, their ratios, checks."""
    rec = rec if rec is not None else record_closed_loop()
    with single_blas_thread() as limited:
        timings, ratios, checks = _paper_horizon(rec, reps, reps_osqp, warmup)
        horizons, sweep_checks = _horizon_sweep(rec, reps, reps_osqp, warmup)
    checks["solutions_agree"] = bool(checks["solutions_agree"] and sweep_checks["horizons_agree"])
    checks.update(sweep_checks, blas_single_thread=limited is not None, daqp=version("daqp"))
    return MPCBench(timings=timings, ratios=ratios, checks=checks, horizons=horizons)


def _paper_horizon(
    rec: Recording, reps: int, reps_osqp: int, warmup: int
) -> tuple[dict[str, Timing], dict[str, float], Checks]:
    """The QR MPC step at the paper's N against OSQP and lstsq (module docstring, first list)."""
    s = mpc_settings(rec.cfg)  # type: ignore[arg-type]
    N, K = s.horizon, rec.steps
    C = C_OUT
    mpc = MPC(s, C, N_ARMS)
    A, B, x_hat, W = rec.A, rec.B, rec.x_hat, rec.W
    k0 = K // 2  # the frozen model: a state in the middle of the trajectory
    A0, B0 = A[k0], B[k0]

    # the loop problems (A_k, B_k change) and the frozen-model problems (only x̂, W move)
    problems = [(A[k], B[k], x_hat[k], W[k]) for k in range(K)]
    loop = [stacked(s, C, p) for p in problems]
    pm0 = prediction_matrices(A0, B0, C, N)
    fixed = [stacked_system(pm0, s, x_hat[k], W[k]) for k in range(K)]
    nU = loop[0][0].shape[1]
    iu = upper_csc_index(nU)
    P0 = fixed[0][0].T @ fixed[0][0]
    q_fixed = [-A_st.T @ b for A_st, b in fixed]
    Px_loop = [(A_st.T @ A_st)[iu] for A_st, _ in loop]
    q_loop = [-A_st.T @ b for A_st, b in loop]

    solver_q = make_osqp(P0, q_fixed[0], **TIGHT)
    solver_own = make_osqp(loop[0][0].T @ loop[0][0], q_loop[0], **TIGHT)
    osqp_loop = osqp_in_the_loop(s, C, problems)

    def osqp_q_only(i: int) -> object:
        solver_q.update(q=q_fixed[i % K])
        return solver_q.solve(raise_error=True)

    def osqp_loop_solver_only(i: int) -> object:
        k = i % K
        solver_own.update(Px=Px_loop[k], q=q_loop[k])
        return solver_own.solve(raise_error=True)

    estimates = [Estimate.point(x) for x in x_hat[:K]]

    def step_fixed(i: int) -> object:
        k = i % K
        return mpc.solve(A0, B0, estimates[k], W[k])

    def pred(i: int) -> object:
        k = i % K
        return prediction_matrices(A[k], B[k], C, N)

    def lstsq(i: int) -> object:
        return np.linalg.lstsq(*loop[i % K], rcond=None)

    t: dict[str, Timing] = {
        "mpc_step": median_time(solve_on(mpc, problems), reps, warmup),
        "prediction_matrices": median_time(pred, reps, warmup),
        "mpc_step_fixed_model": median_time(step_fixed, reps, warmup),
        "osqp_q_only": median_time(osqp_q_only, reps_osqp, warmup),
        "osqp_loop": median_time(osqp_loop, reps_osqp, warmup),
        "osqp_loop_solver_only": median_time(osqp_loop_solver_only, reps_osqp, warmup),
        "lstsq": median_time(lstsq, reps, warmup),
    }

    # the three solvers agree on the same problem (relative to the largest |U|)
    k = K // 3
    U_mpc = solve_on(mpc, problems)(k).U  # type: ignore[attr-defined]
    U_ls = np.linalg.lstsq(*loop[k], rcond=None)[0]
    res_loop = osqp_loop(k)
    res_q = osqp_q_only(k)
    U_fixed = mpc.solve(A0, B0, estimates[k], W[k]).U
    scale = float(np.abs(U_ls).max())
    checks: Checks = {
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
    return t, ratios, checks


def _scaled(count: int, N: int) -> int:
    """Repetitions (or warm-up calls) at horizon N: ``count`` up to N = 10, then × 10/N."""
    return count if N <= 10 else max(MIN_REPS, count * 10 // N)


def _horizon_sweep(
    rec: Recording, reps: int, reps_osqp: int, warmup: int
) -> tuple[dict[str, float], Checks]:
    """Both MPC solvers, OSQP warm and DAQP at each N of ``HORIZONS`` (module docstring)."""
    s10 = mpc_settings(rec.cfg)  # type: ignore[arg-type]
    ref = reference_of(rec.cfg)  # type: ignore[arg-type]
    C = C_OUT
    k0 = rec.steps // 3
    steps = range(k0, min(rec.steps, k0 + SWEEP_STEPS))
    t: dict[str, Timing] = {}
    checks: Checks = {"sweep_steps": len(steps)}
    agree = True
    for N in HORIZONS:
        s = replace(s10, horizon=N)
        problems = [(rec.A[k], rec.B[k], rec.x_hat[k], ref.preview(k, N)) for k in steps]
        n_rep, n_warm, n_osqp = _scaled(reps, N), _scaled(warmup, N), _scaled(reps_osqp, N)
        solvers = {name: make_mpc(replace(s, solver=name), C, N_ARMS) for name in ("qr", "riccati")}
        t[f"mpc_qr_n{N}"] = median_time(solve_on(solvers["qr"], problems), n_rep, n_warm)
        t[f"mpc_riccati_n{N}"] = median_time(solve_on(solvers["riccati"], problems), reps, warmup)
        osqp_loop = osqp_in_the_loop(s, C, problems)
        t[f"osqp_loop_n{N}"] = median_time(osqp_loop, n_osqp, n_warm)
        daqp_solve = daqp_on(s, C, problems)
        t[f"daqp_n{N}"] = median_time(daqp_solve, n_osqp, n_warm)

        # every solver answers the same problem (relative to the largest |U| of the QR)
        i = len(problems) // 2
        U_qr = solve_on(solvers["qr"], problems)(i).U  # type: ignore[attr-defined]
        scale = float(np.abs(U_qr).max())
        x_daqp, _, exitflag, _ = daqp_solve(i)
        diffs = {
            "riccati": solve_on(solvers["riccati"], problems)(i).U - U_qr,  # type: ignore[attr-defined]
            "daqp": x_daqp - U_qr,
            "osqp_loop": osqp_loop(i).x - U_qr,  # type: ignore[attr-defined]
        }
        rel = {name: float(np.abs(d).max() / scale) for name, d in diffs.items()}
        checks.update({f"max_rel_diff_{name}_n{N}": v for name, v in rel.items()})
        checks[f"daqp_exitflag_n{N}"] = int(exitflag)
        checks[f"auto_solver_n{N}"] = solver_for(s)
        agree = agree and bool(
            rel["riccati"] < 1e-9
            and rel["daqp"] < 1e-6  # normal equations: rounding of cond(𝒜)²
            and rel["osqp_loop"] < 1e-4
            and exitflag == 1
        )
    checks["horizons_agree"] = agree

    def ratio(a: str, b: str) -> float:
        return t[a].median_s / t[b].median_s

    figures = {f"{k}_s": v.median_s for k, v in t.items()}
    for name in ("qr", "riccati"):
        figures[f"ratio_{name}_n40_over_n10"] = ratio(f"mpc_{name}_n40", f"mpc_{name}_n10")
    for N in HORIZONS:
        figures[f"ratio_riccati_osqp_n{N}"] = ratio(f"mpc_riccati_n{N}", f"osqp_loop_n{N}")
        figures[f"ratio_riccati_daqp_n{N}"] = ratio(f"mpc_riccati_n{N}", f"daqp_n{N}")
    return figures, checks


# --------------------------------------------------------------------------------------------
# rows of make bench's table for the sweep (the fields of bench.Row)

# Riccati ≤ ⅓ of OSQP warm at N = 10 and ≤ ½ at N = 40; ≤ 2× DAQP's solve at N = 10 and ≤ 1×
# for N ≥ 20; its time at N = 40 ≤ 6× its time at N = 10
OSQP_TARGETS = {10: 1 / 3, 40: 1 / 2}
DAQP_TARGETS = {10: 2.0, 20: 1.0, 40: 1.0, 80: 1.0}
GROWTH_TARGET = 6.0
# (The Riccati rows once carried "≤ its figure at 3e22056", absolute times recorded on another
# machine: they read as misses on this one although 3e22056's code, timed here beside HEAD's on
# 2026-12-20, was as fast (12.4 / 19.3 / 35.2 against 12.9 / 20.2 / 34.9 µs at N = 5 / 10 / 20).
# A regression check needs its baseline timed in the same run, so those rows have no target.)


def _auto_solver(N: int) -> str:
    """The solver ``solver="auto"`` picks at horizon N without bounds (as for exp1)."""
    none = np.zeros(0)
    return solver_for(MPCSettings(horizon=N, q_yw=none, q_dy=none, q_u=none))


def _row(label: str, key: str, unit: str, target: float | None = None, note: str = "") -> dict:
    """One row as the fields of ``bench.Row``; a target is an upper bound."""
    op = None if target is None else "<="
    return dict(
        section="mpc horizon", label=label, key=key, unit=unit, op=op, target=target, note=note
    )


def _horizon_rows(N: int) -> tuple[dict, ...]:
    """The rows of one horizon: both MPC solvers, OSQP, DAQP and the Riccati's ratios."""
    solvers = {"qr": "condensed QR", "riccati": "square-root Riccati"}
    auto = _auto_solver(N)
    return (
        *(
            _row(
                f"N = {N}: MPC step, {label}",
                f"mpc_{name}_n{N}_s",
                "µs",
                None,
                "auto picks it" if name == auto else "",
            )
            for name, label in solvers.items()
        ),
        _row(f"N = {N}: OSQP warm, new P each step", f"osqp_loop_n{N}_s", "µs"),
        _row(f"N = {N}: DAQP solve, H = 𝒜ᵀ𝒜 given", f"daqp_n{N}_s", "µs"),
        _row(f"N = {N}: Riccati / OSQP warm", f"ratio_riccati_osqp_n{N}", "x", OSQP_TARGETS.get(N)),
        _row(
            f"N = {N}: Riccati / DAQP solve", f"ratio_riccati_daqp_n{N}", "x", DAQP_TARGETS.get(N)
        ),
    )


HORIZON_ROWS: tuple[dict, ...] = (
    *(row for N in HORIZONS for row in _horizon_rows(N)),
    _row("Riccati N = 40 / N = 10", "ratio_riccati_n40_over_n10", "x", GROWTH_TARGET, "linear: 4"),
    _row("QR N = 40 / N = 10", "ratio_qr_n40_over_n10", "x", note="cubic: 64"),
)


def main() -> None:
    r = run()
    t = r.timings
    print("MPC step on the PKM (exp1, N = 10, InCF), medians:")
    for name, tm in t.items():
        print(f"  {name:<24} {tm.median_us:9.1f} µs   (p90 {tm.p90_s * 1e6:.1f})")
    for name, v in r.ratios.items():
        print(f"  {name:<32} {v:.3f}")
    print("Horizon sweep, medians [µs] and ratios:")
    for key, v in r.horizons.items():
        print(f"  {key:<32} {v * 1e6 if key.endswith('_s') else v:10.3f}")
    print(f"  checks: {r.checks}")


if __name__ == "__main__":
    main()
