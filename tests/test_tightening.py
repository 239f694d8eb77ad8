"""Constraint tightening by the estimate's set (ubfmpc.mpc.tightening) against an independent
reference: the largest row value the error can reach, by a linear program over the initial error
and the disturbances (HiGHS), and by sampled ellipsoid points for the Kalman filter's set."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from ubfmpc.mpc.constraints import InputBox, InputRate, OutputBound, StateBound, stage_rows
from ubfmpc.mpc.tightening import margins
from ubfmpc.sets import Box, Ellipsoid


def worst_row_error(a, A, box: Box, x_hat, rho, j, with_tube, sign):
    """max sign·aᵀ(x_{j+1} − x̂_{j+1}) over e_0 + x̂ ∈ box, ν_i ∈ [−ρ, ρ] (i ≤ j), by LP."""
    n = A.shape[0]
    powers = [np.linalg.matrix_power(A, p) for p in range(j + 2)]
    c = [sign * (a @ powers[j + 1])]  # on e_0
    bounds = list(zip(box.lo - x_hat, box.hi - x_hat, strict=True))
    if with_tube:
        for i in range(j + 1):  # ν_i enters x_{j+1} through A^{j−i}
            c.append(sign * (a @ powers[j - i]))
            bounds += list(zip(-rho, rho, strict=True))
    res = linprog(-np.concatenate(c), bounds=bounds, method="highs")
    assert res.status == 0
    assert res.x.size == n * (1 + (j + 1) * with_tube)
    return -res.fun


@pytest.mark.parametrize("mode", ["estimate", "tube"])
@pytest.mark.parametrize("seed", range(4))
def test_box_margins_are_the_worst_case_row_error(mode, seed):
    rng = np.random.default_rng(seed)
    n, nu, ny, N = 4, 2, 2, 6
    A = rng.normal(size=(n, n))
    A *= 1.02 / max(abs(np.linalg.eigvals(A)))
    C = rng.normal(size=(ny, n))
    x_hat = rng.normal(size=n)
    box = Box(x_hat - rng.uniform(0, 0.1, n), x_hat + rng.uniform(0, 0.1, n))  # x̂ off-centre
    rho = rng.uniform(1e-3, 1e-2, n)
    cons = (
        InputBox.symmetric(1.0),
        OutputBound(-1.0, 1.0),
        StateBound(-2.0, [2.0, 3.0, np.inf, 1.0]),
    )
    rows = stage_rows(cons, C, nu)
    lo_m, hi_m = margins(rows, A, x_hat, box, rho, N, mode)
    assert lo_m.shape == hi_m.shape == (N, rows.m)
    for j in range(N):
        for r in range(rows.m):
            a = rows.E_x[r]
            if not a.any():  # an input row: nothing to tighten
                assert lo_m[j, r] == hi_m[j, r] == 0.0
                continue
            for sign, got in ((1.0, hi_m[j, r]), (-1.0, lo_m[j, r])):
                want = worst_row_error(a, A, box, x_hat, rho, j, mode == "tube", sign)
                assert got == pytest.approx(max(want, 0.0), rel=1e-9, abs=1e-12)


def test_no_tightening_and_unknown_modes():
    rows = stage_rows((OutputBound(-1.0, 1.0), InputRate(-1.0, 1.0)), np.eye(2), 1)
    lo_m, hi_m = margins(
        rows, np.eye(2), np.zeros(2), Box(-np.ones(2), np.ones(2)), None, 3, "none"
    )
    assert not lo_m.any() and not hi_m.any()
    with pytest.raises(ValueError, match="robust must be one of"):
        margins(rows, np.eye(2), np.zeros(2), Box(-np.ones(2), np.ones(2)), None, 3, "tubes")
    with pytest.raises(ValueError, match="needs the disturbance bound"):
        margins(rows, np.eye(2), np.zeros(2), Box(-np.ones(2), np.ones(2)), None, 3, "tube")


def test_the_kalman_ellipsoid_is_scaled_by_sigma():
    """h of the σ-ellipsoid: no sampled point of it exceeds the margin, and the boundary point
    along the direction attains it; the estimate's own κ is replaced by ``sigma``."""
    rng = np.random.default_rng(7)
    n, N = 3, 4
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    L = rng.normal(size=(n, n))
    P = L @ L.T * 1e-4
    x_hat = rng.normal(size=n)
    rows = stage_rows((StateBound(-5.0, 5.0),), np.eye(n), 1)
    for sigma in (1.0, 3.0):
        _, hi_m = margins(rows, A, x_hat, Ellipsoid(x_hat, P, 3.0), None, N, "estimate", sigma)
        z = rng.normal(size=(20000, n))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        e = sigma * z @ np.linalg.cholesky(P).T  # points on the σ-ellipsoid's surface
        for j in range(N):
            reach = e @ np.linalg.matrix_power(A, j + 1).T  # A^{j+1} e_0, one row a = e_i each
            assert np.all(reach.max(axis=0) <= hi_m[j] + 1e-15)
            np.testing.assert_allclose(reach.max(axis=0), hi_m[j], rtol=2e-2)
