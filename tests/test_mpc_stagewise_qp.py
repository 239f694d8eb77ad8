"""Tests of the constrained Riccati MPC (``RiccatiMPC`` with constraints, the stage-wise interior
point of ``ubfmpc.mpc.stagewise_qp``).

References:
- ``tests/qp_reference.py``: the stage-wise QP written from the definitions and solved by
  Clarabel. It is called on the same problem with the cost scaled so that the stage Hessian's
  input block is O(1) (weights × k, soft weights × k², the same minimiser): at the robot's
  scale (J ≈ 1e-2, inputs ≈ 1e-2) Clarabel's absolute gap tolerance otherwise leaves the first
  move ≈ 5e-8 off. Even so its first move is 1.5–2.5e-8 off on two hard problems here (an exact
  active-set solution confirms ours to 1e-16 on one): for hard problems that disagree, DAQP
  (dual active set, on the condensed problem) is the reference, as the issue allows;
- eq. 13 along the simulated plan and the rows' own ``values``/``violation`` (feasibility);
- the unconstrained Riccati solver of e17211b, by a digest of its plans (no constraints).

Bounds are chosen from the unconstrained plan (a quantile of its inputs, rates, outputs or
states) so that a fraction of the rows binds. Agreement: the first move within 1e-8 of the
largest |u| of the reference plan, hard rows of the plan kept to 1e-9 of their bounds' scale.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest

from qp_reference import reference_plan
from test_mpc import random_settings, random_system, robot_like_system
from ubfmpc.discretize import zoh
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import MPCSettings, RiccatiMPC, make_mpc, prediction_matrices, stacked_system
from ubfmpc.mpc.constraints import (
    InputBox,
    InputRate,
    OutputBound,
    Soft,
    StageRows,
    StateBound,
    stage_rows,
)
from ubfmpc.mpc.stagewise_qp import StagewiseQP
from ubfmpc.plants.pkm4rrr import PKM

REL = 1e-8  # the first move against the reference, relative to max |U|
KEPT = 1e-9  # hard rows of the plan, relative to max(1, |bound|)
KINDS = ("input", "input_rate", "output", "state", "all")


def scaled_reference(A, B, C, s: MPCSettings, x_hat, W, u_prev, rows: StageRows):
    """``reference_plan`` of the same problem with the cost scaled to a unit input Hessian."""
    CB = C @ B
    D_u = np.vstack([s.q_yw[:, None] * CB, s.q_dy[:, None] * CB, np.diag(s.q_u)])
    k = 1.0 / np.sqrt(np.max(np.sum(D_u**2, axis=0)))
    scaled = dataclasses.replace(s, q_yw=s.q_yw * k, q_dy=s.q_dy * k, q_u=s.q_u * k)
    rows_k = dataclasses.replace(rows, weight=rows.weight * k * k, quadratic=rows.quadratic * k * k)
    U, J, status = reference_plan(A, B, C, scaled, x_hat, W, u_prev, rows=rows_k)
    return U, J / (k * k), status


def affine_rows(A, B, rows: StageRows, N: int, x_hat, u_prev):
    """(M, g0): the rows of all stages as M U + g0 (N m values), from x_{j+1} = A^{j+1} x̂ +
    Σ_{i ≤ j} A^{j−i} B u_i."""
    nu, m = B.shape[1], rows.m
    M, g0 = np.zeros((N * m, N * nu)), np.zeros(N * m)
    blocks: list[np.ndarray] = []
    x = x_hat
    for j in range(N):
        blocks = [A @ blk for blk in blocks] + [B]
        x = A @ x
        r = slice(j * m, (j + 1) * m)
        M[r, : (j + 1) * nu] = rows.E_x @ np.hstack(blocks)
        M[r, j * nu : (j + 1) * nu] += rows.E_u
        g0[r] = rows.E_x @ x
        if j:
            M[r, (j - 1) * nu : j * nu] += rows.E_p
        else:
            g0[r] += rows.E_p @ u_prev
    return M, g0


def daqp_plan(A, B, C, s: MPCSettings, x_hat, W, u_prev, rows: StageRows):
    """The hard problem condensed (½ UᵀHU + fᵀU, H = 2 𝒜ᵀ𝒜 of eq. 24, the rows as M U + g0)
    and solved by DAQP, a dual active-set method: the exact solution of its final active set."""
    import daqp

    N = s.horizon
    A_st, b = stacked_system(prediction_matrices(A, B, C, N), s, x_hat, W)
    M, g0 = affine_rows(A, B, rows, N, x_hat, u_prev)
    lo, hi = rows.bounds(W)
    upper = np.minimum(hi.ravel() - g0, 1e30)
    lower = np.maximum(lo.ravel() - g0, -1e30)
    H = np.ascontiguousarray(2.0 * A_st.T @ A_st)
    U, _, flag, _ = daqp.solve(H, -2.0 * A_st.T @ b, np.ascontiguousarray(M), upper, lower,
                               np.zeros(upper.size, dtype=np.int32), primal_tol=1e-12)  # fmt: skip
    assert flag == 1, f"DAQP exit flag {flag}"
    return np.asarray(U)


def simulate(A, B, x_hat, U):
    """States x_1 … x_N of the plan U (N, nu)."""
    X, x = [], x_hat
    for u in U:
        x = A @ x + B @ u
        X.append(x)
    return np.array(X)


def binding(A, B, C, s: MPCSettings, x_hat, W, u_prev, kind: str, fraction: float, soft):
    """The settings with constraints of ``kind`` that the unconstrained plan's largest values
    exceed (by ``fraction`` of their size)."""
    nu = B.shape[1]
    U = RiccatiMPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W).U.reshape(-1, nu)
    X = simulate(A, B, x_hat, U)
    Y = X @ C.T

    def below_max(v):  # an upper bound that the largest values of v (per column) exceed
        top, spread = v.max(axis=0), v.max(axis=0) - v.min(axis=0)
        return top - fraction * (np.abs(top) + spread)

    cons = []
    if kind in ("input", "all"):
        u_max = (1.0 - fraction) * np.abs(U).max(axis=0)
        cons.append(InputBox(-u_max, u_max, soft=soft))
    if kind in ("input_rate", "all"):
        rate = (1.0 - fraction) * np.abs(np.diff(np.vstack([u_prev, U]), axis=0)).max(axis=0)
        cons.append(InputRate(-rate, rate, soft=soft))
    if kind in ("output", "all"):
        cons.append(OutputBound(-np.inf, below_max(Y), soft=soft))
    if kind in ("state", "all"):
        cons.append(StateBound(below_max(-X) * -1.0, np.inf, soft=soft))
    return dataclasses.replace(s, constraints=tuple(cons))


def check_against_reference(A, B, C, s: MPCSettings, x_hat, W, u_prev):
    """The solver's step against the reference: first move, hard rows kept, J, and the
    infeasible flag when the reference finds the hard problem infeasible."""
    nu = B.shape[1]
    mpc = RiccatiMPC(s, C, nu)
    sol = mpc.solve(A, B, Estimate.point(x_hat), W, u_prev)
    rows = stage_rows(s.constraints, C, nu)
    U_ref, J_ref, status = scaled_reference(A, B, C, s, x_hat, W, u_prev, rows)
    if status == "PrimalInfeasible":
        assert sol.infeasible
        return sol
    assert status == "Solved"
    assert not sol.infeasible
    if np.all(rows.hard) and np.abs(sol.u - U_ref[:nu]).max() > REL * np.abs(U_ref).max():
        U_ref = daqp_plan(A, B, C, s, x_hat, W, u_prev, rows)  # Clarabel's last digits
    scale = np.abs(U_ref).max()
    assert np.abs(sol.u - U_ref[:nu]).max() <= REL * scale
    np.testing.assert_allclose(sol.J, J_ref, rtol=1e-7)
    lo, hi = rows.bounds(W)
    U = sol.U.reshape(-1, nu)
    values = rows.values(U, np.vstack([u_prev, U[:-1]]), simulate(A, B, x_hat, U))
    size = np.maximum(1.0, np.maximum(np.abs(np.where(np.isfinite(lo), lo, 0.0)),
                                      np.abs(np.where(np.isfinite(hi), hi, 0.0))))  # fmt: skip
    assert np.all(rows.violation(values, lo, hi)[:, rows.hard] <= KEPT * size[:, rows.hard])
    assert sol.iterations > 0 and sol.active.shape == (len(s.constraints),)
    return sol


# ---------------------------------------------------------------------------------------------
# exactness against the reference


@pytest.mark.parametrize("soft", [None, Soft(10.0)], ids=["hard", "soft"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("N", [1, 5, 20, 80])
@pytest.mark.parametrize("rho", [0.8, 1.05], ids=["stable", "unstable"])
def test_random_systems_match_the_reference(rho, N, kind, soft):
    rng = np.random.default_rng([N, KINDS.index(kind), int(100 * rho), soft is None])
    n, ny, nu = 4, 2, 2
    A, B, C = random_system(rng, n, ny, nu, rho)
    s0 = random_settings(rng, N, ny, nu, incf=bool(N % 2))
    x_hat, W = rng.standard_normal(n), rng.standard_normal((N, ny))
    U0 = RiccatiMPC(s0, C, nu).solve(A, B, Estimate.point(x_hat), W).U
    u_prev = 0.9 * U0[:nu]
    fraction = 0.05 if kind == "all" else rng.uniform(0.01, 0.4)
    s = binding(A, B, C, s0, x_hat, W, u_prev, kind, fraction, soft)
    check_against_reference(A, B, C, s, x_hat, W, u_prev)


def robot_models(count: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The PKM's discrete models (ZOH, Ts = 0.01 s) at states along a short move."""
    robot = PKM()
    states = [np.r_[0.01 * t, -0.01 * t, 0.02 * t, 0.05, -0.05, 0.1 * t]
              for t in np.linspace(0.0, 1.0, count)]  # fmt: skip
    return [zoh(*robot.linear_like(x), 0.01) for x in states]


ROBOT_MODELS = robot_models(3)


@pytest.mark.parametrize("soft", [None, Soft(1e3)], ids=["hard", "soft"])
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize("N", [10, 20, 40, 80])
def test_robot_models_match_the_reference(N, incf, kind, soft):
    """The robot's models, the paper's weights (Q_yw = I, Q_Δy = 3 I or 0, Q_u = 1e-2 I)."""
    rng = np.random.default_rng([N, int(incf), KINDS.index(kind), soft is None])
    A, B = ROBOT_MODELS[int(rng.integers(len(ROBOT_MODELS)))]
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    s0 = MPCSettings(N, np.ones(3), np.full(3, 3.0 if incf else 0.0), np.full(4, 1e-2))
    x_hat = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)])
    W = rng.uniform(-0.05, 0.05, (N, 3))
    U0 = RiccatiMPC(s0, C, 4).solve(A, B, Estimate.point(x_hat), W).U
    u_prev = 0.9 * U0[:4]
    fraction = 0.05 if kind == "all" else rng.uniform(0.2, 0.4)
    s = binding(A, B, C, s0, x_hat, W, u_prev, kind, fraction, soft)
    check_against_reference(A, B, C, s, x_hat, W, u_prev)


# ---------------------------------------------------------------------------------------------
# soft, infeasible, unconstrained


def test_a_large_soft_weight_reproduces_the_hard_solution():
    rng = np.random.default_rng(7)
    A, B, C = robot_like_system(rng)
    s0 = MPCSettings(20, np.ones(3), np.full(3, 3.0), np.full(4, 1e-2))
    x_hat = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)])
    W = rng.uniform(-0.05, 0.05, (20, 3))
    hard = binding(A, B, C, s0, x_hat, W, np.zeros(4), "output", 0.3, None)
    (bound,) = hard.constraints
    soft = dataclasses.replace(hard, constraints=(dataclasses.replace(bound, soft=Soft(1e8)),))
    a = RiccatiMPC(hard, C, 4).solve(A, B, Estimate.point(x_hat), W)
    b = RiccatiMPC(soft, C, 4).solve(A, B, Estimate.point(x_hat), W)
    assert a.active.all() and not a.infeasible
    assert np.abs(a.U - b.U).max() <= 1e-8 * np.abs(a.U).max()
    np.testing.assert_allclose(a.J, b.J, rtol=1e-9)


def test_an_infeasible_hard_problem_falls_back_and_keeps_the_input_box():
    """x_1 ≤ 0 from x̂ = [1, 0] cannot be met with |u| ≤ 1: the step solves the fallback."""
    A, B, C = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.eye(1, 2)
    box = InputBox(-1.0, 1.0)
    s = MPCSettings(8, np.ones(1), np.ones(1), np.full(1, 0.1), (box, StateBound(-np.inf, 0.0)))
    sol = RiccatiMPC(s, C, 1).solve(A, B, Estimate.point(np.array([1.0, 0.0])), np.zeros((8, 1)))
    assert sol.infeasible
    assert np.all(np.abs(sol.U) <= 1.0 + 1e-12)
    assert sol.U[0] < -0.99  # the fallback pushes x down as hard as the box lets it
    rows = stage_rows(s.constraints, C, 1)
    U_ref, _, status = reference_plan(A, B, C, s, np.array([1.0, 0.0]), np.zeros((8, 1)),
                                      rows=rows.fallback())  # fmt: skip
    assert status == "Solved"
    assert np.abs(sol.U - U_ref).max() <= REL * np.abs(U_ref).max()


def test_without_constraints_the_plans_are_those_of_e17211b():
    """A digest of U and J of the unconstrained Riccati solver, recorded with the code of
    e17211b (before the constrained path): bit-identical."""
    digest = hashlib.sha256()
    for N in (1, 10, 40):
        rng = np.random.default_rng([19, N])
        A, B, C = random_system(rng, 6, 3, 4, 1.05)
        s = random_settings(rng, N, 3, 4, True)
        x_hat, W = rng.standard_normal(6), rng.standard_normal((N, 3))
        sol = RiccatiMPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W)
        digest.update(sol.U.tobytes())
        digest.update(np.float64(sol.J).tobytes())
    assert digest.hexdigest() == "9bc1fc55c69a5066a17990a6008a3c63e5953afaea3ccab74dc1fc18f7a7adee"


def test_the_stage_bounds_are_taken_as_given():
    """``solve_constrained`` with bounds tighter at one stage than ``rows.bounds(W)``: the plan
    keeps those bounds (the next issue's tightening shifts them per stage)."""
    rng = np.random.default_rng(11)
    A, B, C = random_system(rng, 4, 2, 2, 0.9)
    s = dataclasses.replace(random_settings(rng, 6, 2, 2, True), constraints=(InputBox(-1.0, 1.0),))
    x_hat, W = 3.0 * rng.standard_normal(4), rng.standard_normal((6, 2))
    mpc = RiccatiMPC(s, C, 2)
    rows = stage_rows(s.constraints, C, 2)
    lo, hi = rows.bounds(W)
    lo[2], hi[2] = -0.1, 0.1
    sol = mpc.solve_constrained(A, B, x_hat, W, None, lo, hi)
    U_ref, _, _ = reference_plan(A, B, C, s, x_hat, W, lo=lo, hi=hi)
    assert np.abs(sol.U[4:6]).max() <= 0.1 + 1e-12
    assert np.abs(sol.U - U_ref).max() <= REL * np.abs(U_ref).max()


def test_the_iteration_cap_is_reported():
    rng = np.random.default_rng(5)
    A, B, C = random_system(rng, 4, 2, 2, 0.9)
    s = dataclasses.replace(
        random_settings(rng, 10, 2, 2, True), constraints=(InputBox(-0.1, 0.1),)
    )
    rows = stage_rows(s.constraints, C, 2)
    qp = StagewiseQP(C, 2, 10, s.q_yw, s.q_dy, s.q_u, np.zeros(0), rows)
    x_hat, W = 3.0 * rng.standard_normal(4), rng.standard_normal((10, 2))
    res = qp.solve(A, B, x_hat, W, np.zeros(2), *rows.bounds(W), max_iter=2)
    assert (res.status, res.iterations) == ("max_iterations", 2)
    assert qp.solve(A, B, x_hat, W, np.zeros(2), *rows.bounds(W)).status == "optimal"


def test_bounds_that_do_not_bind_return_the_unconstrained_plan():
    rng = np.random.default_rng(3)
    A, B, C = random_system(rng, 4, 2, 2, 0.9)
    s0 = random_settings(rng, 12, 2, 2, True)
    x_hat, W = rng.standard_normal(4), rng.standard_normal((12, 2))
    free = RiccatiMPC(s0, C, 2).solve(A, B, Estimate.point(x_hat), W)
    wide = 10.0 * np.abs(free.U).max()
    s = dataclasses.replace(s0, constraints=(InputBox(-wide, wide), InputRate(-wide, wide)))
    sol = RiccatiMPC(s, C, 2).solve(A, B, Estimate.point(x_hat), W)
    np.testing.assert_array_equal(sol.U, free.U)
    assert sol.J == free.J and sol.iterations == 0 and not sol.active.any()


@pytest.mark.slow
def test_the_riccati_and_qr_paths_agree_on_feasibility_along_a_robot_run():
    """A hard corridor and a torque box on the robot's Exp. I run, every step replayed through
    both solver paths: the same infeasible flag and the same first move at every step. The
    interior point's Farkas test took the minimum over the input box of Σ λ c(U) where the
    certificate needs the maximum, and called 50 of 1200 feasible steps infeasible."""
    import ubfmpc
    from ubfmpc.config.convert import loop_setup, mpc_settings

    cons = [
        {"kind": "input", "max": 0.075},
        {"kind": "output", "relative": True, "max": [1.5e-3, 1.5e-3, np.inf]},
    ]
    over = {"controller.constraints": cons, "controller.solver": "qr"}
    run = ubfmpc.run("configs/exp1.yaml", set=over, seed=0)
    cfg = ubfmpc.config_of("configs/exp1.yaml", over)
    setup, settings = loop_setup(cfg), mpc_settings(cfg)
    C, nu, N = setup.info.C, setup.info.nu, settings.horizon
    solvers = {
        name: make_mpc(dataclasses.replace(settings, solver=name), C, nu)
        for name in ("qr", "riccati")
    }
    res = run.result
    flags = {"qr": 0, "riccati": 0}
    for k in range(res.steps - 1):
        u_prev = np.zeros(nu) if k == 0 else res.u[k - 1]
        W = setup.reference.preview(k, N)
        sol = {
            name: mpc.solve(res.A[k], res.B[k], Estimate.point(res.x_hat[k]), W, u_prev)
            for name, mpc in solvers.items()
        }
        assert sol["qr"].infeasible == sol["riccati"].infeasible, k
        np.testing.assert_allclose(sol["riccati"].u, sol["qr"].u, rtol=0, atol=1e-6 * 0.075)
        for name in flags:
            flags[name] += sol[name].infeasible
    assert flags["qr"] > 0  # the run has infeasible steps to agree on
