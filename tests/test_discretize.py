"""ZOH / Euler discretisation and RK4 plant integration against closed forms and fine RK4."""

import math

import numpy as np
import pytest

from ubfmpc.config import load_config, reference_of
from ubfmpc.discretize import discretizer, euler, matrix_exponential, rk4, zoh
from ubfmpc.plants.pkm4rrr import PKM

TS = 0.01


@pytest.fixture(scope="module")
def robot() -> PKM:
    return PKM()


def test_zoh_at_rest_is_double_integrator(robot: PKM) -> None:
    """At rest f = 0, A_c = [[0, I], [0, 0]]: A_d = [[I, Ts I], [0, I]], B_d = [Ts²/2 g; Ts g]."""
    Ac, Bc = robot.linear_like(np.zeros(6))
    Ad, Bd = zoh(Ac, Bc, TS)
    expected = np.block([[np.eye(3), TS * np.eye(3)], [np.zeros((3, 3)), np.eye(3)]])
    np.testing.assert_allclose(Ad, expected, atol=1e-15)
    g = Bc[3:]
    np.testing.assert_allclose(Bd[:3], TS**2 / 2 * g, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(Bd[3:], TS * g, rtol=1e-12, atol=1e-15)


def test_euler_closed_form(robot: PKM) -> None:
    Ac, Bc = robot.linear_like(np.r_[0.01, 0.02, 0.03, 0.1, -0.1, 0.2])
    Ad, Bd = euler(Ac, Bc, TS)
    np.testing.assert_array_equal(Ad, np.eye(6) + TS * Ac)
    np.testing.assert_array_equal(Bd[:3], 0.0)  # position answers u only after two steps


def test_unknown_discretization_is_named() -> None:
    with pytest.raises(ValueError, match="zoh"):
        discretizer("tustin")


def _one_step_errors(robot: PKM, method: str) -> np.ndarray:
    """Max |one-step model prediction − RK4(20 sub-steps)| per state along Experiment I,
    with the minimum-norm inverse-dynamics torques of the reference (docs/robot.md §7)."""
    ref = reference_of(load_config("configs/exp1.yaml"))
    disc = discretizer(method)
    err = np.zeros(6)
    for k in range(0, ref.t.shape[0] - 1, 15):
        x = np.r_[ref.w[k], ref.w_dot[k]]
        u = robot.inverse_dynamics(ref.w[k], ref.w_dot[k], ref.w_ddot[k])
        Ad, Bd = disc(*robot.linear_like(x), TS)
        truth = robot.step(x, u, TS, 20)
        err = np.maximum(err, np.abs(Ad @ x + Bd @ u - truth))
    return err


def test_zoh_prediction_agrees_with_fine_rk4(robot: PKM) -> None:
    """Notes §7 table: ZOH ≤ 3.3e-9 m, ≤ 6.6e-8 rad, ≤ 1.0e-6 m/s, ≤ 2.0e-5 rad/s (+50 %)."""
    err = _one_step_errors(robot, "zoh")
    assert np.all(err[:2] <= 5e-9), err
    assert err[2] <= 1e-7, err
    assert np.all(err[3:5] <= 1.5e-6), err
    assert err[5] <= 3e-5, err


def test_euler_prediction_is_coarser(robot: PKM) -> None:
    """Notes §7: Euler's position error (≈1e-5 m) is far above ZOH's (≈3e-9 m)."""
    err = _one_step_errors(robot, "euler")
    assert 1e-6 < err[:2].max() <= 1.5e-5, err


def test_rk4_error_falls_sixteen_fold_when_substep_halves(robot: PKM) -> None:
    """Global error O(h⁴): e(h)/e(h/2) ≈ 16, against a 512-sub-step solution."""
    x = np.r_[0.03, -0.02, 0.1, 0.2, -0.15, 0.5]
    u = np.array([0.1, -0.2, 0.05, 0.3])
    Ts = 0.2
    truth = robot.step(x, u, Ts, 512)
    errs = [np.linalg.norm(robot.step(x, u, Ts, n) - truth) for n in (4, 8, 16)]
    ratios = np.array(errs[:-1]) / np.array(errs[1:])
    assert np.all((ratios > 13) & (ratios < 19)), ratios


def test_generic_rk4_over_the_derivative_matches_the_robots_compiled_step(robot: PKM) -> None:
    """Plants without their own ``step`` get ``rk4(plant.derivative, …)``: the same classical
    RK4 as the robot's numba kernel, so the two agree to rounding."""
    x = np.r_[0.03, -0.02, 0.1, 0.2, -0.15, 0.5]
    u = np.array([0.1, -0.2, 0.05, 0.3])
    for n in (1, 3, 10):
        np.testing.assert_allclose(
            rk4(robot.derivative, x, u, 0.05, n), robot.step(x, u, 0.05, n), rtol=0, atol=1e-13
        )


def test_rk4_of_a_linear_system_matches_the_exponential_to_fifth_order() -> None:
    """ẋ = A x: one RK4 step is the degree-4 Taylor polynomial of expm(A h)."""
    A = np.array([[0.0, 1.0], [-4.0, -0.4]])
    x0 = np.array([1.0, 0.0])
    h = 0.01
    taylor = sum(np.linalg.matrix_power(A * h, j) / math.factorial(j) for j in range(5))
    got = rk4(lambda x, u: A @ x, x0, np.zeros(0), h, 1)
    np.testing.assert_allclose(got, taylor @ x0, rtol=0, atol=1e-15)


@pytest.mark.parametrize("scale", [1e-3, 0.05, 0.3, 1.0, 2.0, 4.0, 30.0])
def test_matrix_exponential_matches_scipy_on_every_pade_branch(scale: float) -> None:
    """Higham's degrees 3, 5, 7, 9 and 13 (with scaling) against scipy.linalg.expm."""
    from scipy.linalg import expm

    A = np.random.default_rng(7).standard_normal((10, 10))
    A *= scale / np.abs(A).sum(axis=0).max()  # ‖A‖₁ = scale picks the branch
    ref = expm(A)
    np.testing.assert_allclose(matrix_exponential(A), ref, rtol=0, atol=1e-14 * np.abs(ref).max())


def test_rk4_failure_names_the_stage_pose_that_left_the_workspace(robot: PKM) -> None:
    """From home at 50 m/s, the second RK4 stage (half a step on) is at x = 0.25 m: out of
    reach. The message must name that pose, not the start of the sub-step."""
    from ubfmpc.plants.pkm4rrr import KinematicsError

    x = np.r_[0.0, 0.0, 0.0, 50.0, 0.0, 0.0]
    with pytest.raises(KinematicsError, match=r"pose \[0\.25, 0\.0, 0\.0\] is out of reach"):
        robot.step(x, np.zeros(4), 0.01, 1)
