"""KF against an independent computation: the batch weighted least-squares (information form)
solution of the same linear Gaussian problem gives the filter's final mean and covariance."""

from __future__ import annotations

import numpy as np
import pytest

from ubfmpc.estimators import EstimatorSettings
from ubfmpc.estimators.kf import KF


def batch_wls(m0, P0, As, Bus, C, ys, Q, R):
    """Stack X = (x_0..x_T) and minimise the information-form objective
    ‖x_0 − m0‖²_{P0⁻¹} + Σ‖x_k − A x_{k−1} − Bu‖²_{Q⁻¹} + Σ‖y_k − C x_k‖²_{R⁻¹}.

    Returns the mean and covariance of x_T (the last block of the solution and of the inverse
    information matrix)."""
    n, T = m0.size, len(ys)
    N = n * (T + 1)
    Lam, eta = np.zeros((N, N)), np.zeros(N)

    def add(J, W, target):  # a term ‖J X − target‖²_W with J (·, N)
        nonlocal Lam, eta
        Lam += J.T @ W @ J
        eta += J.T @ W @ target

    block = lambda k: slice(n * k, n * (k + 1))  # noqa: E731
    J = np.zeros((n, N))
    J[:, block(0)] = np.eye(n)
    add(J, np.linalg.inv(P0), m0)
    for k in range(1, T + 1):
        J = np.zeros((n, N))
        J[:, block(k)] = np.eye(n)
        J[:, block(k - 1)] = -As[k - 1]
        add(J, np.linalg.inv(Q), Bus[k - 1])
        J = np.zeros((C.shape[0], N))
        J[:, block(k)] = C
        add(J, np.linalg.inv(R), ys[k - 1])
    cov = np.linalg.inv(Lam)
    mean = cov @ eta
    return mean[block(T)], cov[block(T), block(T)]


@pytest.mark.parametrize("seed", range(5))
def test_kf_equals_batch_information_form(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, ny, nu, T = 3, 2, 2, 12
    C = rng.normal(size=(ny, n))
    s = EstimatorSettings(
        rho=rng.uniform(0.05, 0.2, n),
        r=rng.uniform(0.05, 0.2, ny),
        prior_lo=-rng.uniform(0.5, 1.0, n),
        prior_hi=rng.uniform(0.5, 1.0, n),
        C=C,
    )
    As = [np.eye(n) + 0.1 * rng.normal(size=(n, n)) for _ in range(T)]  # time-varying model
    Bs = [rng.normal(size=(n, nu)) for _ in range(T)]
    us = [rng.normal(size=nu) for _ in range(T)]
    ys = [rng.normal(size=ny) for _ in range(T)]
    kf = KF(s)
    kf.initial()
    for A, B, u, y in zip(As, Bs, us, ys, strict=True):
        est = kf.step(u, A, B, y)
    m0 = 0.5 * (s.prior_lo + s.prior_hi)
    P0 = np.diag((0.5 * (s.prior_hi - s.prior_lo)) ** 2 / 3)
    Bus = [B @ u for B, u in zip(Bs, us, strict=True)]
    mean, cov = batch_wls(m0, P0, As, Bus, C, ys, np.diag(s.rho**2 / 3), np.diag(s.r**2 / 3))
    np.testing.assert_allclose(est.x_hat, mean, rtol=1e-9, atol=1e-10)
    np.testing.assert_allclose(kf.P, cov, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(est.x_hi - est.x_hat, 3 * np.sqrt(np.diag(cov)), rtol=1e-8)
