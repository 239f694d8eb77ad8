"""The constrained condensed step (``solver: qr`` with constraints) against DAQP's solve alone.

Run: ``PYTHONPATH=src .venv/bin/python benchmarks/bench_condensed_qp.py``. On the robot's models
along the path of ``configs/exp1.yaml`` (x̂ off the path by ≤ 1 mm), InCF, with torque limits
at the 75th percentile of the unconstrained plans' |u| and a soft tool-point corridor at the
75th percentile of |C x − w| (weight 1e2): per horizon N, the median time of one whole MPC step
(model matrices, QR, rows, QP, plan), of DAQP's ``daqp.solve`` alone on the same QP in U
(H = 2 R₁ᵀR₁ given, its own set-up included), DAQP's iterations and the rows active. With the
torque box alone, the step against BVLS (``scipy.optimize.lsq_linear``) on R₁ U ≈ c₁, the
solver the box had before. One BLAS thread. Not a test: prints a table.
"""

from __future__ import annotations

import dataclasses
import time

import daqp
import numpy as np
from scipy.optimize import lsq_linear
from threadpoolctl import threadpool_limits

from ubfmpc.config import load_config, mpc_settings, reference_of
from ubfmpc.discretize import zoh
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import MPC
from ubfmpc.mpc import condensed_qp as cq
from ubfmpc.mpc.condensed_qp import condensed_rows
from ubfmpc.mpc.constraints import InputBox, OutputBound, Soft, stage_rows
from ubfmpc.plants.pkm4rrr import PKM, PKMParams

STEPS = range(150, 750, 10)  # the path's fastest segments


def median_us(fn, reps: int = 5) -> float:
    """Median of ``reps`` timings of ``fn()`` in µs (after one warm-up call)."""
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter_ns()
        fn()
        t.append(time.perf_counter_ns() - t0)
    return float(np.median(t)) / 1e3


def simulate(A, B, x, U):
    """x_1 … x_N of the plan U from x."""
    X = []
    for u in U.reshape(-1, B.shape[1]):
        x = A @ x + B @ u
        X.append(x)
    return np.array(X)


def problems(N: int):
    cfg = load_config("configs/exp1.yaml")
    ref, robot = reference_of(cfg), PKM(PKMParams(**cfg.plant.params))
    rng = np.random.default_rng(N)
    s = dataclasses.replace(mpc_settings(cfg), horizon=N)
    C, out = robot.C, []
    for k in STEPS:
        x = np.r_[ref.w[k], ref.w_dot[k]]
        A, B = zoh(*robot.linear_like(x), cfg.sampling_period)
        out.append((A, B, x + rng.uniform(-1e-3, 1e-3, 6), ref.preview(k, N)))
    free = MPC(s, C, 4)
    U = np.array([free.solve(A, B, Estimate.point(xh), W).U for A, B, xh, W in out])
    dev = np.array(
        [np.abs(simulate(A, B, xh, Ui) @ C.T - W) for (A, B, xh, W), Ui in zip(out, U, strict=True)]
    )
    u_max = np.quantile(np.abs(U).reshape(-1, 4), 0.75, axis=0)
    corridor = np.quantile(dev.reshape(-1, 3), 0.75, axis=0)
    box = InputBox.symmetric(u_max)
    both = (box, OutputBound(-corridor, corridor, relative=True, soft=Soft(1e2)))
    return s, C, out, box, both


def daqp_alone(mpc: MPC, s, C, A, B, x_hat, W, u_prev):
    """DAQP on the same QP in U, H = 2 R₁ᵀR₁ given: (call, iterations)."""
    N = s.horizon
    mpc._fill(A, B, x_hat, W)
    qr, _, _, _ = mpc._geqrf(mpc._aug.copy(order="F"), lwork=mpc._lwork)
    nU = 4 * N
    R1, c1 = np.triu(qr[:nU, :nU]), qr[:nU, nU]
    rows = stage_rows(s.constraints, C, 4)
    G, g = condensed_rows(A, B, x_hat, u_prev, rows, N)
    lo, hi = (b.ravel() - g for b in rows.bounds(W))
    H, f = 2 * R1.T @ R1, -2 * R1.T @ c1
    soft = np.tile(rows.weight, N) > 0
    sense = np.where(soft, 8, 0).astype(np.intc)

    def call():
        return daqp.solve(H, f, G, hi, lo, sense, primal_tol=1e-12)

    return call, call()[3]["iterations"], (R1, c1, G, g, lo + g, hi + g)


def main() -> None:
    print(f"{'N':>3} {'case':>10} {'step µs':>9} {'DAQP µs':>9} {'ratio':>6} {'its':>5} "
          f"{'DAQP its':>8} {'active %':>8} {'BVLS µs':>8}")  # fmt: skip
    for N in (10, 20, 40):
        s, C, probs, box, both = problems(N)
        for name, cons in (("box", (box,)), ("box+corr", both)):
            sc = dataclasses.replace(s, constraints=cons)
            mpc = MPC(sc, C, 4)
            step_t, daqp_t, its, d_its, act, bvls_t = [], [], [], [], [], []
            u_prev = np.zeros(4)
            for A, B, x_hat, W in probs:
                est = Estimate.point(x_hat)
                sol = mpc.solve(A, B, est, W, u_prev)
                step_t.append(median_us(lambda A=A, B=B, e=est, W=W, m=mpc: m.solve(A, B, e, W)))
                its.append(sol.iterations)
                call, n_it, (R1, c1, G, g, lo, hi) = daqp_alone(mpc, sc, C, A, B, x_hat, W, u_prev)
                daqp_t.append(median_us(call))
                d_its.append(n_it)
                r = G @ sol.U + g
                act.append(
                    np.mean((np.abs(r - lo) < 1e-9) | (np.abs(r - hi) < 1e-9) | (r > hi) | (r < lo))
                )
                if name == "box":
                    b = (np.tile(-box.upper, N), np.tile(box.upper, N))
                    bvls_t.append(
                        median_us(
                            lambda R1=R1, c1=c1, b=b: lsq_linear(
                                R1, c1, bounds=b, method="bvls", tol=1e-12
                            )
                        )
                    )
            bv = f"{np.median(bvls_t):8.0f}" if bvls_t else f"{'':>8}"
            seq = []
            for warm in (True, False, True, False):  # the path in order, with the working set
                cq.WARM_START = warm
                m2, t0 = MPC(sc, C, 4), time.perf_counter_ns()
                seq.append(
                    sum(m2.solve(A, B, Estimate.point(xh), W).iterations for A, B, xh, W in probs)
                )
                seq.append((time.perf_counter_ns() - t0) / 1e3 / len(probs))
            seq = seq[4:]  # the second pass (the first warms up)
            cq.WARM_START = True
            print(f"    warm/cold along the path: iterations {seq[0]}/{seq[2]}, "
                  f"µs a step {seq[1]:.0f}/{seq[3]:.0f}")  # fmt: skip
            print(f"{N:3d} {name:>10} {np.median(step_t):9.0f} {np.median(daqp_t):9.0f} "
                  f"{np.median(step_t) / np.median(daqp_t):6.2f} {np.median(its):5.0f} "
                  f"{np.median(d_its):8.0f} {100 * np.mean(act):8.1f} {bv}")  # fmt: skip


if __name__ == "__main__":
    with threadpool_limits(1):
        main()
