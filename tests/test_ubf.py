"""UBF tests (docs/estimators.md §2.10), each against an independent reference:
brute-force vertices, ``scipy.optimize.linprog`` boxes, analytic toy cases and the enclosure
invariant of a simulated exact model."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from ubfmpc.estimators import UBF, EmptyIntersectionError, EstimatorSettings, UBFOptions
from ubfmpc.estimators.ubf import (
    clip_unit_rows,
    min_inflation,
    ubf_data_update,
    ubf_joint_update,
    ubf_time_update,
    unit_rows,
)

TOL = 1e-7  # LP feasibility/optimality tolerance scale: what "equal to the LP box" means here


def random_box(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    c = rng.normal(size=n)
    d = rng.uniform(0.1, 2.0, size=n)
    return c - d, c + d


def linprog_bbox(
    lo: np.ndarray, hi: np.ndarray, G: np.ndarray, a: np.ndarray, b: np.ndarray, F: np.ndarray
) -> tuple[np.ndarray, np.ndarray] | None:
    """Reference: min/max of F z over {lo ≤ z ≤ hi, a ≤ G z ≤ b}, one linprog per end."""
    bounds = list(zip(lo, hi, strict=True))
    A_ub, b_ub = np.vstack((G, -G)), np.r_[b, -a]
    ends = []
    for sign in (1.0, -1.0):
        vals = []
        for f in F:
            res = linprog(sign * f, A_ub=A_ub, b_ub=b_ub, bounds=bounds, method="highs")
            if res.status == 2:
                return None
            assert res.status == 0, res.message
            vals.append(sign * res.fun)
        ends.append(np.array(vals))
    return ends[0], ends[1]


def consistent_y(rng, lo, hi, C, r):
    """A measurement of a point inside the box (so that box ∩ strip is not empty)."""
    x = rng.uniform(lo, hi)
    return C @ x + rng.uniform(-r, r)


def double_integrators(n_pos: int, Ts: float) -> np.ndarray:
    """A = [[I, Ts I], [0, I]]: n_pos decoupled double integrators (the robot at rest)."""
    eye = np.eye(n_pos)
    return np.block([[eye, Ts * eye], [np.zeros((n_pos, n_pos)), eye]])


# --------------------------------------------------------------------------- time update


@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 4))
@settings(max_examples=40, deadline=None)
def test_time_update_is_bbox_of_vertex_images(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = random_box(rng, n)
    A, Bu, rho = rng.normal(size=(n, n)), rng.normal(size=n), rng.uniform(0, 0.5, n)
    vertices = np.array(list(itertools.product(*zip(lo, hi, strict=True))))
    images = vertices @ A.T + Bu
    new_lo, new_hi = ubf_time_update(lo, hi, A, Bu, rho)
    np.testing.assert_allclose(new_lo, images.min(axis=0) - rho, rtol=0, atol=1e-12)
    np.testing.assert_allclose(new_hi, images.max(axis=0) + rho, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- data update


@pytest.mark.parametrize("seed", range(20))
def test_unit_row_closed_form_equals_lp_box(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 4
    lo, hi = random_box(rng, n)
    idx = rng.choice(n, size=3, replace=seed % 2 == 0)  # repeated coordinates on even seeds
    C = np.zeros((3, n))
    C[np.arange(3), idx] = rng.choice([-2.0, -0.5, 1.0, 3.0], size=3)  # scaled, signed unit rows
    r = rng.uniform(0.05, 0.5, 3)
    y = consistent_y(rng, lo, hi, C, r)
    rows = unit_rows(C)
    assert rows is not None
    box = clip_unit_rows(lo, hi, *rows, y, r)
    ref = linprog_bbox(lo, hi, C, y - r, y + r, np.eye(n))
    assert box is not None and ref is not None
    np.testing.assert_allclose(box[0], ref[0], atol=TOL)
    np.testing.assert_allclose(box[1], ref[1], atol=TOL)


@pytest.mark.parametrize("seed", range(20))
def test_general_c_lp_update_equals_linprog(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, ny = 4, 2
    lo, hi = random_box(rng, n)
    C = rng.normal(size=(ny, n))
    assert unit_rows(C) is None
    r = rng.uniform(0.05, 0.5, ny)
    y = consistent_y(rng, lo, hi, C, r)
    box = ubf_data_update(lo, hi, C, y, r)
    ref = linprog_bbox(lo, hi, C, y - r, y + r, np.eye(n))
    assert box is not None and ref is not None
    np.testing.assert_allclose(box[0], ref[0], atol=TOL)
    np.testing.assert_allclose(box[1], ref[1], atol=TOL)


def per_row_clipping(lo, hi, C, y, r, sweeps=50):
    """Iterated forward–backward interval contraction, one row at a time (§2.5): NOT tight."""
    lo, hi = lo.copy(), hi.copy()
    for _ in range(sweeps):
        for k in range(C.shape[0]):
            for j in np.flatnonzero(C[k]):
                others = np.delete(np.arange(C.shape[1]), j)
                terms = np.sort(np.stack([C[k, others] * lo[others], C[k, others] * hi[others]]), 0)
                rest_lo, rest_hi = terms[0].sum(), terms[1].sum()
                ends = np.sort(
                    [(y[k] - r[k] - rest_hi) / C[k, j], (y[k] + r[k] - rest_lo) / C[k, j]]
                )
                lo[j], hi[j] = max(lo[j], ends[0]), min(hi[j], ends[1])
    return lo, hi


def test_coupled_rows_counterexample_lp_is_tight_clipping_is_not() -> None:
    lo, hi = -np.ones(2), np.ones(2)
    C = np.array([[1.0, 1.0], [1.0, -1.0]])
    y, r = np.zeros(2), np.full(2, 0.1)
    box = ubf_data_update(lo, hi, C, y, r)
    assert box is not None
    np.testing.assert_allclose(box[0], [-0.1, -0.1], atol=1e-9)
    np.testing.assert_allclose(box[1], [0.1, 0.1], atol=1e-9)
    clipped = per_row_clipping(lo, hi, C, y, r)
    np.testing.assert_allclose(clipped[0], lo)  # the clipping fixpoint is the whole box
    np.testing.assert_allclose(clipped[1], hi)


# --------------------------------------------------------------------------- joint update


@pytest.mark.parametrize("seed", range(15))
def test_joint_update_equals_linprog_and_lies_in_paper_box(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, ny = 4, 2
    lo, hi = random_box(rng, n)
    A, Bu, rho = rng.normal(size=(n, n)), rng.normal(size=n), rng.uniform(0.01, 0.3, n)
    C = np.eye(n)[:ny] if seed % 2 else rng.normal(size=(ny, n))
    r = rng.uniform(0.05, 0.5, ny)
    x = rng.uniform(lo, hi)
    y = C @ (A @ x + Bu + rng.uniform(-rho, rho)) + rng.uniform(-r, r)
    box = ubf_joint_update(lo, hi, A, Bu, rho, C, y, r)
    # reference over z = (x, ν): x⁺ = [A I] z + Bu
    F = np.hstack((A, np.eye(n)))
    ref = linprog_bbox(np.r_[lo, -rho], np.r_[hi, rho], C @ F, y - r - C @ Bu, y + r - C @ Bu, F)
    assert box is not None and ref is not None
    np.testing.assert_allclose(box[0], ref[0] + Bu, atol=TOL)
    np.testing.assert_allclose(box[1], ref[1] + Bu, atol=TOL)
    paper = ubf_data_update(*ubf_time_update(lo, hi, A, Bu, rho), C, y, r)
    assert paper is not None
    assert np.all(box[0] >= paper[0] - 1e-12) and np.all(box[1] <= paper[1] + 1e-12)


def test_joint_update_does_not_depend_on_warm_start() -> None:
    rng = np.random.default_rng(7)
    A = double_integrators(2, 0.1) + 0.01 * rng.normal(size=(4, 4))
    s = robot_like_settings(2, rho=1e-3, r=1e-2, halfwidth=(0.5, 1.0))
    _, ys, us = simulate(A, s, rng, steps=40)
    joint = UBFOptions(update="joint")
    warm, cold = UBF(s, joint, warm_start=True), UBF(s, joint, warm_start=False)
    for u, y in zip(us, ys, strict=True):
        a, b = warm.step(u, A, np.eye(4, 2), y), cold.step(u, A, np.eye(4, 2), y)
        np.testing.assert_allclose(a.x_lo, b.x_lo, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.x_hi, b.x_hi, rtol=0, atol=1e-12)


# --------------------------------------------------------------------------- the filter


def robot_like_settings(n_pos, *, rho, r, halfwidth, **kw) -> EstimatorSettings:
    n = 2 * n_pos
    hw = np.repeat(halfwidth, n_pos)
    return EstimatorSettings(
        rho=np.full(n, rho),
        r=np.full(n_pos, r),
        prior_lo=-hw,
        prior_hi=hw,
        C=np.eye(n_pos, n),
        **kw,
    )


def simulate(A, s: EstimatorSettings, rng, steps, nu=None):
    """Exact LSU model (paper eq. 1) with B = I[:, :nu], x_0 uniform in the prior box."""
    n = s.n
    nu = nu or n // 2
    B = np.eye(n, nu)
    x = rng.uniform(s.prior_lo, s.prior_hi)
    xs, ys, us = [], [], []
    for _ in range(steps):
        u = rng.uniform(-1, 1, nu)
        x = A @ x + B @ u + rng.uniform(-s.rho, s.rho)
        xs.append(x)
        ys.append(s.C @ x + rng.uniform(-s.r, s.r))
        us.append(u)
    return xs, ys, us


@pytest.mark.parametrize("update", ["paper", "joint"])
def test_true_state_stays_in_box_with_exact_model(update: str) -> None:
    rng = np.random.default_rng(3)
    A = double_integrators(3, 0.01)
    s = robot_like_settings(3, rho=1e-4, r=1e-3, halfwidth=(1e-2, 1e-1))
    xs, ys, us = simulate(A, s, rng, steps=300)
    ubf = UBF(s, UBFOptions(update=update))
    for x, y, u in zip(xs, ys, us, strict=True):
        est = ubf.step(u, A, np.eye(6, 3), y)
        assert est.events == 0
        assert np.all(est.x_lo <= x) and np.all(x <= est.x_hi)
    assert ubf.n_events == 0


def test_paper_mode_unmeasured_widths_grow_as_interval_arithmetic() -> None:
    rng = np.random.default_rng(4)
    A = double_integrators(2, 0.1)
    s = robot_like_settings(2, rho=1e-3, r=1e-2, halfwidth=(0.5, 1.0))
    _, ys, us = simulate(A, s, rng, steps=30)
    ubf = UBF(s)
    prev = ubf.initial()
    for y, u in zip(ys, us, strict=True):
        est = ubf.step(u, A, np.eye(4, 2), y)
        d_prev, d = 0.5 * (prev.x_hi - prev.x_lo), 0.5 * (est.x_hi - est.x_lo)
        np.testing.assert_allclose(d[2:], (np.abs(A) @ d_prev + s.rho)[2:], rtol=1e-13)
        prev = est


def test_joint_box_inside_paper_box_and_velocities_shrink() -> None:
    rng = np.random.default_rng(5)
    A = double_integrators(2, 0.1)
    paper_s = robot_like_settings(2, rho=1e-3, r=1e-2, halfwidth=(0.5, 1.0))
    joint_s = robot_like_settings(2, rho=1e-3, r=1e-2, halfwidth=(0.5, 1.0))
    _, ys, us = simulate(A, paper_s, rng, steps=60)
    joint = UBF(joint_s, UBFOptions(update="joint"))
    for y, u in zip(ys, us, strict=True):
        prev_lo, prev_hi = joint._lo.copy(), joint._hi.copy()
        paper_box = ubf_data_update(
            *ubf_time_update(prev_lo, prev_hi, A, u @ np.eye(4, 2).T, paper_s.rho),
            paper_s.C,
            y,
            paper_s.r,
        )
        est = joint.step(u, A, np.eye(4, 2), y)
        assert paper_box is not None
        assert np.all(est.x_lo >= paper_box[0]) and np.all(est.x_hi <= paper_box[1])
    assert np.all(est.x_hi[2:] - est.x_lo[2:] < 0.5)  # started at 2.0; paper mode only grows


# --------------------------------------------------------------------------- empty intersection


def test_min_inflation_toy_case() -> None:
    # box [0,1]², C = [1 1], y = 2.5, r = 0.1 → λ* = 5 (§2.6), in centred form around (½, ½)
    lam = min_inflation(np.full(2, 0.5), np.ones((1, 2)), np.array([2.5 - 1.0]), np.array([0.1]))
    assert lam == pytest.approx(5.0, rel=1e-9)


def toy_ubf(on_empty: str, update: str = "paper") -> UBF:
    s = EstimatorSettings(
        rho=np.full(2, 1e-12),
        r=np.array([0.1]),
        prior_lo=np.zeros(2),
        prior_hi=np.ones(2),
        C=np.ones((1, 2)),
    )
    return UBF(s, UBFOptions(update=update, on_empty=on_empty))  # type: ignore[arg-type]


TOY_STEP = (np.zeros(1), np.eye(2), np.zeros((2, 1)), np.array([2.5]))


@pytest.mark.parametrize("update", ["paper", "joint"])
def test_inflate_r_policy_on_toy_case(update: str) -> None:
    ubf = toy_ubf("inflate_r", update)
    est = ubf.step(*TOY_STEP)
    assert est.events == 1 and ubf.n_events == 1
    assert ubf.last_inflation == pytest.approx(5.0, rel=1e-6)
    np.testing.assert_allclose(est.x_hat, [1.0, 1.0], atol=1e-6)
    assert np.all(est.x_lo <= est.x_hat) and np.all(est.x_hat <= est.x_hi)


def test_skip_policy_keeps_the_predicted_box() -> None:
    ubf = toy_ubf("skip")
    est = ubf.step(*TOY_STEP)
    assert est.events == 1
    np.testing.assert_allclose(est.x_lo, [-1e-12, -1e-12], atol=1e-15)
    np.testing.assert_allclose(est.x_hi, [1 + 1e-12, 1 + 1e-12], atol=1e-15)


@pytest.mark.parametrize("update", ["paper", "joint"])
def test_raise_policy_names_step_and_output(update: str) -> None:
    ubf = toy_ubf("raise", update)
    with pytest.raises(EmptyIntersectionError, match=r"k=1.*output\(s\) \[0\]"):
        ubf.step(*TOY_STEP)
