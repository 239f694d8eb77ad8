"""Any linear time-invariant plant ``ẋ = A x + B u``, ``y = C x`` (continuous time).

The linear-like form is the system itself, ``A_c(x) = A``, ``B_c(x) = B`` (paper eq. 30 with no
state dependence), so the model update's ZOH discretisation is exact and the MPC's prediction
model has no mismatch with the plant beyond the disturbances.

An unstable ``A`` with too little input to hold it diverges: ``state_bound`` (one number or n)
bounds ``|x_i|``; without it the loop's default bound applies
(:func:`ubfmpc.plants.base.default_state_bound`: 10⁶ × the reference's and x0's scale).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .base import name_problem


def _matrix(name: str, value: object, rows: int | None, cols: int | None) -> np.ndarray:
    try:
        M = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected a matrix of numbers (a list of equal rows)") from None
    if M.ndim != 2 or M.size == 0:
        raise ValueError(f"{name}: expected a non-empty matrix (a list of rows)")
    if not np.all(np.isfinite(M)):
        where = [int(i) for i in np.argwhere(~np.isfinite(M))[0]]
        raise ValueError(f"{name}: expected finite numbers, got {M[tuple(where)]} at {where}")
    r, c = M.shape
    if rows is not None and r != rows:
        raise ValueError(f"{name}: expected {rows} rows (n, the size of A), got {r}")
    if cols is not None and c != cols:
        raise ValueError(f"{name}: expected {cols} columns (n, the size of A), got {c}")
    M.flags.writeable = False
    return M


def _labels(name: str, value: Sequence[str] | None, size: int, stem: str) -> tuple[str, ...]:
    """``value`` as ``size`` strings; by default ``stem1 …`` (names) or ``""`` (units)."""
    if value is None:
        return tuple(f"{stem}{i + 1}" if stem else "" for i in range(size))
    if isinstance(value, str) or len(value) != size:
        raise ValueError(f"{name}: expected a list of {size} strings, got {value!r:.60}")
    labels = tuple(str(v) for v in value)
    problem = name_problem(labels) if stem else None
    if problem:
        raise ValueError(f"{name}: {problem}")
    return labels


def _bound(value: object, n: int) -> np.ndarray | None:
    """``state_bound`` as n numbers > 0 (one number: the same for every state), or None."""
    if value is None:
        return None
    try:
        b = np.array(value, dtype=float)
    except (TypeError, ValueError):
        b = np.array([np.nan])
    b = np.full(n, float(b)) if b.ndim == 0 else b
    if b.shape != (n,) or not np.all(b > 0):
        raise ValueError(f"state_bound: expected one number or {n} numbers > 0, got {value!r:.60}")
    b.flags.writeable = False
    return b


class LTI:
    """The plant ``ẋ = A x + B u``, ``y = C x``.

    Parameters
    ----------
    A : array_like, shape (n, n)   [1/s]
    B : array_like, shape (n, nu)  [state unit / (input unit · s)]
    C : array_like, shape (ny, n)
    state_names, input_names, output_names : optional names (default ``x1 …``, ``u1 …``,
        ``y1 …``; identifiers, unique); state_units, input_units, output_units : optional
        units (default ``""``).
    state_bound : optional ``|x_i|`` beyond which the run stops as diverged, one number or n
        (default ``None``: the loop's default bound).
    """

    def __init__(
        self,
        A: object,
        B: object,
        C: object,
        state_names: Sequence[str] | None = None,
        input_names: Sequence[str] | None = None,
        output_names: Sequence[str] | None = None,
        state_units: Sequence[str] | None = None,
        input_units: Sequence[str] | None = None,
        output_units: Sequence[str] | None = None,
        state_bound: object = None,
    ) -> None:
        self.A = _matrix("A", A, None, None)
        n = self.A.shape[0]
        if self.A.shape[1] != n:
            raise ValueError(f"A: expected a square matrix, got shape {self.A.shape}")
        self.B = _matrix("B", B, n, None)
        self.C = _matrix("C", C, None, n)
        nu, ny = self.B.shape[1], self.C.shape[0]
        self.state_names = _labels("state_names", state_names, n, "x")
        self.input_names = _labels("input_names", input_names, nu, "u")
        self.output_names = _labels("output_names", output_names, ny, "y")
        self.state_units = _labels("state_units", state_units, n, "")
        self.input_units = _labels("input_units", input_units, nu, "")
        self.output_units = _labels("output_units", output_units, ny, "")
        self.state_bound = _bound(state_bound, n)

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A_c = A (n, n), B_c = B (n, nu), whatever x."""
        return self.A, self.B

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = A x + B u (n,)."""
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float)
