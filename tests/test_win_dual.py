"""The dual-simplex WIN (``WINOptions.solver = "dual"``, ``estimators.win_lp``) against references.

* Whole-run replay: a closed-loop WIN run of Experiment I (shortened), its recorded u_k, A_k,
  B_k, y_{k+1} fed to a fresh estimator of each solver; θ*, the box and x̂ compared step by step.
* Exactness: at chosen steps the window LPs are rebuilt densely from the raw data (independently
  of ``win_lp``'s row code) and solved by ``scipy.optimize.linprog`` (HiGHS, tolerances 1e-10).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linprog

from ubfmpc.config import estimator_options, estimator_settings, load_config
from ubfmpc.estimators import EstimatorSettings
from ubfmpc.estimators.win import BOX_INFLATION, THETA_FLOOR, WIN, WINOptions
from ubfmpc.estimators.win_lp import FEAS_TOL
from ubfmpc.experiment import run_experiment

SHORT = [
    "estimator.kind=win",
    "estimator.win.window=8",
    "reference.points=[[0, 0, 0], [0.02, 0.01, 0.02]]",
    "reference.segment_time=0.3",
    "reference.lead_in=0.05",
    "reference.tail=0.05",
    "reference.dwell=0.0",
]


def assert_close_to_box(got, want, lo, hi, rho, tol, what) -> None:
    """|got − want| ≤ tol · scale_i, scale_i = ρ̄_i · max_j max(|lo_j|, |hi_j|)/ρ̄_j: the box's
    magnitude in the LPs' scaled state units, back in the units of component i."""
    scale = np.max(np.maximum(np.abs(lo), np.abs(hi)) / rho) * rho
    err = np.abs(np.asarray(got) - np.asarray(want))
    assert np.all(err <= tol * scale), f"{what}: {err / scale} > {tol}"


@pytest.fixture(scope="module")
def replay():
    """The recorded run and the two estimators' outputs on it, step by step."""
    cfg = load_config("configs/exp1.yaml", SHORT)
    res = run_experiment(cfg)
    assert res.status == "complete"
    base, options = estimator_settings(cfg), estimator_options(cfg)
    outs = {}
    for solver in ("highs", "dual"):
        win = WIN(base, dataclasses.replace(options, solver=solver))
        win.initial()
        outs[solver] = [
            (win.step(res.u[k], res.A[k], res.B[k], res.y[k + 1]), win.theta)
            for k in range(res.n_steps - 1)
        ]
    return res, base, options.window, outs


def test_replay_dual_agrees_with_highs(replay) -> None:
    _, base, M, outs = replay
    assert len(outs["dual"]) > 3 * (M + 1)  # the run slides its window
    for (a, ta), (b, tb) in zip(outs["highs"], outs["dual"], strict=True):
        assert a.events == 0 and b.events == 0
        # θ* to 1e-7 relative; the box to 1e-6 of its scale: on this run the HiGHS models stop
        # up to 3e-7 from the exact vertex (ill-conditioned: ρ̄/r̄ = 1e-3), the dual 7e-9
        # (test_replay_dual_is_exact); measured here: 1.5e-7
        np.testing.assert_allclose(tb, ta, rtol=1e-7, atol=1e-12)
        for field in ("x_lo", "x_hi", "x_hat"):
            got, want = getattr(b, field), getattr(a, field)
            assert_close_to_box(got, want, a.x_lo, a.x_hi, base.rho, 1e-6, field)


def _dense_lp(cost, A_ub, b_ub, bounds):
    """``linprog`` to 1e-10 by HiGHS's dual simplex, or (when it gives up on this
    ill-conditioned LP, ρ̄/r̄ = 1e-3) by its interior point with crossover."""
    opts = {"primal_feasibility_tolerance": 1e-10, "dual_feasibility_tolerance": 1e-10}
    for method in ("highs-ds", "highs-ipm"):
        res = linprog(cost, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method=method, options=opts)
        if res.status == 0:
            return res
    raise AssertionError(f"the dense reference LP failed: {res.message}")


def window_lps(s: EstimatorSettings, data, k: int, M: int):
    """θ* and the window-end box of the window ending at k, from dense LPs (scipy HiGHS)."""
    n, ny = s.n, s.ny
    t0 = max(0, k - M)
    W = k - t0 + 1
    rows, centres, theta_w, fixed = [], [], [], []
    for tau in range(t0, k + 1):
        j = tau - t0
        if tau > t0:  # (x_τ − A x_{τ−1} − Bu) / ρ̄
            u, A, B, _ = data[tau - 1]
            for i in range(n):
                g = np.zeros(n * W)
                g[n * j + i] = 1.0
                g[n * (j - 1) : n * j] = -A[i]
                rows.append(g / s.rho[i])
                centres.append((B @ u)[i] / s.rho[i])
                theta_w.append(1.0)
                fixed.append(0.0)
        if tau >= 1:  # (y − C x) / r̄
            y = data[tau - 1][3]
            for l in range(ny):
                g = np.zeros(n * W)
                g[n * j : n * j + n] = s.C[l]
                rows.append(g / s.r[l])
                centres.append(y[l] / s.r[l])
                theta_w.append(1.0)
                fixed.append(0.0)
    G, c, tw = np.array(rows), np.array(centres), np.array(theta_w)
    bounds = [(None, None)] * (n * W)
    if t0 == 0:
        bounds[:n] = list(zip(s.prior_lo, s.prior_hi, strict=True))
    # min θ: G x − θ tw ≤ c, −G x − θ tw ≤ −c
    A_ub = np.block([[G, -tw[:, None]], [-G, -tw[:, None]]])
    res = _dense_lp(np.r_[np.zeros(n * W), 1.0], A_ub, np.r_[c, -c], [*bounds, (0, None)])
    theta = res.x[-1]
    theta_b = (1 + BOX_INFLATION) * theta + THETA_FLOOR
    lo, hi = np.empty(n), np.empty(n)
    for i in range(n):
        for sign, out in ((1.0, lo), (-1.0, hi)):
            cost = np.zeros(n * W)
            cost[n * (W - 1) + i] = sign
            r = _dense_lp(cost, np.r_[G, -G], np.r_[c + theta_b * tw, -c + theta_b * tw], bounds)
            out[i] = r.x[n * (W - 1) + i]
    return theta, lo, hi


def test_replay_dual_is_exact(replay) -> None:
    res, base, M, outs = replay
    data = [(res.u[k], res.A[k], res.B[k], res.y[k + 1]) for k in range(res.n_steps - 1)]
    for k in (1, 3, M, M + 1, M + 2, 2 * M + 5, len(data)):  # growing, sliding, the last
        est, theta = outs["dual"][k - 1]
        ref_theta, lo, hi = window_lps(base, data, k, M)
        np.testing.assert_allclose(theta, ref_theta, rtol=1e-9, atol=1e-12)
        assert_close_to_box(est.x_lo, lo, lo, hi, base.rho, 1e-7, f"x_lo at k = {k}")
        assert_close_to_box(est.x_hi, hi, lo, hi, base.rho, 1e-7, f"x_hi at k = {k}")


def test_dual_is_exact_at_the_paper_window_while_it_grows_and_slides(replay) -> None:
    # The paper's M = 20 on the same recorded run (its window fills at k = 20 and slides past
    # it): the dual (the default solver) against the dense LPs at the steps where HiGHS's
    # warm-started models stop furthest from them (≈ 2e-5 of the box scale, k = 12 … 20).
    res, base, _, _ = replay
    M = 20
    s = base
    data = [(res.u[k], res.A[k], res.B[k], res.y[k + 1]) for k in range(res.n_steps - 1)]
    assert len(data) > M + 10
    win = WIN(s, WINOptions(window=M, solver="dual"))
    win.initial()
    checked = (1, 12, 19, M, M + 1, M + 5, len(data))
    for k, (u, A, B, y) in enumerate(data, start=1):
        est = win.step(u, A, B, y)
        assert est.events == 0
        if k in checked:
            ref_theta, lo, hi = window_lps(s, data, k, M)
            np.testing.assert_allclose(win.theta, ref_theta, rtol=1e-9, atol=1e-12)
            assert_close_to_box(est.x_lo, lo, lo, hi, s.rho, 1e-7, f"x_lo at k = {k}")
            assert_close_to_box(est.x_hi, hi, lo, hi, s.rho, 1e-7, f"x_hi at k = {k}")


# A window of the robot's model on noise-free data (issue 22, item 10): A_k, B_k and u_k as the
# noise-free Exp. I run had them at k = 300 (to five digits), held fixed, and y = C x exactly, so
# that every strip of the window LPs is as narrow as θ_b allows (θ* ≈ 0) while the state, in ρ̄
# units, is ≈ 10⁵. The dual simplex used to lose the vertex to rounding there (a basis row found
# violated on its other side: a false proof of infeasibility) from k = 2 on.
ROBOT_A = np.array([
    [1.0, 0.0, 0.0, 9.9996e-03, -2.1752e-07, -7.1514e-08],
    [0.0, 1.0, 0.0, 4.5536e-07, 1.0001e-02, 4.2304e-08],
    [0.0, 0.0, 1.0, 5.2365e-07, -7.8363e-06, 9.9988e-03],
    [0.0, 0.0, 0.0, 9.9992e-01, -4.3501e-05, -1.4302e-05],
    [0.0, 0.0, 0.0, 9.1072e-05, 1.0002e00, 8.4605e-06],
    [0.0, 0.0, 0.0, 1.0470e-04, -1.5672e-03, 9.9976e-01],
])  # fmt: skip
ROBOT_B = np.array([
    [1.3667e-05, 4.9911e-05, 1.3917e-05, -6.2663e-05],
    [-5.9147e-05, 1.5299e-05, 5.9414e-05, 1.3253e-05],
    [-9.4951e-04, -6.8943e-04, -4.3392e-04, -5.5383e-04],
    [2.7338e-03, 9.9824e-03, 2.7835e-03, -1.2532e-02],
    [-1.1830e-02, 3.0599e-03, 1.1883e-02, 2.6504e-03],
    [-1.8989e-01, -1.3788e-01, -8.6783e-02, -1.1076e-01],
])  # fmt: skip
ROBOT_U = np.array([0.0608, -0.0172, -0.0611, -0.0105])
ROBOT_X = np.array([0.08, 0.048, 0.094, 0.0, -0.03, -0.1])  # a pose away from the origin, moving
HIGHS_TOL = 2e-5
"""HiGHS's distance from the exact box, of the box scale (docs/estimators.md §3.3)."""


def narrow_strip_run(noise: float, steps: int = 60):
    """Settings (M = 20, the prior box centred on ROBOT_X) and the data of the exact model from
    ROBOT_X, with y = C x + v, |v| ≤ noise (uniform, seeded)."""
    cfg = load_config("configs/exp1.yaml", ["estimator.kind=win", "estimator.win.window=20"])
    base = estimator_settings(cfg)
    half = 0.5 * (base.prior_hi - base.prior_lo)
    s = dataclasses.replace(base, prior_lo=ROBOT_X - half, prior_hi=ROBOT_X + half)
    rng = np.random.default_rng(0)
    x, data = ROBOT_X.copy(), []
    for k in range(steps):
        u = ROBOT_U * np.cos(0.05 * k)
        x = ROBOT_A @ x + ROBOT_B @ u
        v = rng.uniform(-noise, noise, s.ny)
        data.append((u, ROBOT_A, ROBOT_B, s.C @ x + v))
    return s, data


@pytest.mark.parametrize("noise", [0.0, 1e-9])
def test_dual_agrees_with_highs_and_the_exact_box_on_noise_free_data(noise) -> None:
    s, data = narrow_strip_run(noise)
    outs = {}
    for solver in ("highs", "dual"):
        win = WIN(s, WINOptions(window=20, solver=solver))
        win.initial()
        outs[solver] = [(win.step(*d), win.theta) for d in data]
    for k, ((a, _), (b, _)) in enumerate(zip(outs["highs"], outs["dual"], strict=True), start=1):
        assert a.events == 0 and b.events == 0, f"an LP failed at k = {k}"
        for field in ("x_lo", "x_hi"):
            got, want = getattr(b, field), getattr(a, field)
            assert_close_to_box(got, want, a.x_lo, a.x_hi, s.rho, HIGHS_TOL, f"{field}, k = {k}")
    for k in (2, 10, 20, 21, 40, len(data)):  # growing, full, sliding
        est, theta = outs["dual"][k - 1]
        ref_theta, lo, hi = window_lps(s, data, k, 20)
        # θ* ≈ 0 here: absolutely to the LPs' feasibility tolerance (win_lp.FEAS_TOL)
        np.testing.assert_allclose(theta, ref_theta, rtol=1e-7, atol=FEAS_TOL)
        assert_close_to_box(est.x_lo, lo, lo, hi, s.rho, 1e-7, f"x_lo at k = {k}")
        assert_close_to_box(est.x_hi, hi, lo, hi, s.rho, 1e-7, f"x_hi at k = {k}")
