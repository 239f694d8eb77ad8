"""Any linear time-invariant plant ``ẋ = A x + B u``, ``y = C x`` (continuous time).

The linear-like form is the system itself, ``A_c(x) = A``, ``B_c(x) = B`` (paper eq. 30 with no
state dependence), so the model update's ZOH discretisation is exact and the MPC's prediction
model has no mismatch with the plant beyond the disturbances.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _matrix(name: str, value: object, rows: int | None, cols: int | None) -> np.ndarray:
    M = np.array(value, dtype=float)
    if M.ndim != 2 or not np.all(np.isfinite(M)) or M.size == 0:
        raise ValueError(f"{name}: expected a non-empty finite matrix (a list of rows)")
    r, c = M.shape
    if (rows is not None and r != rows) or (cols is not None and c != cols):
        want = f"({rows if rows is not None else '·'}, {cols if cols is not None else '·'})"
        raise ValueError(f"{name}: expected shape {want}, got ({r}, {c})")
    M.flags.writeable = False
    return M


def _labels(name: str, value: Sequence[str] | None, size: int, stem: str) -> tuple[str, ...]:
    """``value`` as ``size`` strings; by default ``stem1 …`` (names) or ``""`` (units)."""
    if value is None:
        return tuple(f"{stem}{i + 1}" if stem else "" for i in range(size))
    if isinstance(value, str) or len(value) != size:
        raise ValueError(f"{name}: expected a list of {size} strings, got {value!r:.60}")
    return tuple(str(v) for v in value)


class LTI:
    """The plant ``ẋ = A x + B u``, ``y = C x``.

    Parameters
    ----------
    A : array_like, shape (n, n)   [1/s]
    B : array_like, shape (n, nu)  [state unit / (input unit · s)]
    C : array_like, shape (ny, n)
    state_names, input_names, output_names : optional names (default ``x1 …``, ``u1 …``,
        ``y1 …``); state_units, input_units, output_units : optional units (default ``""``).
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

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A_c = A (n, n), B_c = B (n, nu), whatever x."""
        return self.A, self.B

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ = A x + B u (n,)."""
        return self.A @ np.asarray(x, dtype=float) + self.B @ np.asarray(u, dtype=float)
