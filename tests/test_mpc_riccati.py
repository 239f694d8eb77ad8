"""Tests of the square-root Riccati MPC and of the solver choice (``ubfmpc.mpc``).

The Riccati solver answers the same problem (eq. 13) as the condensed QR (eq. 24–28), so each
test compares it with independent references:
- the QR solver (:class:`ubfmpc.mpc.MPC`, itself tested against lstsq, LQR and KKT in test_mpc);
- ``numpy.linalg.lstsq`` of the stacked system written out by ``stacked_system`` (eq. 24);
- eq. 13 summed step by step along a simulated state recursion (``test_mpc.cost_by_simulation``);
- a whole closed-loop run of the paper's robot, replayed step by step with both solvers.

Agreement is asked to 1e-9 relative to the largest |u| (of the problem, or of the whole run):
both are backward-stable orthogonal factorisations of the same least-squares problem, so they
differ by rounding amplified by its conditioning, far below that on these problems.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from test_mpc import cost_by_simulation, random_settings, random_system, robot_like_system
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import (
    MPC,
    RICCATI_MIN_HORIZON,
    SOLVERS,
    InputBox,
    MPCSettings,
    RiccatiMPC,
    make_mpc,
    prediction_matrices,
    solver_for,
    stacked_system,
    support_problem,
)
from ubfmpc.mpc.base import SOLVER_NAMES
from ubfmpc.mpc.constraints import CONSTRAINT_TYPES

REL = 1e-9  # agreement of u, U (relative to max |U|) and of J (relative)

# (n, ny, nu): the robot's shape; 2 ny + nu rows of stage cost fewer than nu + n columns (the
# stage factor R_D is trapezoidal); more rows than columns; scalar; more inputs than states
SIZES = [(6, 3, 4), (7, 2, 1), (1, 2, 1), (1, 1, 1), (3, 1, 4)]


def lstsq_solution(A, B, C, s: MPCSettings, x_hat, W) -> tuple[np.ndarray, float]:
    """U and J of the stacked system eq. 24 by numpy's lstsq (no QR or Riccati of ours)."""
    A_st, b = stacked_system(prediction_matrices(A, B, C, s.horizon), s, x_hat, W)
    U = np.linalg.lstsq(A_st, b, rcond=None)[0]
    r = A_st @ U - b
    return U, float(r @ r)


def assert_same_solution(sol, U_ref: np.ndarray, J_ref: float, nu: int, scale: float) -> None:
    np.testing.assert_allclose(sol.U, U_ref, rtol=0, atol=REL * scale)
    np.testing.assert_allclose(sol.u, U_ref[:nu], rtol=0, atol=REL * scale)
    np.testing.assert_allclose(sol.J, J_ref, rtol=REL)


# ---------------------------------------------------------------------------------------------
# agreement with the QR solver and with lstsq


@pytest.mark.parametrize("N", [1, 2, 5, 10, 40, 80])
@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize("rho", [0.8, 1.05], ids=["stable", "unstable"])
@pytest.mark.parametrize(("n", "ny", "nu"), SIZES, ids=[f"n{n}ny{y}nu{u}" for n, y, u in SIZES])
def test_riccati_equals_qr_and_lstsq(n, ny, nu, rho, incf, N):
    rng = np.random.default_rng([n, ny, nu, N, int(incf), int(100 * rho)])
    A, B, C = random_system(rng, n, ny, nu, rho)  # random B: (A, B) controllable, generically
    s = random_settings(rng, N, ny, nu, incf)
    x_hat, W = rng.standard_normal(n), rng.standard_normal((N, ny))
    sol = RiccatiMPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W)
    qr = MPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W)
    U_ls, J_ls = lstsq_solution(A, B, C, s, x_hat, W)
    scale = np.abs(U_ls).max()
    assert_same_solution(sol, qr.U, qr.J, nu, scale)
    assert_same_solution(sol, U_ls, J_ls, nu, scale)
    assert sol.U.shape == (N * nu,) and sol.u.shape == (nu,)


@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
def test_riccati_on_the_robot_double_integrator(incf):
    """The PKM's shape and weights (n = 6, ny = 3, nu = 4, Q_u = 1e-2 I) at N = 40."""
    rng = np.random.default_rng(int(incf))
    A, B, C = robot_like_system(rng)
    N = 40
    s = MPCSettings(N, np.ones(3), np.full(3, 3.0 if incf else 0.0), np.full(4, 1e-2))
    x_hat = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)])
    W = rng.uniform(-0.05, 0.05, (N, 3))
    sol = RiccatiMPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W)
    qr = MPC(s, C, 4).solve(A, B, Estimate.point(x_hat), W)
    assert_same_solution(sol, qr.U, qr.J, 4, np.abs(qr.U).max())


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 6),
    ny=st.integers(1, 3),
    nu=st.integers(1, 4),
    N=st.integers(1, 12),
    rho=st.floats(0.3, 1.2),
    incf=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_riccati_equals_lstsq_any_dimensions(n, ny, nu, N, rho, incf, seed):
    rng = np.random.default_rng(seed)
    A, B, C = random_system(rng, n, ny, nu, rho)
    s = random_settings(rng, N, ny, nu, incf)
    x_hat, W = rng.standard_normal(n), rng.standard_normal((N, ny))
    mpc = RiccatiMPC(s, C, nu)
    sol = mpc.solve(A, B, Estimate.point(x_hat), W)
    U_ls, J_ls = lstsq_solution(A, B, C, s, x_hat, W)
    assert_same_solution(sol, U_ls, J_ls, nu, max(1.0, np.abs(U_ls).max()))
    # J is eq. 13 along the simulated trajectory of U, not just a residual norm
    np.testing.assert_allclose(
        sol.J, cost_by_simulation(A, B, C, s, x_hat, W, sol.U), rtol=REL, atol=1e-12
    )
    # the work arrays are reused: a second call with other data is not polluted by the first
    A2, B2, _ = random_system(rng, n, ny, nu, rho)
    x2, W2 = rng.standard_normal(n), rng.standard_normal((N, ny))
    sol2 = mpc.solve(A2, B2, Estimate.point(x2), W2)
    fresh = RiccatiMPC(s, C, nu).solve(A2, B2, Estimate.point(x2), W2)
    np.testing.assert_array_equal(sol2.U, fresh.U)
    assert sol2.J == fresh.J


def test_a_singular_input_weight_is_reported_like_the_qr():
    """An input that neither moves the outputs (B column 0) nor costs (q_u = 0): R_uu singular."""
    rng = np.random.default_rng(3)
    A, B, C = random_system(rng, 4, 2, 2, 0.9)
    B[:, 1] = 0.0
    s = MPCSettings(5, np.ones(2), np.ones(2), np.array([0.1, 0.0]))
    x_hat, W = rng.standard_normal(4), rng.standard_normal((5, 2))
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        RiccatiMPC(s, C, 2).solve(A, B, Estimate.point(x_hat), W)
    with pytest.raises(np.linalg.LinAlgError, match="singular"):
        MPC(s, C, 2).solve(A, B, Estimate.point(x_hat), W)


# ---------------------------------------------------------------------------------------------
# a whole closed-loop run of the paper's robot, replayed


@pytest.fixture(scope="module")
def robot_run():
    """Experiment I at the paper's settings (UBF & InCF, N = 10): config, reference, result."""
    from ubfmpc.config import load_config, reference_of
    from ubfmpc.experiment import run_experiment

    cfg = load_config("configs/exp1.yaml")
    result = run_experiment(cfg)
    assert result.status == "complete", result.error
    return cfg, reference_of(cfg), result


@pytest.mark.parametrize(("N", "incf", "stride"), [(10, True, 1), (10, False, 1), (40, True, 10)])
def test_riccati_replays_a_robot_run_like_the_qr(robot_run, N, incf, stride):
    """Steps k of the run (every one, or every ``stride``-th at N = 40, where the QR is slow):
    both solvers on the recorded A_k, B_k, x̂_k and the preview w_{k+1…k+N}."""
    from ubfmpc.config import mpc_settings

    cfg, ref, result = robot_run
    C, nu = result.plant.C, result.plant.nu
    s0 = mpc_settings(cfg, result.plant.ny, nu)
    s = dataclasses.replace(s0, horizon=N, q_dy=s0.q_dy if incf else np.zeros_like(s0.q_dy))
    qr, riccati = MPC(s, C, nu), RiccatiMPC(s, C, nu)
    steps = range(0, result.n_steps - 1, stride)
    K = len(steps)
    u_qr, u_ri = np.empty((K, nu)), np.empty((K, nu))
    J_qr, J_ri = np.empty(K), np.empty(K)
    for i, k in enumerate(steps):
        args = (result.A[k], result.B[k], Estimate.point(result.x_hat[k]), ref.preview(k, N))
        a, b = qr.solve(*args), riccati.solve(*args)
        u_qr[i], u_ri[i], J_qr[i], J_ri[i] = a.u, b.u, a.J, b.J
    if cfg.controller.horizon == N and incf:
        np.testing.assert_array_equal(u_qr, result.u[:K])  # the replay is the run's own MPC
    scale = np.abs(u_qr).max()
    assert scale > 0.0
    assert np.abs(u_ri - u_qr).max() <= REL * scale
    np.testing.assert_allclose(J_ri, J_qr, rtol=REL, atol=0)  # at rest on the start, both J = 0


# ---------------------------------------------------------------------------------------------
# the solver choice


def settings_with(N: int, solver: str = "auto", u_max: np.ndarray | None = None) -> MPCSettings:
    bounds = () if u_max is None else (InputBox.symmetric(u_max),)
    return MPCSettings(N, np.ones(3), np.ones(3), np.full(4, 1e-2), bounds, solver=solver)


C_ROBOT = np.hstack([np.eye(3), np.zeros((3, 3))])


@pytest.mark.parametrize(
    ("N", "solver", "u_max", "expected"),
    [
        (1, "auto", None, "qr"),
        (RICCATI_MIN_HORIZON, "auto", None, "qr"),
        (RICCATI_MIN_HORIZON + 1, "auto", None, "riccati"),
        (80, "auto", None, "riccati"),
        (80, "auto", np.ones(4), "riccati"),  # the Riccati keeps bounds too (interior point)
        (1, "auto", np.ones(4), "riccati"),  # input boxes alone: the interior point is faster
        (RICCATI_MIN_HORIZON, "auto", np.ones(4), "riccati"),
        (80, "qr", None, "qr"),
        (1, "riccati", None, "riccati"),
        (80, "qr", np.ones(4), "qr"),
    ],
)
def test_make_mpc_picks_the_documented_solver(N, solver, u_max, expected):
    s = settings_with(N, solver, u_max)
    mpc = make_mpc(s, C_ROBOT, 4)
    assert solver_for(s) == expected
    assert mpc.solver_name == expected
    assert isinstance(mpc, SOLVERS[expected])
    assert mpc.N == N and mpc.settings is s


@pytest.mark.parametrize(("N", "expected"), [(10, "qr"), (20, "qr"), (21, "riccati")])
def test_auto_keeps_the_qr_up_to_n20_for_constraints_beyond_input_boxes(N, expected):
    from ubfmpc.mpc import CONSTRAINED_RICCATI_MIN_HORIZON
    from ubfmpc.mpc.constraints import OutputBound

    assert CONSTRAINED_RICCATI_MIN_HORIZON == 20
    cons = (InputBox.symmetric(1.0), OutputBound(np.full(3, -1.0), np.full(3, 1.0)))
    s = dataclasses.replace(settings_with(N, "auto", None), constraints=cons)
    assert solver_for(s) == expected


def test_the_registry_holds_every_named_solver():
    assert {"auto", *SOLVERS} == set(SOLVER_NAMES)
    assert {name: cls.solver_name for name, cls in SOLVERS.items()} == {
        "qr": "qr",
        "riccati": "riccati",
    }


def test_riccati_keeps_every_constraint_type():
    s = settings_with(40, "riccati", u_max=np.ones(4))
    assert make_mpc(s, C_ROBOT, 4).solver_name == "riccati"
    assert support_problem("riccati", s.constraints) is None
    assert set(CONSTRAINT_TYPES.values()) == RiccatiMPC.SUPPORTS


def test_an_unknown_solver_name_is_refused():
    with pytest.raises(ValueError, match="solver must be one of auto, qr, riccati"):
        settings_with(10, "cholesky")


@pytest.mark.parametrize(
    "bad",
    [
        dict(q_yw=np.ones(2)),
        dict(q_dy=np.ones(4)),
        dict(q_u=np.ones(3)),
        dict(horizon=0),
    ],
)
def test_riccati_rejects_settings_of_the_wrong_shape(bad):
    fields = dict(horizon=10, q_yw=np.ones(3), q_dy=np.ones(3), q_u=np.ones(4), solver="riccati")
    fields.update(bad)
    with pytest.raises(ValueError):
        make_mpc(MPCSettings(**fields), C_ROBOT, 4)


@pytest.mark.parametrize("which", ["A", "B", "x_hat", "W"])
def test_riccati_rejects_data_of_the_wrong_shape(which):
    """The kernel trusts its array shapes, so the class checks them on every call."""
    rng = np.random.default_rng(0)
    A, B, C = robot_like_system(rng)
    args = {"A": A, "B": B, "x_hat": np.zeros(6), "W": np.zeros((10, 3))}
    args[which] = np.zeros((*args[which].shape[:-1], args[which].shape[-1] - 1))
    with pytest.raises(ValueError, match="must have shapes"):
        RiccatiMPC(settings_with(10), C, 4).solve(
            args["A"], args["B"], Estimate.point(args["x_hat"]), args["W"]
        )
