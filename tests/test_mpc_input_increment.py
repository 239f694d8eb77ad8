"""Tests of the input-increment penalty ‖Q_Δu (u_{k+j} − u_{k+j−1})‖² (``controller.q_du``, an
extension of eq. 13) on both solvers, constrained and not, and in the closed loop.

References:
- eq. 13 plus the increment term summed along the simulated plan (``cost_by_simulation``);
- numpy's lstsq of the stacked system written out plainly (``stacked_system``);
- ``tests/qp_reference.py`` (Clarabel) for the constrained problems;
- closed forms in the closed loop: a constant reference on a linear plant is held with zero
  offset when only Δu is penalised (the plan that holds the input at the fixed point costs
  nothing), and with Q_u > 0 at long horizons the output settles at the static optimum
  y/w = g² q_yw² / (g² q_yw² + q_u²) of a SISO plant of DC gain g.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import ubfmpc
from qp_reference import reference_plan
from test_mpc import cost_by_simulation, random_settings, random_system
from ubfmpc.config import ConfigError
from ubfmpc.estimators import Estimate
from ubfmpc.mpc import MPC, MPCSettings, RiccatiMPC, prediction_matrices, stacked_system
from ubfmpc.mpc.constraints import InputBox, InputRate, OutputBound, Soft

REL = 1e-9


def _case(seed: int, n: int, ny: int, nu: int, N: int, incf: bool, q_u_zero: bool):
    rng = np.random.default_rng(seed)
    A, B, C = random_system(rng, n, ny, nu, 0.95)
    s = random_settings(rng, N, ny, nu, incf)
    s = dataclasses.replace(s, q_du=rng.uniform(0.1, 1.0, nu))
    if q_u_zero:
        s = dataclasses.replace(s, q_u=np.zeros(nu))
    return A, B, C, s, rng.standard_normal(n), rng.standard_normal((N, ny)), rng.standard_normal(nu)


@pytest.mark.parametrize("q_u_zero", [False, True], ids=["q_u>0", "q_u=0"])
@pytest.mark.parametrize("incf", [True, False], ids=["InCF", "StCF"])
@pytest.mark.parametrize("N", [1, 2, 10, 40])
@pytest.mark.parametrize(("n", "ny", "nu"), [(6, 3, 4), (2, 1, 1), (3, 1, 4)])
def test_both_solvers_minimise_the_cost_with_input_increments(n, ny, nu, N, incf, q_u_zero):
    A, B, C, s, x_hat, W, u_prev = _case(N + n, n, ny, nu, N, incf, q_u_zero)
    A_st, b = stacked_system(prediction_matrices(A, B, C, N), s, x_hat, W, u_prev)
    U_ref = np.linalg.lstsq(A_st, b, rcond=None)[0]
    J_ref = cost_by_simulation(A, B, C, s, x_hat, W, U_ref, u_prev)
    np.testing.assert_allclose(np.sum((A_st @ U_ref - b) ** 2), J_ref, rtol=1e-10)
    scale = max(1.0, np.abs(U_ref).max())
    for cls in (MPC, RiccatiMPC):
        sol = cls(s, C, nu).solve(A, B, Estimate.point(x_hat), W, u_prev)
        np.testing.assert_allclose(sol.U, U_ref, rtol=0, atol=REL * scale, err_msg=cls.__name__)
        np.testing.assert_allclose(sol.J, J_ref, rtol=1e-9, err_msg=cls.__name__)


def test_the_increment_term_reads_the_previous_input():
    """The first increment is u_k − u_{k−1}: the plan moves towards u_{k−1} as Q_Δu grows."""
    A, B, C, s, x_hat, W, _ = _case(3, 4, 2, 2, 10, True, False)
    u_prev = np.array([0.7, -0.4])
    for cls in (MPC, RiccatiMPC):
        far = cls(dataclasses.replace(s, q_du=np.full(2, 1e-3)), C, 2)
        near = cls(dataclasses.replace(s, q_du=np.full(2, 1e3)), C, 2)
        est = Estimate.point(x_hat)
        d_far = np.abs(far.solve(A, B, est, W, u_prev).u - u_prev).max()
        d_near = np.abs(near.solve(A, B, est, W, u_prev).u - u_prev).max()
        assert d_near < 1e-3 * d_far


@pytest.mark.parametrize("q_du", [None, 0.0])
def test_a_zero_increment_weight_is_the_paper_cost_bit_for_bit(q_du):
    A, B, C, s, x_hat, W, u_prev = _case(5, 6, 3, 4, 10, True, False)
    plain = dataclasses.replace(s, q_du=None)
    with_zero = dataclasses.replace(s, q_du=None if q_du is None else np.zeros(4))
    for cls in (MPC, RiccatiMPC):
        a = cls(plain, C, 4).solve(A, B, Estimate.point(x_hat), W, u_prev)
        b = cls(with_zero, C, 4).solve(A, B, Estimate.point(x_hat), W, u_prev)
        assert a.U.tobytes() == b.U.tobytes() and a.J == b.J


@pytest.mark.parametrize("solver", ["qr", "riccati"])
@pytest.mark.parametrize("N", [5, 25])
def test_constrained_plans_with_input_increments_match_the_reference(solver, N):
    A, B, C, s, x_hat, W, u_prev = _case(11 + N, 4, 2, 2, N, True, False)
    free = MPC(s, C, 2).solve(A, B, Estimate.point(x_hat), W, u_prev)
    U = free.U.reshape(N, 2)
    y = np.array([C @ x for x in _states(A, B, x_hat, U)])
    rate = np.diff(np.vstack([u_prev, U]), axis=0)
    du = 0.8 * np.abs(rate).max(axis=0)  # bounds that bind on some rows of the free plan
    cons = (
        InputBox.symmetric(0.8 * np.abs(U).max(axis=0)),
        InputRate(-du, du),
        OutputBound(np.full(2, -np.inf), np.quantile(y, 0.9, axis=0), soft=Soft(weight=1.0)),
    )
    sc = dataclasses.replace(s, constraints=cons, solver=solver)
    sol = (MPC if solver == "qr" else RiccatiMPC)(sc, C, 2).solve(
        A, B, Estimate.point(x_hat), W, u_prev
    )
    U_ref, J_ref, status = reference_plan(A, B, C, sc, x_hat, W, u_prev)
    assert status == "Solved" and not sol.infeasible and sol.active.any()
    np.testing.assert_allclose(sol.u, U_ref[:2], rtol=0, atol=1e-7 * np.abs(U_ref).max())
    np.testing.assert_allclose(sol.J, J_ref, rtol=1e-7)


def _states(A, B, x0, U):
    x = x0
    for u in U:
        x = A @ x + B @ u
        yield x


# a mass–spring–damper measured in position, DC gain g = 1/40 m/N; measurement noise 1e-9 m,
# so that the steady state is read to 1e-8 of the reference
MSD = {
    "name": "msd",
    "sampling_period": 0.01,
    "plant": {
        "model": "lti",
        "params": {
            "A": [[0, 1], [-40, -2]],
            "B": [[0], [1]],
            "C": [[1, 0]],
            "state_names": ["p", "v"],
            "input_names": ["f"],
            "output_names": ["p"],
        },
        "x0": [0, 0],
    },
    "sensor": {"noise_bound": [1e-9]},
    "reference": {
        "points": [[0], [0.05]],
        "segment_time": 0.5,
        "dwell": 0.0,
        "lead_in": 0.1,
        "tail": 3.0,
    },
    "estimator": {"kind": "kf", "rho": [1e-9] * 2, "r": [1e-9], "prior_halfwidth": [1e-9] * 2},
}
G_DC = 1.0 / 40.0


def _settled(controller: dict) -> float:
    res = ubfmpc.run(ubfmpc.config_of(MSD, set={"controller": controller})).result
    return float(res.x[-1][0] / res.w[-1][0])


@pytest.mark.parametrize("cost", ["incf", "stcf"])
@pytest.mark.parametrize("solver", ["qr", "riccati"])
def test_penalising_the_input_change_alone_leaves_no_offset(cost, solver):
    ratio = _settled({"cost": cost, "q_u": 0.0, "q_du": 0.01, "solver": solver})
    assert abs(ratio - 1.0) < 1e-8


def test_an_input_weight_leaves_the_static_offset_at_long_horizons():
    q_u, q_yw = 0.01, 1.0
    static = G_DC**2 * q_yw**2 / (G_DC**2 * q_yw**2 + q_u**2)  # 0.862
    ratio = _settled({"cost": "stcf", "q_u": q_u, "horizon": 300})
    assert abs(ratio - static) < 1e-6
    assert _settled({"cost": "stcf", "q_u": q_u, "q_du": 0.01, "horizon": 300}) < 1 - 1e-3


def test_a_zero_increment_weight_keeps_the_run_id():
    cfg = ubfmpc.config_of(MSD)
    assert ubfmpc.config_of(MSD, set={"controller": {"q_du": 0.0}}) == cfg
    assert ubfmpc.config_of(MSD, set={"controller": {"q_du": 0.01}}) != cfg


def test_an_input_neither_weight_covers_is_refused_naming_the_way_out():
    with pytest.raises(ConfigError, match=r"controller\.q_u: must be positive.*q_du > 0"):
        ubfmpc.config_of(MSD, set={"controller": {"q_u": 0.0}})
    assert ubfmpc.config_of(MSD, set={"controller": {"q_u": 0.0, "q_du": 0.1}})


def test_steps_the_interior_point_cannot_finish_get_the_exact_plan():
    """With input rates and Q_Δu the interior point's iterates can cycle until its iteration
    cap (a review found 19 of 300 small random problems): those steps are handed to the
    condensed QP, so the Riccati path's plan is the exact one there too (``converged`` False)."""
    rng = np.random.default_rng(1)
    n, nu, ny, N = 2, 2, 1, 3
    handed = 0
    for _ in range(120):
        A, B = rng.normal(size=(n, n)) * 0.5, rng.normal(size=(n, nu))
        C, x = rng.normal(size=(ny, n)), rng.normal(size=n) * 2
        W, u_prev = rng.normal(size=(N, ny)) * 3, rng.normal(size=nu) * 0.3
        s = MPCSettings(horizon=N, q_yw=np.ones(ny), q_dy=np.zeros(ny), q_u=np.full(nu, 0.1),
                        q_du=np.full(nu, 2.0), constraints=(InputRate(-0.2, 0.2),))  # fmt: skip
        exact = MPC(s, C, nu).solve(A, B, Estimate.point(x), W, u_prev)
        sol = RiccatiMPC(s, C, nu).solve(A, B, Estimate.point(x), W, u_prev)
        handed += not sol.converged
        np.testing.assert_allclose(sol.U, exact.U, rtol=0, atol=1e-9 * np.abs(exact.U).max())
    assert handed > 0
