"""Discretisation of the linear-like model and integration of the nonlinear plant.

* ZOH (default, docs/robot.md §7): ``expm([[A_c, B_c], [0, 0]] Ts) = [[A_d, B_d], [0, I]]`` —
  exact for the frozen ``A_c, B_c`` (paper eq. 30; step 2 of the closed loop). The matrix
  exponential is Higham's scaling-and-squaring Padé method (SIAM J. Matrix Anal. Appl. 26(4),
  2005, Alg. 2.3), compiled with numba because it runs every control step.
* Forward Euler: ``A_d = I + Ts A_c``, ``B_d = Ts B_c``.
* RK4 integration of any plant's nonlinear model ẋ = F(x, u) (paper eq. 29) over one sampling
  period with the input held (zero-order hold) and ``substeps`` classical Runge–Kutta steps; the
  global error is O(h⁴), h = Ts/substeps. (The robot brings its own compiled RK4 with the same
  arithmetic, :meth:`ubfmpc.plants.pkm4rrr.PKM.step`.)
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numba import njit

DISCRETIZATIONS = ("zoh", "euler")

# Higham (2005), Table 2.3: largest ‖A‖₁ for which the [m/m] Padé approximant is accurate to
# double precision, and the coefficients b_j of the Padé numerators.
_THETA = np.array([1.495585217958292e-2, 2.539398330063230e-1, 9.504178996162932e-1,
                   2.097847961257068e0, 5.371920351148152e0])  # fmt: skip
_PADE = (
    np.array([120.0, 60.0, 12.0, 1.0]),
    np.array([30240.0, 15120.0, 3360.0, 420.0, 30.0, 1.0]),
    np.array([17297280.0, 8648640.0, 1995840.0, 277200.0, 25200.0, 1512.0, 56.0, 1.0]),
    np.array([17643225600.0, 8821612800.0, 2075673600.0, 302702400.0, 30270240.0, 2162160.0,
              110880.0, 3960.0, 90.0, 1.0]),
    np.array([64764752532480000.0, 32382376266240000.0, 7771770303897600.0,
              1187353796428800.0, 129060195264000.0, 10559470521600.0, 670442572800.0,
              33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0]),
)  # fmt: skip


@njit(cache=True)
def _pade(A, b):
    """r_m(A) = (V − U)⁻¹ (V + U), U = A Σ_odd b_j A^{j−1}, V = Σ_even b_j A^j (m ≤ 9)."""
    n = A.shape[0]
    eye = np.eye(n)
    A2 = A @ A
    P = eye.copy()
    U = b[1] * eye
    V = b[0] * eye
    for j in range(1, (b.shape[0] + 1) // 2):
        P = P @ A2
        U = U + b[2 * j + 1] * P if 2 * j + 1 < b.shape[0] else U
        V = V + b[2 * j] * P
    U = A @ U
    return np.linalg.solve(V - U, V + U)


@njit(cache=True)
def expm(A, theta, b3, b5, b7, b9, b13):
    """The matrix exponential e^A by scaling and squaring with Padé [m/m], m ∈ {3,5,7,9,13}."""
    norm = np.abs(A).sum(axis=0).max()
    if norm <= theta[0]:
        return _pade(A, b3)
    if norm <= theta[1]:
        return _pade(A, b5)
    if norm <= theta[2]:
        return _pade(A, b7)
    if norm <= theta[3]:
        return _pade(A, b9)
    s = max(0, int(np.ceil(np.log2(norm / theta[4]))))
    A = A / 2.0**s
    n = A.shape[0]
    eye = np.eye(n)
    A2 = A @ A
    A4 = A2 @ A2
    A6 = A2 @ A4
    b = b13
    U = A @ (A6 @ (b[13] * A6 + b[11] * A4 + b[9] * A2)
             + b[7] * A6 + b[5] * A4 + b[3] * A2 + b[1] * eye)  # fmt: skip
    V = A6 @ (b[12] * A6 + b[10] * A4 + b[8] * A2) + b[6] * A6 + b[4] * A4 + b[2] * A2 + b[0] * eye
    R = np.ascontiguousarray(np.linalg.solve(V - U, V + U))
    for _ in range(s):
        R = R @ R
    return R


@njit(cache=True)
def _zoh(Ac, Bc, Ts, theta, b3, b5, b7, b9, b13):
    n, m = Bc.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = Ac * Ts
    aug[:n, n:] = Bc * Ts
    E = expm(aug, theta, b3, b5, b7, b9, b13)
    return E[:n, :n].copy(), E[:n, n:].copy()


def matrix_exponential(A: np.ndarray) -> np.ndarray:
    """e^A (n, n) by Higham's scaling-and-squaring Padé method."""
    return expm(np.ascontiguousarray(A, dtype=float), _THETA, *_PADE)


def zoh(Ac: np.ndarray, Bc: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation via the augmented matrix exponential.

    Ac (n, n), Bc (n, m), Ts [s] → A_d (n, n), B_d (n, m).
    """
    return _zoh(Ac, Bc, float(Ts), _THETA, *_PADE)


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
    derivative: Callable[[np.ndarray, np.ndarray], np.ndarray],
    x: np.ndarray,
    u: np.ndarray,
    Ts: float,
    substeps: int,
) -> np.ndarray:
    """Integrate ``ẋ = derivative(x, u)`` over [0, Ts] with u held, by ``substeps`` classical
    RK4 steps of h = Ts/substeps (global error O(h⁴)); x (n,), u (nu,) → x(Ts) (n,).

    Any plant's ``derivative`` (plain numpy is fine); exceptions it raises propagate, and a
    derivative of another shape than x is a ValueError at once (broadcast through the stages, it
    would grow by a dimension per call).
    """
    x = np.array(x, dtype=float)
    u = np.asarray(u, dtype=float)
    h = Ts / substeps

    def f(z: np.ndarray) -> np.ndarray:
        dz = np.asarray(derivative(z, u), dtype=float)
        if dz.shape != x.shape:
            raise ValueError(f"derivative returned shape {dz.shape}, expected {x.shape}")
        return dz

    for _ in range(int(substeps)):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
