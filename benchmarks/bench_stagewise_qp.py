"""The constrained Riccati step (stage-wise interior point) on the robot, against DAQP.

Run: ``.venv/bin/python benchmarks/bench_stagewise_qp.py`` (not part of ``make bench`` yet).

The problems: configs/exp1.yaml replayed (the recorded A_k, B_k, x̂_k of a block of
``STEPS`` consecutive steps from K/3 on, the robot moving), at N ∈ ``HORIZONS`` with the
paper's weights, and constraints that bind: a hard torque box at the ``QUANTILE`` of the
unconstrained plans' |u| (per input, over the block), and a soft corridor |C x − w| ≤ the same
quantile of the plans' tracking error (x and y, weight 1e4). Per N it prints:

- ``riccati``: ``RiccatiMPC.solve`` (the whole controller step), median µs, the share of the
  rows active in the plans, and the interior point's iterations (mean / max);
- ``warm``: the same problems solved by ``StagewiseQP.solve`` from the previous step's plan
  shifted by one stage (iterations mean / max, median µs), against ``cold`` from zero;
- ``box only``: the torque box alone (hard), ``RiccatiMPC.solve`` and ``daqp.solve`` alone on
  the condensed problem (H = 2 𝒜ᵀ𝒜, f and the constraint matrix formed beforehand), median µs,
  and how far DAQP's first moves are from ours (DAQP's slacks for the soft corridor would need
  a zero Hessian block, which it does not take).
"""

from __future__ import annotations

import dataclasses

import daqp
import numpy as np

from bench_harness import median_time, record_closed_loop
from ubfmpc.config import mpc_settings, reference_of
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import InputBox, MPCSettings, RiccatiMPC, prediction_matrices, stacked_system
from ubfmpc.mpc.constraints import OutputBound, Soft, StageRows, stage_rows
from ubfmpc.mpc.stagewise_qp import StagewiseQP

HORIZONS = (10, 20, 40, 80)
STEPS = 64
QUANTILE = 0.8  # bounds at this quantile of the unconstrained plans: ≈ 20–40 % of rows bind


def constrained_settings(s: MPCSettings, C: np.ndarray, problems: list) -> MPCSettings:
    """The settings with a torque box and a soft corridor binding on the problems' plans."""
    free = RiccatiMPC(s, C, s.q_u.size)
    U, err = [], []
    for A, B, x_hat, W in problems:
        sol = free.solve(A, B, Estimate.point(x_hat), W)
        Uk = sol.U.reshape(-1, s.q_u.size)
        x, Y = x_hat, []
        for u in Uk:
            x = A @ x + B @ u
            Y.append(C @ x)
        U.append(np.abs(Uk))
        err.append(np.abs(np.array(Y) - W))
    u_max = np.quantile(np.concatenate(U), QUANTILE, axis=0)
    e_max = np.quantile(np.concatenate(err), QUANTILE, axis=0)
    e_max[2:] = np.inf  # ψ open
    corridor = OutputBound(-e_max, e_max, relative=True, soft=Soft(1e4))
    return dataclasses.replace(s, constraints=(InputBox(-u_max, u_max), corridor))


def condensed(A, B, C, s: MPCSettings, rows: StageRows, x_hat, W, u_prev):
    """DAQP's data: ½ vᵀHv + fᵀv, blower ≤ M v ≤ bupper, v = [U; slacks of the soft rows]."""
    N, nu, n = s.horizon, B.shape[1], A.shape[0]
    A_st, b = stacked_system(prediction_matrices(A, B, C, N), s, x_hat, W)
    Phi, free = np.zeros((N * n, N * nu)), np.zeros(N * n)  # x_{j+1} = Phi_j U + free_j
    x, blocks = x_hat, []
    for j in range(N):
        x = A @ x
        free[j * n : (j + 1) * n] = x
        blocks = [A @ blk for blk in blocks] + [B]
        for i, blk in enumerate(blocks):
            Phi[j * n : (j + 1) * n, i * nu : (i + 1) * nu] = blk
    lo, hi = rows.bounds(W)
    m = rows.m
    soft = list(np.flatnonzero(rows.weight > 0))
    nv = N * nu + N * len(soft)
    lines, lows, highs = [], [], []  # lows ≤ lines · v ≤ highs
    for j in range(N):
        Mj = rows.E_x @ Phi[j * n : (j + 1) * n]  # (m, N nu)
        Mj[:, j * nu : (j + 1) * nu] += rows.E_u
        g0 = rows.E_x @ free[j * n : (j + 1) * n]
        if j:
            Mj[:, (j - 1) * nu : j * nu] += rows.E_p
        else:
            g0 = g0 + rows.E_p @ u_prev
        for r in range(m):
            row = np.zeros(nv)
            row[: N * nu] = Mj[r]
            if r not in soft:
                lines.append(row)
                lows.append(lo[j, r] - g0[r])
                highs.append(hi[j, r] - g0[r])
                continue
            col = N * nu + j * len(soft) + soft.index(r)
            for sign, bound in ((-1.0, hi[j, r]), (1.0, lo[j, r])):  # row ∓ s vs hi, lo
                if np.isfinite(bound):
                    line = row.copy()
                    line[col] = sign
                    lines.append(line)
                    lows.append(-np.inf if sign < 0 else bound - g0[r])
                    highs.append(bound - g0[r] if sign < 0 else np.inf)
    H = np.zeros((nv, nv))
    H[: N * nu, : N * nu] = 2.0 * A_st.T @ A_st
    f = np.concatenate([-2.0 * A_st.T @ b, np.tile(rows.weight[soft], N)])
    simple_lo = np.concatenate([np.full(N * nu, -np.inf), np.zeros(nv - N * nu)])  # s ≥ 0
    bupper = np.minimum(np.concatenate([np.full(nv, np.inf), highs]), 1e30)
    blower = np.maximum(np.concatenate([simple_lo, lows]), -1e30)
    return np.ascontiguousarray(H), f, np.ascontiguousarray(np.array(lines)), bupper, blower


def main() -> None:
    rec = record_closed_loop()
    cfg = rec.cfg
    ref = reference_of(cfg)
    plant = rec.result.plant
    C, nu = plant.C, plant.nu
    k0 = rec.steps // 3
    steps = range(k0, k0 + STEPS)
    for N in HORIZONS:
        s0 = dataclasses.replace(mpc_settings(cfg, plant.ny, nu), horizon=N)
        problems = [(rec.A[k], rec.B[k], rec.x_hat[k], ref.preview(k, N)) for k in steps]
        s = constrained_settings(s0, C, problems)
        mpc = RiccatiMPC(s, C, nu)
        u_prev = [rec.u[k - 1] for k in steps]
        sols = [mpc.solve(A, B, Estimate.point(x), W, up) for (A, B, x, W), up in
                zip(problems, u_prev, strict=True)]  # fmt: skip

        def step(i: int, mpc=mpc, problems=problems, u_prev=u_prev) -> object:
            A, B, x, W = problems[i % STEPS]
            return mpc.solve(A, B, Estimate.point(x), W, u_prev[i % STEPS])

        t = median_time(step, reps=2 * STEPS, warmup=4)
        its = np.array([sol.iterations for sol in sols])
        rows = mpc._rows
        qp = StagewiseQP(C, nu, N, s.q_yw, s.q_dy, s.q_u, rows)
        bounds = [rows.bounds(W) for *_, W in problems]
        res = [qp.solve(A, B, x, W, up, *bd) for (A, B, x, W), up, bd in
               zip(problems, u_prev, bounds, strict=True)]  # fmt: skip
        share = np.mean([r.active.mean() for r in res])
        warm_its, warm_U = [], None
        for (A, B, x, W), up, bd in zip(problems, u_prev, bounds, strict=True):
            U0 = None if warm_U is None else np.concatenate([warm_U[nu:], warm_U[-nu:]])
            r = qp.solve(A, B, x, W, up, *bd, U0=U0)
            warm_its.append(r.iterations)
            warm_U = r.U
        warm_prev = [None] + [r.U for r in res[:-1]]

        def warm(i: int, qp=qp, problems=problems, u_prev=u_prev, bounds=bounds,
                 warm_prev=warm_prev) -> object:  # fmt: skip
            j = i % STEPS
            A, B, x, W = problems[j]
            Up = warm_prev[j]
            U0 = None if Up is None else np.concatenate([Up[nu:], Up[-nu:]])
            return qp.solve(A, B, x, W, u_prev[j], *bounds[j], U0=U0)

        def cold(i: int, qp=qp, problems=problems, u_prev=u_prev, bounds=bounds) -> object:
            j = i % STEPS
            A, B, x, W = problems[j]
            return qp.solve(A, B, x, W, u_prev[j], *bounds[j])

        tw = median_time(warm, reps=2 * STEPS, warmup=4)
        tc = median_time(cold, reps=2 * STEPS, warmup=4)
        # DAQP on the hard torque box alone (its soft rows need slacks with no curvature), and
        # the Riccati step on the same problem
        s_box = dataclasses.replace(s, constraints=s.constraints[:1])
        rows_box = stage_rows(s_box.constraints, C, nu)
        mpc_box = RiccatiMPC(s_box, C, nu)
        data = [condensed(A, B, C, s_box, rows_box, x, W, up) for (A, B, x, W), up in
                zip(problems, u_prev, strict=True)]  # fmt: skip
        sense = [np.zeros(d[3].size, dtype=np.int32) for d in data]
        first = [daqp.solve(*d, sense[j])[0][:nu] for j, d in enumerate(data)]
        box_sols = [mpc_box.solve(A, B, Estimate.point(x), W, up) for (A, B, x, W), up in
                    zip(problems, u_prev, strict=True)]  # fmt: skip
        gap = max(np.abs(f - sol.u).max() for f, sol in zip(first, box_sols, strict=True))
        scale = max(np.abs(sol.U).max() for sol in box_sols)

        def dq(i: int, data=data, sense=sense) -> object:
            j = i % STEPS
            return daqp.solve(*data[j], sense[j])

        def box(i: int, mpc=mpc_box, problems=problems, u_prev=u_prev) -> object:
            A, B, x, W = problems[i % STEPS]
            return mpc.solve(A, B, Estimate.point(x), W, u_prev[i % STEPS])

        td = median_time(dq, reps=2 * STEPS, warmup=4)
        tb = median_time(box, reps=2 * STEPS, warmup=4)
        box_its = [sol.iterations for sol in box_sols]
        print(
            f"N={N:3d} riccati {t.median_us:8.1f} µs  active {100 * share:4.1f} %  iterations "
            f"{its.mean():5.1f} / {its.max():3d}  | cold {tc.median_us:8.1f} µs "
            f"{np.mean([r.iterations for r in res]):5.1f} / {max(r.iterations for r in res):3d}"
            f"  warm {tw.median_us:8.1f} µs {np.mean(warm_its):5.1f} / {max(warm_its):3d}"
            f"  || box only: riccati {tb.median_us:8.1f} µs {np.mean(box_its):5.1f} / "
            f"{max(box_its):3d}, daqp {td.median_us:8.1f} µs (first moves within {gap / scale:.1e})"
        )


if __name__ == "__main__":
    main()
