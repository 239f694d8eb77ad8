"""Tests of the square-root MPC (paper Sec. III-B, eq. 13–28).

Each test checks against an independent reference:
- explicit matrix powers C A^j, C A^j B for the structure of F, G, F_Δ, G_Δ (eq. 16, 18);
- the normal equations and ``numpy.linalg.lstsq`` of the stacked system eq. 24, written out here;
- eq. 13 summed step by step along a simulated state recursion (no F, G involved);
- a finite-horizon LQR tracking controller from a backward Riccati recursion (StCF ≡ LQR);
- the KKT conditions and ``scipy.optimize.lsq_linear(method='trf')`` for the bounded extension.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import lsq_linear

from ubfmpc.estimators import Estimate
from ubfmpc.mpc import MPC, InputBox, MPCSettings, prediction_matrices

# ---------------------------------------------------------------------------------------------
# systems


def random_system(
    rng: np.random.Generator, n: int, ny: int, nu: int, rho: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Random (A, B, C) with spectral radius ``rho`` (< 1 stable, > 1 unstable)."""
    M = rng.standard_normal((n, n))
    A = rho * M / np.max(np.abs(np.linalg.eigvals(M)))
    return A, rng.standard_normal((n, nu)), rng.standard_normal((ny, n))


def robot_like_system(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Double integrator of the PKM's shape: A = [[I, Ts I], [0, I]], B = [[Ts²/2 g], [Ts g]]."""
    Ts = 0.01
    g = rng.standard_normal((3, 4))
    assert np.linalg.matrix_rank(g) == 3
    I3, Z3 = np.eye(3), np.zeros((3, 3))
    A = np.block([[I3, Ts * I3], [Z3, I3]])
    B = np.vstack([Ts**2 / 2 * g, Ts * g])
    C = np.hstack([I3, Z3])
    return A, B, C


def robot_settings(q_dy: float, u_max: np.ndarray | None = None) -> MPCSettings:
    """The paper's tuning (Sec. IV-B): N = 10, Q_yw = I, Q_Δy = q_dy I, Q_u = 1e-2 I."""
    return MPCSettings(
        horizon=10,
        q_yw=np.ones(3),
        q_dy=np.full(3, q_dy),
        q_u=np.full(4, 1e-2),
        constraints=() if u_max is None else (InputBox.symmetric(u_max),),
    )


def random_settings(rng: np.random.Generator, N: int, ny: int, nu: int, incf: bool) -> MPCSettings:
    return MPCSettings(
        horizon=N,
        q_yw=rng.uniform(0.5, 2.0, ny),
        q_dy=rng.uniform(0.5, 3.0, ny) if incf else np.zeros(ny),
        q_u=rng.uniform(0.05, 0.5, nu),
    )


# (label, spectral radius or None for the robot) — stable, marginal, unstable, robot-like
CASES = [("stable", 0.8), ("unstable", 1.2), ("robot", None)]


def make_case(label: str, rho: float | None, incf: bool, seed: int = 0):
    """(A, B, C, settings, x_hat, W) for one test case."""
    rng = np.random.default_rng([seed, len(label), int(incf)])
    if rho is None:
        A, B, C = robot_like_system(rng)
        s = robot_settings(3.0 if incf else 0.0)
        x_hat = np.concatenate([rng.uniform(-0.05, 0.05, 3), rng.uniform(-0.1, 0.1, 3)])
        W = rng.uniform(-0.05, 0.05, (s.horizon, 3))
    else:
        n, ny, nu, N = 4, 2, 3, 6
        A, B, C = random_system(rng, n, ny, nu, rho)
        s = random_settings(rng, N, ny, nu, incf)
        x_hat = rng.standard_normal(n)
        W = rng.standard_normal((N, ny))
    return A, B, C, s, x_hat, W


def stacked_reference(A, B, C, s: MPCSettings, x_hat, W) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 24 written out with explicit block-diagonal weight matrices (eq. 20)."""
    N = s.horizon
    pm = prediction_matrices(A, B, C, N)
    Q_YW = np.kron(np.eye(N), np.diag(s.q_yw))
    Q_DY = np.kron(np.eye(N), np.diag(s.q_dy))
    Q_U = np.kron(np.eye(N), np.diag(s.q_u))
    A_st = np.vstack([Q_YW @ pm.G, Q_DY @ pm.G_d, Q_U])
    b = np.concatenate(
        [Q_YW @ (W.ravel() - pm.F @ x_hat), Q_DY @ (-pm.F_d @ x_hat), np.zeros(N * B.shape[1])]
    )
    return A_st, b


def cost_by_simulation(A, B, C, s: MPCSettings, x_hat, W, U, u_prev=None) -> float:
    """Eq. 13 summed over j = 1 … N along x_j = A x_{j−1} + B u_{j−1} (no F, G used), with the
    input-increment term ‖Q_Δu (u_{j−1} − u_{j−2})‖² (u_{−1} = u_prev, None: 0) if s.q_du."""
    nu = B.shape[1]
    x = x_hat.copy()
    y_prev = C @ x_hat  # ŷ_k = C x̂_k, so that Δŷ_{k+1} = ŷ_{k+1} − C x̂_k
    u_last = np.zeros(nu) if u_prev is None else u_prev
    J = 0.0
    for j in range(s.horizon):
        u = U[j * nu : (j + 1) * nu]
        x = A @ x + B @ u
        y = C @ x
        J += np.sum((s.q_yw * (y - W[j])) ** 2)
        J += np.sum((s.q_dy * (y - y_prev)) ** 2)
        J += np.sum((s.q_u * u) ** 2)
        if s.q_du is not None:
            J += np.sum((s.q_du * (u - u_last)) ** 2)
        y_prev, u_last = y, u
    return float(J)


# ---------------------------------------------------------------------------------------------
# prediction matrices (eq. 16, 18)


@pytest.mark.parametrize(("label", "rho"), CASES)
def test_prediction_matrices_block_structure(label, rho):
    A, B, C, s, _, _ = make_case(label, rho, incf=True)
    N = s.horizon
    ny, nu = C.shape[0], B.shape[1]
    pm = prediction_matrices(A, B, C, N)
    mp = np.linalg.matrix_power
    assert pm.F.shape == pm.F_d.shape == (N * ny, A.shape[0])
    assert pm.G.shape == pm.G_d.shape == (N * ny, N * nu)
    tol = dict(rtol=1e-12, atol=1e-12 * max(1.0, np.abs(pm.G).max(), np.abs(pm.F).max()))
    for i in range(N):
        rows = slice(i * ny, (i + 1) * ny)
        np.testing.assert_allclose(pm.F[rows], C @ mp(A, i + 1), **tol)
        np.testing.assert_allclose(pm.F_d[rows], C @ mp(A, i + 1) - C @ mp(A, i), **tol)
        for j in range(N):
            cols = slice(j * nu, (j + 1) * nu)
            if j > i:
                assert np.all(pm.G[rows, cols] == 0.0)
                assert np.all(pm.G_d[rows, cols] == 0.0)
                continue
            G_ij = C @ mp(A, i - j) @ B
            G_prev = C @ mp(A, i - j - 1) @ B if i > j else np.zeros_like(G_ij)
            np.testing.assert_allclose(pm.G[rows, cols], G_ij, **tol)
            np.testing.assert_allclose(pm.G_d[rows, cols], G_ij - G_prev, **tol)


def test_increment_predictions_are_differences_of_output_predictions():
    """ΔŶ = F_Δ x̂ + G_Δ U equals Ŷ − [C x̂; Ŷ without its last block] (eq. 17)."""
    A, B, C, s, x_hat, _ = make_case("unstable", 1.2, incf=True)
    ny = C.shape[0]
    pm = prediction_matrices(A, B, C, s.horizon)
    U = np.random.default_rng(1).standard_normal(pm.G.shape[1])
    Y = pm.F @ x_hat + pm.G @ U
    dY = pm.F_d @ x_hat + pm.G_d @ U
    np.testing.assert_allclose(dY, Y - np.concatenate([C @ x_hat, Y[:-ny]]), rtol=1e-12, atol=1e-12)


# ---------------------------------------------------------------------------------------------
# the unconstrained solution (eq. 24–28)


@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize(("label", "rho"), CASES)
def test_qr_solution_equals_normal_equations_and_lstsq(label, rho, incf):
    A, B, C, s, x_hat, W = make_case(label, rho, incf)
    sol = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    A_st, b = stacked_reference(A, B, C, s, x_hat, W)
    U_ne = np.linalg.solve(A_st.T @ A_st, A_st.T @ b)
    U_ls = np.linalg.lstsq(A_st, b, rcond=None)[0]
    scale = np.abs(U_ls).max()
    np.testing.assert_allclose(sol.U, U_ls, rtol=0, atol=1e-9 * scale)
    np.testing.assert_allclose(sol.U, U_ne, rtol=0, atol=1e-6 * scale)  # NE squares cond(𝒜)
    np.testing.assert_array_equal(sol.u, sol.U[: B.shape[1]])
    r = A_st @ U_ls - b
    np.testing.assert_allclose(sol.J, r @ r, rtol=1e-9)


@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize(("label", "rho"), CASES)
def test_cz_norm_equals_cost_simulated_step_by_step(label, rho, incf):
    A, B, C, s, x_hat, W = make_case(label, rho, incf)
    sol = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    J_sim = cost_by_simulation(A, B, C, s, x_hat, W, sol.U)
    np.testing.assert_allclose(sol.J, J_sim, rtol=1e-9)
    # and it is the minimum: any perturbation costs more
    dU = np.random.default_rng(2).standard_normal(sol.U.size) * 1e-3 * max(1.0, np.abs(sol.U).max())
    assert cost_by_simulation(A, B, C, s, x_hat, W, sol.U + dU) > J_sim


def lqr_tracking(A, B, C, s: MPCSettings, x0, W) -> np.ndarray:
    """Finite-horizon LQR tracking by a backward Riccati recursion; returns the input sequence.

    Stage cost ‖Q_yw(C x_j − w_j)‖² + ‖Q_u u_{j−1}‖², j = 1 … N. The value function is
    V_j(x) = xᵀ S_j x − 2 s_jᵀ x + const; the policy is u_j = −K_j x_j + k_j.
    """
    N = s.horizon
    Qy = np.diag(s.q_yw**2)
    R = np.diag(s.q_u**2)
    S = C.T @ Qy @ C  # S_N
    sv = C.T @ Qy @ W[N - 1]  # s_N
    K = [np.empty(0)] * N
    k = [np.empty(0)] * N
    for j in range(N - 1, -1, -1):
        M = R + B.T @ S @ B
        K[j] = np.linalg.solve(M, B.T @ S @ A)
        k[j] = np.linalg.solve(M, B.T @ sv)
        if j >= 1:  # stage j's output cost joins the value function
            S, sv = (
                A.T @ S @ A - A.T @ S @ B @ K[j] + C.T @ Qy @ C,
                A.T @ sv - A.T @ S @ B @ k[j] + C.T @ Qy @ W[j - 1],
            )
    U, x = [], x0.copy()
    for j in range(N):
        u = -K[j] @ x + k[j]
        U.append(u)
        x = A @ x + B @ u
    return np.concatenate(U)


@pytest.mark.parametrize(("label", "rho"), CASES)
def test_stcf_equals_finite_horizon_lqr_tracking(label, rho):
    A, B, C, s, x_hat, W = make_case(label, rho, incf=False)
    sol = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    U_lqr = lqr_tracking(A, B, C, s, x_hat, W)
    scale = np.abs(U_lqr).max()
    np.testing.assert_allclose(sol.u, U_lqr[: B.shape[1]], rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(sol.U, U_lqr, rtol=0, atol=1e-8 * scale)


def test_incf_differs_from_lqr_tracking():
    """The LQR reference can fail: with Q_Δy ≠ 0 the MPC is no longer the tracking LQR."""
    A, B, C, s, x_hat, W = make_case("robot", None, incf=True)
    sol = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    assert not np.allclose(sol.u, lqr_tracking(A, B, C, s, x_hat, W)[:4], rtol=1e-3)


@settings(max_examples=40, deadline=None)
@given(
    n=st.integers(1, 5),
    ny=st.integers(1, 3),
    nu=st.integers(1, 3),
    N=st.integers(1, 7),
    rho=st.floats(0.3, 1.3),
    incf=st.booleans(),
    seed=st.integers(0, 2**32 - 1),
)
def test_qr_equals_lstsq_any_dimensions(n, ny, nu, N, rho, incf, seed):
    rng = np.random.default_rng(seed)
    A, B, C = random_system(rng, n, ny, nu, rho)
    s = random_settings(rng, N, ny, nu, incf)
    x_hat, W = rng.standard_normal(n), rng.standard_normal((N, ny))
    mpc = MPC(s, C, nu)
    sol = mpc.solve(A, B, Estimate.point(x_hat), W)
    A_st, b = stacked_reference(A, B, C, s, x_hat, W)
    U_ls = np.linalg.lstsq(A_st, b, rcond=None)[0]
    np.testing.assert_allclose(sol.U, U_ls, rtol=0, atol=1e-9 * max(1.0, np.abs(U_ls).max()))
    np.testing.assert_allclose(
        sol.J, cost_by_simulation(A, B, C, s, x_hat, W, sol.U), rtol=1e-9, atol=1e-12
    )
    # the work buffers are reused: a second call with other data is not polluted by the first
    x2, W2 = rng.standard_normal(n), rng.standard_normal((N, ny))
    sol2 = mpc.solve(A, B, Estimate.point(x2), W2)
    np.testing.assert_allclose(
        sol2.U, MPC(s, C, nu).solve(A, B, Estimate.point(x2), W2).U, rtol=1e-13, atol=1e-13
    )


# ---------------------------------------------------------------------------------------------
# extension: torque bounds |u| ≤ u_max


def bounded_case(label, rho, incf, fraction):
    """A case whose bound is ``fraction`` of the largest unconstrained |u| of each input."""
    A, B, C, s, x_hat, W = make_case(label, rho, incf)
    nu = B.shape[1]
    U = MPC(s, C, nu).solve(A, B, Estimate.point(x_hat), W).U.reshape(-1, nu)
    u_max = fraction * np.abs(U).max(axis=0)
    sb = MPCSettings(s.horizon, s.q_yw, s.q_dy, s.q_u, (InputBox.symmetric(u_max),))
    return A, B, C, s, sb, x_hat, W, u_max


@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize(("label", "rho"), CASES)
def test_bounded_solution_satisfies_kkt(label, rho, incf):
    A, B, C, _, sb, x_hat, W, u_max = bounded_case(label, rho, incf, fraction=0.4)
    nu = B.shape[1]
    sol = MPC(sb, C, nu).solve(A, B, Estimate.point(x_hat), W)
    U_max = np.tile(u_max, sb.horizon)
    assert np.all(np.abs(sol.U) <= U_max)
    A_st, b = stacked_reference(A, B, C, sb, x_hat, W)
    grad = A_st.T @ (A_st @ sol.U - b)  # ∇ ½‖𝒜U − b‖²
    tol = 1e-8 * np.abs(A_st.T @ b).max()
    upper = np.isclose(sol.U, U_max, rtol=1e-12)
    lower = np.isclose(sol.U, -U_max, rtol=1e-12)
    free = ~(upper | lower)
    assert upper.any() or lower.any(), "the test must make some bound active"
    assert np.all(grad[upper] <= tol)  # decreasing U_i would not help
    assert np.all(grad[lower] >= -tol)
    np.testing.assert_allclose(grad[free], 0.0, atol=tol)
    # the cost is eq. 13 at the bounded optimum, and agrees with an interior-point solver
    np.testing.assert_allclose(sol.J, cost_by_simulation(A, B, C, sb, x_hat, W, sol.U), rtol=1e-9)
    ref = lsq_linear(A_st, b, bounds=(-U_max, U_max), method="trf", tol=1e-13)
    r = A_st @ ref.x - b
    np.testing.assert_allclose(sol.J, r @ r, rtol=1e-6)


def test_bounds_inside_return_the_unconstrained_solution_unchanged():
    A, B, C, s, sb, x_hat, W, _ = bounded_case("robot", None, True, fraction=1.5)
    free = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    bounded = MPC(sb, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    np.testing.assert_array_equal(bounded.U, free.U)
    assert bounded.J == free.J


def test_bounded_cost_is_not_below_the_unconstrained_cost():
    A, B, C, s, sb, x_hat, W, _ = bounded_case("unstable", 1.2, True, fraction=0.3)
    free = MPC(s, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    bounded = MPC(sb, C, B.shape[1]).solve(A, B, Estimate.point(x_hat), W)
    assert bounded.J > free.J


# ---------------------------------------------------------------------------------------------
# boundary checks


@pytest.mark.parametrize(
    "bad",
    [
        dict(q_yw=np.ones(2)),
        dict(q_dy=np.ones(4)),
        dict(q_u=np.ones(3)),
        dict(horizon=0),
        dict(constraints=(InputBox.symmetric(np.array([1.0, 1.0, -1.0, 1.0])),)),
        dict(constraints=(InputBox(np.zeros(3), np.ones(3)),)),
    ],
)
def test_settings_of_the_wrong_shape_are_rejected(bad):
    fields = dict(horizon=10, q_yw=np.ones(3), q_dy=np.ones(3), q_u=np.ones(4))
    fields.update(bad)
    C = np.hstack([np.eye(3), np.zeros((3, 3))])
    with pytest.raises(ValueError):
        MPC(MPCSettings(**fields), C, 4)
