"""Discretisation of the linear-like model and integration of the nonlinear plant.

* ZOH (default, notes §7): ``expm([[A_c, B_c], [0, 0]] Ts) = [[A_d, B_d], [0, I]]`` — exact for
  the frozen ``A_c, B_c`` (paper eq. 30, DESIGN §1 step 2).
* Forward Euler: ``A_d = I + Ts A_c``, ``B_d = Ts B_c``.
* RK4 integration of the nonlinear model ẋ = F(x, u) (paper eq. 29) over one sampling period
  with the input held (zero-order hold) and ``substeps`` classical Runge–Kutta steps.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import expm

DISCRETIZATIONS = ("zoh", "euler")


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation via the augmented matrix exponential.

    Ac (n, n), Bc (n, m), Ts [s] → A_d (n, n), B_d (n, m).
    """
    n, m = Bc.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = Ac
    aug[:n, n:] = Bc
    E = expm(aug * Ts)
    return E[:n, :n], E[:n, n:]


def euler(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward-Euler discretisation A_d = I + Ts A_c, B_d = Ts B_c."""
    return np.eye(Ac.shape[0]) + Ts * Ac, Ts * Bc


def discretizer(method: str) -> Callable[[np.ndarray, np.ndarray, float], tuple]:
    """The discretisation function named ``method`` (one of :data:`DISCRETIZATIONS`)."""
    if method == "zoh":
        return zoh
    if method == "euler":
        return euler
    raise ValueError(f"unknown discretization {method!r}; expected one of {DISCRETIZATIONS}")


def rk4(
    deriv: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x: np.ndarray,
    u: np.ndarray,
    Ts: float,
    substeps: int,
) -> np.ndarray:
    """Integrate ẋ = deriv(x, u) over [0, Ts] with u held, by ``substeps`` RK4 steps.

    The local error is O(h⁵) and the global error O(h⁴), h = Ts/substeps, so halving h
    divides the error by ≈16.
    """
    h = Ts / substeps
    for _ in range(substeps):
        k1 = deriv(x, u)
        k2 = deriv(x + 0.5 * h * k1, u)
        k3 = deriv(x + 0.5 * h * k2, u)
        k4 = deriv(x + h * k3, u)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
