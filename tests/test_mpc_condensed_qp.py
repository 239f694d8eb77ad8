"""Tests of the constrained condensed solver (``solver: qr``, ``ubfmpc.mpc.condensed_qp``).

References:
- ``qp_reference.reference_plan``: the stage-wise QP (U, X and slacks as variables) written from
  the definitions and solved by Clarabel at 1e-12 — nothing of ours but ``stage_rows``;
- the rows of a plan simulated stage by stage (``StageRows.values`` on x_{j+1} = A x_j + B u_j);
- the unconstrained solver itself, for the problems where no constraint binds.

Problems: random stable and mildly unstable LTI systems (spectral radius 0.8 and 1.05, N = 1 …
40) and the robot's models along its path (N = 10, 20, 40), InCF and StCF, each constraint
type alone and all together, hard and soft. Bounds come from the unconstrained plan, so that a
part of the rows binds (asserted), and from a second plan that meets them, so that the hard
problem is feasible by construction.

Agreement asked: the first move within 1e-8 of the reference's, relative to its largest |u|
(the issue's target; the reference itself is good to ≈ 1e-11), the plan's hard rows met to 1e-9.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import qp_reference
from helpers import robot_models
from qp_reference import reference_plan
from test_mpc import cost_by_simulation, random_settings, random_system
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import MPC, MPCSettings
from ubfmpc.mpc.condensed_qp import condensed_rows
from ubfmpc.mpc.constraints import (
    InputBox,
    InputRate,
    OutputBound,
    Soft,
    StateBound,
    stage_rows,
)

FIRST_MOVE = 1e-8  # first move, relative to the reference plan's largest |u|
HARD_ROWS = 1e-9  # violation of a hard row by the plan, in the row's units (× max(1, |bound|))
KINDS = ("input", "input_rate", "output", "corridor", "state")


def simulate(A, B, x_hat, U):
    """States x_1 … x_N of the plan U along x_{j+1} = A x_j + B u_j: (N, n)."""
    X, x = [], x_hat
    for u in U.reshape(-1, B.shape[1]):
        x = A @ x + B @ u
        X.append(x)
    return np.array(X)


def plan_rows(A, B, x_hat, u_prev, U, rows):
    """The rows of the plan U on every stage (N, m), stage by stage (no condensing)."""
    u = U.reshape(-1, B.shape[1])
    return rows.values(u, np.vstack([u_prev, u[:-1]]), simulate(A, B, x_hat, U))


def binding_constraints(A, B, C, s, x_hat, W, u_prev, kinds, soft, frac=0.25):
    """Constraints of ``kinds`` that the unconstrained plan violates on up to ``frac`` of its
    stages, and that a second plan (part of the way to holding u_prev) meets, so the hard
    problem is feasible. Soft ones get a weight below the hard problem's multipliers (≈ J / row
    size), so that their slacks open."""
    nu = B.shape[1]
    free_sol = MPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W)
    U0, J0 = free_sol.U, free_sol.J

    def values(U):
        u = U.reshape(-1, nu)
        X = simulate(A, B, x_hat, U)
        return {
            "input": u,
            "input_rate": np.diff(np.vstack([u_prev, u]), axis=0),
            "output": X @ C.T,
            "corridor": X @ C.T - W,
            "state": X,
        }

    free = values(U0)
    for alpha in (
        0.5,
        0.8,
        0.95,
        0.99,
        0.999,
    ):  # the safe plan, the nearer the free one the more binds
        safe = values(alpha * U0 + (1 - alpha) * np.tile(u_prev, s.horizon))
        out, binds = [], False
        for kind in kinds:
            v, f = free[kind], safe[kind]
            # between the safe plan's extreme and the free plan's quantile, strictly short of
            # the free plan's extreme (no bound exactly at the unconstrained optimum)
            v_lo, v_hi, f_lo, f_hi = v.min(axis=0), v.max(axis=0), f.min(axis=0), f.max(axis=0)
            q_lo, q_hi = np.quantile(v, frac, axis=0), np.quantile(v, 1 - frac, axis=0)
            lo = np.minimum(np.maximum(q_lo, v_lo + 0.1 * (f_lo - v_lo)), f_lo)
            hi = np.maximum(np.minimum(q_hi, v_hi - 0.1 * (v_hi - f_hi)), f_hi)
            binds |= bool(np.any(v < lo) or np.any(v > hi))
            size = float(np.abs(v).max()) or 1.0
            pen = Soft(weight=0.1 * max(J0, 1e-12) / size) if soft and kind != "input" else None
            if kind == "input":
                out.append(InputBox(lo, hi))
            elif kind == "input_rate":
                out.append(InputRate(lo, hi, soft=pen))
            elif kind == "state":
                out.append(StateBound(lo, hi, soft=pen))
            else:
                out.append(OutputBound(lo, hi, relative=kind == "corridor", soft=pen))
        if binds:
            return tuple(out)
    raise AssertionError("no bound between the safe and the free plan binds")


def reference_at(tol, *args):
    """``reference_plan(*args)``'s plan with Clarabel at ``tol`` instead of its 1e-12."""
    default, qp_reference.TOL = qp_reference.TOL, tol
    try:
        U, _, status = reference_plan(*args)
    finally:
        qp_reference.TOL = default
    assert status == "Solved"
    return U


def check_against_reference(A, B, C, s, x_hat, W, u_prev):
    """Our plan against the reference: first move, hard rows, cost; returns (ours, U_ref)."""
    nu = B.shape[1]
    sol = MPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W, u_prev)
    U_ref, _, status = reference_plan(A, B, C, s, x_hat, W, u_prev)
    assert status == "Solved"
    assert not sol.infeasible
    rows = stage_rows(s.constraints, C, nu)
    lo, hi = rows.bounds(W)
    tol = HARD_ROWS * np.maximum(1.0, np.abs(np.where(np.isfinite(lo), lo, hi)))
    r = plan_rows(A, B, x_hat, u_prev, sol.U, rows)
    assert np.all(rows.violation(r, lo, hi)[:, rows.hard] <= tol[:, rows.hard])

    def cost(U):  # eq. 13 by simulation, plus the soft penalties
        v = rows.violation(plan_rows(A, B, x_hat, u_prev, U, rows), lo, hi)
        return cost_by_simulation(A, B, C, s, x_hat, W, U) + float(
            np.sum(v * rows.weight + v * v * rows.quadratic)
        )

    J_ours, J_ref = cost(sol.U), cost(U_ref)
    assert pytest.approx(J_ours, rel=1e-12, abs=1e-18) == sol.J
    if np.abs(sol.u - U_ref[:nu]).max() > FIRST_MOVE * np.abs(U_ref).max():
        # the reference is the one off: a row of a large multiplier that u_0 barely moves (the
        # robot's first positions) left violated by ≈ 1e-15. Clarabel at 1e-14 moves onto our
        # plan, or where it stalls, our plan costs less than its
        U_ref, tight = reference_at(1e-14, A, B, C, s, x_hat, W, u_prev), U_ref
        if np.abs(sol.u - U_ref[:nu]).max() > FIRST_MOVE * np.abs(U_ref).max():
            assert J_ours <= min(J_ref, cost(U_ref)), (tight[:nu], U_ref[:nu], sol.u)
    assert sol.iterations > 0 and sol.active.any()  # constrained: the QP ran and binds
    return sol, U_ref


# ---------------------------------------------------------------------------------------------
# the condensed rows


@pytest.mark.parametrize("N", [1, 2, 7])
def test_condensed_rows_are_the_stage_rows_of_the_simulated_plan(N):
    rng = np.random.default_rng(N)
    n, ny, nu = 4, 2, 3
    A, B, C = random_system(rng, n, ny, nu, 1.05)
    cons = (InputBox(-1, 1), InputRate(-0.5, 0.5), OutputBound(-2, 2), StateBound(-3, 3))
    rows = stage_rows(cons, C, nu)
    x_hat, u_prev, U = rng.standard_normal(n), rng.standard_normal(nu), rng.standard_normal(N * nu)
    G, g = condensed_rows(A, B, x_hat, u_prev, rows, N)
    np.testing.assert_allclose(
        (G @ U + g).reshape(N, rows.m),
        plan_rows(A, B, x_hat, u_prev, U, rows),
        rtol=1e-12,
        atol=1e-12,
    )


# ---------------------------------------------------------------------------------------------
# exactness against the reference


@pytest.mark.parametrize("kinds", [(k,) for k in KINDS] + [KINDS], ids=[*KINDS, "all"])
@pytest.mark.parametrize("soft", [False, True], ids=["hard", "soft"])
@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize(("rho", "N"), [(0.8, 1), (1.05, 4), (0.8, 10), (1.05, 20), (1.05, 40)])
def test_random_systems_match_the_reference(rho, N, incf, soft, kinds):
    if soft and kinds == ("input",):
        pytest.skip("input boxes are hard here (the soft case is the other kinds)")
    rng = np.random.default_rng([N, int(100 * rho), int(incf), int(soft), len(kinds)])
    n, ny, nu = 4, 2, 3
    A, B, C = random_system(rng, n, ny, nu, rho)
    s = random_settings(rng, N, ny, nu, incf)
    x_hat, W, u_prev = rng.standard_normal(n), rng.standard_normal((N, ny)), rng.standard_normal(nu)
    s = dataclasses.replace(
        s, constraints=binding_constraints(A, B, C, s, x_hat, W, u_prev, kinds, soft)
    )
    check_against_reference(A, B, C, s, x_hat, W, u_prev)


def robot_settings(N: int, incf: bool) -> MPCSettings:
    """The paper's tuning at horizon N (Q_yw = I, Q_Δy = 3 I or 0, Q_u = 1e-2 I)."""
    return MPCSettings(
        horizon=N, q_yw=np.ones(3), q_dy=np.full(3, 3.0 if incf else 0.0), q_u=np.full(4, 1e-2)
    )


def robot_case(k: int, N: int, incf: bool, seed: int = 0):
    """(A, B, C, settings, x̂, W, u_prev) at step k of the path, x̂ off the path by ≤ 1 mm."""
    from ubfmpc.config import load_config, reference_of

    ((A, B, x),) = robot_models([k])
    ref = reference_of(load_config("configs/exp1.yaml"))
    rng = np.random.default_rng([k, N, seed])
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    s = robot_settings(N, incf)
    x_hat = x + rng.uniform(-1e-3, 1e-3, 6)
    W = ref.preview(k, N)
    U0 = MPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W).U
    return A, B, C, s, x_hat, W, U0[:4] + rng.uniform(-0.1, 0.1, 4)


@pytest.mark.parametrize("soft", [False, True], ids=["hard", "soft"])
@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize(("N", "k"), [(10, 120), (10, 640), (20, 300), (40, 120), (40, 900)])
def test_robot_models_match_the_reference(N, k, incf, soft):
    A, B, C, s, x_hat, W, u_prev = robot_case(k, N, incf)
    cons = binding_constraints(A, B, C, s, x_hat, W, u_prev, KINDS, soft)
    check_against_reference(A, B, C, dataclasses.replace(s, constraints=cons), x_hat, W, u_prev)


def test_a_corridor_on_the_euler_model_whose_first_positions_do_not_move():
    """Euler: B has zero position rows, so the output rows of stage 1 do not depend on U (zero
    rows of G); a soft corridor that x̂ already leaves must still be solved exactly."""
    ((A, B, x),) = robot_models([300], method="euler")
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    s = robot_settings(10, True)
    from ubfmpc.config import load_config, reference_of

    W = reference_of(load_config("configs/exp1.yaml")).preview(300, 10)
    x_hat = x + np.r_[2e-3, -2e-3, 0.0, 0.0, 0.0, 0.0]
    corridor = OutputBound(-1e-3, 1e-3, relative=True, soft=Soft(1e-4))
    s = dataclasses.replace(s, constraints=(InputBox(-3.0, 3.0), corridor))
    check_against_reference(A, B, C, s, x_hat, W, np.zeros(4))


# ---------------------------------------------------------------------------------------------
# soft, infeasible, unconstrained


@pytest.mark.parametrize(("N", "k"), [(10, 640), (40, 120)])
def test_a_heavy_soft_constraint_reproduces_the_hard_solution(N, k):
    """An exact ℓ1 penalty above the hard problem's multipliers leaves the hard plan."""
    A, B, C, s, x_hat, W, u_prev = robot_case(k, N, True)
    hard = binding_constraints(A, B, C, s, x_hat, W, u_prev, KINDS, soft=False)
    heavy = tuple(
        c if isinstance(c, InputBox) else dataclasses.replace(c, soft=Soft(1e3)) for c in hard
    )
    est = Estimate.point(x_hat)
    a = MPC(dataclasses.replace(s, constraints=hard), C, 4).solve(A, B, est, W, u_prev)
    b = MPC(dataclasses.replace(s, constraints=heavy), C, 4).solve(A, B, est, W, u_prev)
    np.testing.assert_allclose(b.U, a.U, rtol=0, atol=1e-9 * np.abs(a.U).max())
    assert pytest.approx(a.J, rel=1e-9, abs=1e-9) == b.J  # 1e3 × rounding-size slacks


@pytest.mark.parametrize("N", [10, 40])
def test_an_infeasible_hard_problem_falls_back_and_keeps_the_input_box(N):
    """x_TCP ≤ a limit the robot has already passed: no plan meets it. The step solves the
    fallback (the output bound soft, the box hard), says so, and raises nothing."""
    A, B, C, s, x_hat, W, u_prev = robot_case(300, N, True)
    box = InputBox(-2.0, 2.0)
    reach = 2.0 * np.abs(B[0]).sum()  # how far u_0 in the box moves x_TCP at k + 1
    limit = (A @ x_hat)[0] - 2 * reach  # out of reach in one step
    cons = (box, OutputBound([-np.inf] * 3, [limit, np.inf, np.inf]))
    s = dataclasses.replace(s, constraints=cons)
    _, _, status = reference_plan(A, B, C, s, x_hat, W, u_prev)
    assert status == "PrimalInfeasible"
    sol = MPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W, u_prev)
    assert sol.infeasible and sol.active.all()
    assert np.all(np.abs(sol.U) <= 2.0)
    rows = stage_rows(cons, C, 4).fallback()
    U_ref, _, status = reference_plan(A, B, C, s, x_hat, W, u_prev, rows=rows)
    assert status == "Solved"
    assert np.abs(sol.u - U_ref[:4]).max() <= FIRST_MOVE * np.abs(U_ref).max()


def test_constraints_that_do_not_bind_leave_the_unconstrained_solution_identical():
    A, B, C, s, x_hat, W, u_prev = robot_case(640, 10, True)
    free = MPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W, u_prev)
    loose = (
        InputBox(-1e3, 1e3),
        InputRate(-1e3, 1e3),
        OutputBound(-1.0, 1.0),
        StateBound(-1e2, 1e2),
    )
    sol = MPC(dataclasses.replace(s, constraints=loose), C, 4).solve(
        A, B, Estimate.point(x_hat), W, u_prev
    )
    np.testing.assert_array_equal(sol.U, free.U)
    np.testing.assert_array_equal(sol.u, free.u)
    assert sol.J == free.J and sol.iterations == 0 and not sol.infeasible
    np.testing.assert_array_equal(sol.active, np.zeros(4, dtype=bool))


def test_active_names_the_constraints_that_bind():
    A, B, C, s, x_hat, W, u_prev = robot_case(640, 10, True)
    (box,) = binding_constraints(A, B, C, s, x_hat, W, u_prev, ("input",), soft=False)
    cons = (StateBound(-1e2, 1e2), box, OutputBound(-1.0, 1.0))
    sol = MPC(dataclasses.replace(s, constraints=cons), C, 4).solve(
        A, B, Estimate.point(x_hat), W, u_prev
    )
    np.testing.assert_array_equal(sol.active, [False, True, False])


def test_warm_started_steps_equal_cold_solves():
    """Steps along the path with one solver (its working set carried from step to step) give
    the plans of a fresh solver at each step."""
    A, B, C, s, x_hat, W, u_prev = robot_case(400, 20, True)
    cons = binding_constraints(A, B, C, s, x_hat, W, u_prev, KINDS, soft=True)
    s = dataclasses.replace(s, constraints=cons)
    warm = MPC(s, C, 4)
    from ubfmpc.config import load_config, reference_of

    ref = reference_of(load_config("configs/exp1.yaml"))
    for k, (A, B, x) in zip(range(400, 410), robot_models(list(range(400, 410))), strict=True):
        args = (A, B, Estimate.point(x + 2e-4), ref.preview(k, 20), u_prev)
        a, b = warm.solve(*args), MPC(s, C, 4).solve(*args)
        np.testing.assert_allclose(a.U, b.U, rtol=0, atol=1e-10 * np.abs(b.U).max())
        u_prev = a.u


CORRIDOR_RUN = """
import numpy as np, ubfmpc
cons = [{"kind": "input", "max": 0.075},
        {"kind": "output", "relative": True, "max": [1.5e-3, 1.5e-3, float("inf")]}]
run = ubfmpc.run("configs/exp1.yaml", seed=0, set={
    "controller.constraints": cons, "controller.solver": "qr"})
infeasible = run.result.events_infeasible
print(run.status, int(infeasible.sum()), int((np.diff(infeasible) != 0).sum()))
"""


@pytest.mark.slow
def test_steps_that_alternate_between_the_problem_and_its_fallback_run_to_the_end():
    """A hard corridor on the robot that is infeasible at some steps and feasible at others: the
    qr path switches between the problem (no soft rows) and its fallback (soft rows) many times
    in one run. One DAQP workspace served both, and one set up without soft rows has no room for
    their weights: the process died of heap corruption ("double free or corruption")."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", CORRIDOR_RUN], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr[-2000:]
    status, infeasible, switches = out.stdout.split()
    assert status == "complete"
    assert int(infeasible) > 0 and int(switches) > 2


@pytest.mark.slow
def test_a_fallback_that_cycles_at_the_first_stiffness_is_solved_at_the_second():
    """Robot steps at N = 40 with a hard corridor and a torque box, replayed through the qr
    path: the fallback of step 663 made DAQP cycle (exit flag −2) at the soft rows' first
    stiffness, and the run failed there; the second, cold try at RETRY_KAPPA solves it, to the
    interior point's plan."""
    import dataclasses

    import ubfmpc
    from ubfmpc.config.convert import loop_setup, mpc_settings
    from ubfmpc.mpc import make_mpc

    cons = [
        {"kind": "input", "max": 0.075},
        {"kind": "output", "relative": True, "max": [1.5e-3, 1.5e-3, np.inf]},
    ]
    over = {
        "controller.constraints": cons,
        "controller.horizon": 40,
        "controller.solver": "riccati",
    }
    run = ubfmpc.run("configs/exp1.yaml", set=over, seed=0)
    cfg = ubfmpc.config_of("configs/exp1.yaml", over)
    setup, settings = loop_setup(cfg), mpc_settings(cfg)
    qr = make_mpc(dataclasses.replace(settings, solver="qr"), setup.info.C, setup.info.nu)
    res = run.result
    for k in range(655, 670):
        W = setup.reference.preview(k, settings.horizon)
        sol = qr.solve(res.A[k], res.B[k], Estimate.point(res.x_hat[k]), W, res.u[k - 1])
        if k == 663:
            assert sol.infeasible
            np.testing.assert_allclose(sol.u, res.u[k], rtol=0, atol=1e-6 * 0.075)
