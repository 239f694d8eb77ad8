"""WIN tests (docs/estimators.md §3.3 b): exact recovery from noise-free data, bound
estimates at or below the true scale with bounded noise, and independence of solver warm starts,
each for both LP solvers (``WINOptions.solver``: HiGHS and the dual simplex of ``win_lp``)."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from ubfmpc.estimators import EstimatorSettings
from ubfmpc.estimators.win import WIN, WINOptions
from ubfmpc.options import choices


def double_integrators(n_pos: int, Ts: float) -> np.ndarray:
    eye = np.eye(n_pos)
    return np.block([[eye, Ts * eye], [0 * eye, eye]])


SOLVERS = pytest.mark.parametrize("solver", choices(WINOptions, "solver"))


def win_settings(n_pos, rho, r, M, halfwidth=(0.05, 0.5), centre=0.0, solver="highs"):
    """The common settings of a WIN on n_pos double integrators, and its options."""
    n = 2 * n_pos
    hw = np.repeat(halfwidth, n_pos)
    return EstimatorSettings(
        rho=np.full(n, rho),
        r=np.full(n_pos, r),
        prior_lo=centre - hw,
        prior_hi=centre + hw,
        C=np.eye(n_pos, n),
    ), WINOptions(window=M, solver=solver)


def simulate(s, rng, steps, Ts=0.05, noise=True, vary=True):
    """Exact time-varying model x⁺ = A_k x + B_k u + ν, y = C x + n; x_0 inside the prior box."""
    n, nu = s.n, 2
    x = rng.uniform(0.5 * s.prior_lo, 0.5 * s.prior_hi)
    xs, data = [], []
    for _ in range(steps):
        A = double_integrators(n // 2, Ts) + (1e-3 * rng.normal(size=(n, n)) if vary else 0)
        B = rng.normal(size=(n, nu)) * Ts
        u = rng.normal(size=nu)
        x = A @ x + B @ u + (rng.uniform(-s.rho, s.rho) if noise else 0)
        xs.append(x)
        data.append((u, A, B, s.C @ x + (rng.uniform(-s.r, s.r) if noise else 0)))
    return xs, data


@SOLVERS
def test_noise_free_data_give_the_true_state(solver: str) -> None:
    rng = np.random.default_rng(0)
    s, o = win_settings(2, rho=1e-6, r=1e-6, M=6, solver=solver)
    xs, data = simulate(s, rng, 30, noise=False)
    win = WIN(s, o)
    for k, (x, d) in enumerate(zip(xs, data, strict=True), start=1):
        est = win.step(*d)
        assert est.events == 0
        if k >= 3:  # positions and velocities observable from ≥ 2 measured positions
            np.testing.assert_allclose(est.x_hat, x, rtol=0, atol=1e-7)
            assert win.theta < 1e-3


@SOLVERS
@pytest.mark.parametrize("seed", range(3))
def test_bounded_noise_theta_below_true_scale_error_of_noise_order(seed: int, solver: str) -> None:
    rng = np.random.default_rng(seed)
    s, o = win_settings(2, rho=1e-3, r=1e-2, M=15, solver=solver)
    xs, data = simulate(s, rng, 60)
    win = WIN(s, o)
    for k, (x, d) in enumerate(zip(xs, data, strict=True), start=1):
        est = win.step(*d)
        assert est.events == 0
        assert win.theta <= 1.0 + 1e-6  # the true trajectory is feasible with θ = 1
        assert est.rho_hat is not None and est.r_hat is not None
        np.testing.assert_allclose(est.rho_hat, win.theta * s.rho)
        np.testing.assert_allclose(est.r_hat, win.theta * s.r)
        if k > 15:
            assert win.theta > 0.3  # ...and a full window's residuals fill most of it
            assert np.all(np.abs(est.x_hat[:2] - x[:2]) <= 2 * s.r[0])
            assert np.all(np.abs(est.x_hat[2:] - x[2:]) <= 1.0)  # velocity: ~r / Ts order


@SOLVERS
def test_result_does_not_depend_on_warm_start_or_history(solver: str) -> None:
    rng = np.random.default_rng(11)
    M, k0 = 8, 20
    s, o = win_settings(2, rho=1e-3, r=1e-2, M=M, solver=solver)
    _, data = simulate(s, rng, 50)
    warm, cold = WIN(s, o), WIN(s, o, warm_start=False)
    # a fresh estimator started at k0: once its window slid past its own x_0 (step M+1), it
    # holds exactly the long-running window; its prior box is wide so as not to matter before
    fresh = WIN(*win_settings(2, rho=1e-3, r=1e-2, M=M, halfwidth=(10.0, 10.0), solver=solver))
    for k, d in enumerate(data, start=1):
        a, b = warm.step(*d), cold.step(*d)
        if k > M:
            np.testing.assert_allclose(a.x_hat, b.x_hat, rtol=0, atol=1e-8)  # LP tolerance
            assert a.rho_hat is not None and b.rho_hat is not None
            np.testing.assert_allclose(a.rho_hat, b.rho_hat, rtol=1e-7)
        if k > k0:
            c = fresh.step(*d)
            if k > k0 + M + 1:
                np.testing.assert_allclose(a.x_hat, c.x_hat, rtol=0, atol=1e-8)


@SOLVERS
def test_box_is_window_end_bbox_and_encloses_truth_when_inflated_past_true_bounds(
    solver: str,
) -> None:
    rng = np.random.default_rng(2)
    M = 6
    s, o = win_settings(2, rho=1e-3, r=1e-2, M=M, solver=solver)
    xs, data = simulate(s, rng, 25)
    narrow, wide = WIN(s, o), WIN(s, o, box_inflation=10.0)
    for k, (x, d) in enumerate(zip(xs, data, strict=True), start=1):
        a, b = narrow.step(*d), wide.step(*d)
        assert np.all(a.x_lo <= a.x_hat) and np.all(a.x_hat <= a.x_hi)
        # a larger bound scale gives a larger polytope, hence a larger box
        assert np.all(b.x_lo <= a.x_lo + 1e-9) and np.all(a.x_hi <= b.x_hi + 1e-9)
        if k > M:  # θ* > 1/11 on a full window: 11·θ* ≥ 1 makes the truth feasible
            assert wide.theta > 1 / 11
            assert np.all(b.x_lo <= x + 1e-9) and np.all(x <= b.x_hi + 1e-9)


def test_failed_lp_falls_back_to_prediction(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(3)
    s, o = win_settings(2, rho=1e-3, r=1e-2, M=5)
    _, data = simulate(s, rng, 8)
    win = WIN(s, o)
    for d in data[:-1]:
        last = win.step(*d)
    monkeypatch.setattr(win._h, "getModelStatus", lambda: "failed")
    u, A, B, y = data[-1]
    est = win.step(u, A, B, y)
    assert est.events == 1 and win.n_events == 1
    np.testing.assert_allclose(est.x_hat, A @ last.x_hat + B @ u)
    assert np.all(est.x_lo <= est.x_hat) and np.all(est.x_hat <= est.x_hi)


def test_a_differently_sized_highs_scheduler_is_accepted() -> None:
    # HiGHS keeps one thread scheduler per process; a model asking for another thread count is
    # refused (run() → kError). WIN then retries with the default and gives the same estimates.
    rng = np.random.default_rng(5)
    s, o = win_settings(2, rho=1e-3, r=1e-2, M=5)
    _, data = simulate(s, rng, 12)
    ref, odd = WIN(s, o), WIN(s, o)
    for ring in (odd._theta_lp, odd._box_lp):
        ring.h.setOptionValue("threads", 1000)
    for d in data:
        a, b = ref.step(*d), odd.step(*d)
        assert b.events == 0
        np.testing.assert_array_equal(a.x_hat, b.x_hat)


def test_a_run_after_a_default_option_highs_in_the_same_process() -> None:
    # The issue HIGHS_THREADS = 1 meets: a default-option HiGHS solve sizes the process-wide
    # scheduler to all cores first; WIN's one-thread models must still solve (run_highs
    # retries with the default). A fresh process, so that no earlier test sized it.
    code = """
import highspy, numpy as np
from ubfmpc.estimators.highs import HIGHS_THREADS
h = highspy.Highs(); h.setOptionValue("output_flag", False)
h.addVar(0.0, 1.0); h.changeColCost(0, -1.0); h.run()
assert h.getModelStatus() == highspy.HighsModelStatus.kOptimal
from ubfmpc.estimators import EstimatorSettings
from ubfmpc.estimators.win import WIN
s = EstimatorSettings(rho=np.full(2, 1e-3), r=np.full(1, 1e-2), prior_lo=-np.ones(2),
                      prior_hi=np.ones(2), C=np.eye(1, 2))
win = WIN(s, WINOptions(window=3, solver="highs"))
x = np.zeros(2)
for k in range(8):
    x = np.array([[1, 0.1], [0, 1]]) @ x + np.array([0.0, 0.01])
    e = win.step(np.zeros(1), np.array([[1, 0.1], [0, 1]]), np.array([[0.0], [0.01]]),
                 x[:1] + 0.005 * (-1) ** k)
    assert e.events == 0
assert HIGHS_THREADS == 1 and win._h.getOptionValue("threads")[1] == 0  # refused once, retried
print("ok")
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=os.environ, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().endswith("ok")


def test_unknown_solver_is_refused() -> None:
    with pytest.raises(ValueError, match=r"solver: expected one of 'dual', 'highs', got 'simplex'"):
        win_settings(2, rho=1e-3, r=1e-2, M=5, solver="simplex")
