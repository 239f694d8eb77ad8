"""Constraints of the MPC as values, their rows on one stage, and which solver supports which.

A constraint is a small frozen value held in ``MPCSettings.constraints``; a solver class
declares the constraint types it keeps in ``SUPPORTS`` (a frozenset of types), and the choice
of solver (:func:`ubfmpc.mpc.solver_for`, the config's check) reads that declaration, nowhere
else. Adding a constraint type is its class here, its rows in :func:`stage_rows` and the
``SUPPORTS`` of the solvers that keep it.

Types (an extension beyond the paper, which has no constraints), each on every step of the
horizon, ``±inf`` leaving a side open:

- :class:`InputBox` — ``lower ≤ u_{k+j} ≤ upper`` (nu,), j = 0 … N−1 [the plant's input unit,
  N·m for the robot]. ``controller.u_max`` is the symmetric ``InputBox(−u_max, u_max)``.
- :class:`InputRate` — ``lower ≤ u_{k+j} − u_{k+j−1} ≤ upper`` (nu,), j = 0 … N−1; the first
  against u_{k−1}, the input applied at the previous step (zero before the first step).
- :class:`OutputBound` — ``lower ≤ C x_{k+j} ≤ upper`` (ny,), j = 1 … N, or with
  ``relative=True`` the corridor ``lower ≤ C x_{k+j} − w_{k+j} ≤ upper`` around the reference.
- :class:`StateBound` — ``lower ≤ x_{k+j} ≤ upper`` (n,), j = 1 … N.

Each is hard unless it carries a :class:`Soft`: then each of its rows gets a slack s ≥ 0,
``lower − s ≤ row ≤ upper + s``, and the cost gains ``weight·s + quadratic·s²`` (an exact ℓ1
penalty: with ``weight`` above the largest multiplier of the hard problem, the soft problem has
the hard solution whenever that is feasible).

All constraints of a horizon are lowered to the same rows on every stage j = 0 … N−1
(:class:`StageRows`):

    lo_j ≤ E_u u_j + E_p u_{j−1} + E_x x_{j+1} ≤ hi_j,     lo_j = lo + E_w w_{j+1}, hi_j likewise,

with u_j = u_{k+j}, x_{j+1} = x_{k+j+1} the predicted state and w_{j+1} = w_{k+j+1} the preview.
The condensed solver substitutes x_{j+1} = A^{j+1} x̂ + Σ_{i≤j} A^{j−i} B u_i; the stage-wise
solver substitutes x_{j+1} = A x_j + B u_j and keeps u_{j−1} as part of its stage state.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np


def _side(name: str, value: object, size: int) -> np.ndarray:
    """``value`` (a scalar or ``size`` values) as a read-only float vector of length ``size``."""
    v = np.array(value, dtype=float).reshape(-1)
    if v.size == 1:
        v = np.full(size, v[0])
    if v.shape != (size,) or np.any(np.isnan(v)):
        raise ValueError(f"{name}: expected a number or {size} numbers, got {value!r}")
    v.flags.writeable = False
    return v


@dataclass(frozen=True)
class Soft:
    """A soft constraint's penalty: ``weight·s + quadratic·s²`` per row of slack s ≥ 0, added
    to the cost J of eq. 13 (in the cost's own units; ``weight`` > 0)."""

    weight: float
    quadratic: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.weight) and self.weight > 0.0):
            raise ValueError(f"soft weight must be a positive number, got {self.weight!r}")
        if not (np.isfinite(self.quadratic) and self.quadratic >= 0.0):
            raise ValueError(f"soft quadratic must be ≥ 0, got {self.quadratic!r}")


#: The penalty a hard constraint other than an input box gets when the hard problem of a step is
#: infeasible (the fallback; input boxes stay hard, they are physical). Large against the
#: costs of eq. 13 at the paper's weights (J ≈ 1e-4 … 1e2), so the fallback minimises the
#: violation first.
FALLBACK = Soft(weight=1.0e6)


@dataclass(frozen=True)
class _Bounds:
    """``lower ≤ v ≤ upper`` on a vector v the subclass names, hard or soft."""

    kind: ClassVar[str]
    lower: np.ndarray
    upper: np.ndarray
    soft: Soft | None = None

    def _size(self, n: int, nu: int, ny: int) -> int:
        raise NotImplementedError

    def sized(self, n: int, nu: int, ny: int) -> _Bounds:
        """This constraint with both sides as vectors of its size; ValueError if they do not fit
        or cross."""
        size = self._size(n, nu, ny)
        lo = _side(f"{self.kind} lower bound", self.lower, size)
        hi = _side(f"{self.kind} upper bound", self.upper, size)
        if np.any(lo > hi) or np.any(lo == np.inf) or np.any(hi == -np.inf):
            raise ValueError(f"{self.kind} bounds: lower must not exceed upper, got {lo} and {hi}")
        return type(self)(**{**self.__dict__, "lower": lo, "upper": hi})


@dataclass(frozen=True)
class InputBox(_Bounds):
    """``lower ≤ u_{k+j} ≤ upper`` for j = 0 … N−1 (each (nu,), or a scalar for every input)."""

    kind: ClassVar[str] = "input"  # the name users know it by (messages, config)

    @classmethod
    def symmetric(cls, u_max: object) -> InputBox:
        """``|u_{k+j}| ≤ u_max`` (``controller.u_max``)."""
        bound = np.array(u_max, dtype=float)
        return cls(-bound, bound)

    def _size(self, n: int, nu: int, ny: int) -> int:
        return nu


@dataclass(frozen=True)
class InputRate(_Bounds):
    """``lower ≤ u_{k+j} − u_{k+j−1} ≤ upper`` for j = 0 … N−1 (nu,), u_{k−1} the applied input."""

    kind: ClassVar[str] = "input_rate"

    def _size(self, n: int, nu: int, ny: int) -> int:
        return nu


@dataclass(frozen=True)
class OutputBound(_Bounds):
    """``lower ≤ C x_{k+j} (− w_{k+j} if relative) ≤ upper`` for j = 1 … N (ny,)."""

    kind: ClassVar[str] = "output"
    relative: bool = False

    def _size(self, n: int, nu: int, ny: int) -> int:
        return ny


@dataclass(frozen=True)
class StateBound(_Bounds):
    """``lower ≤ x_{k+j} ≤ upper`` for j = 1 … N (n,)."""

    kind: ClassVar[str] = "state"

    def _size(self, n: int, nu: int, ny: int) -> int:
        return n


#: Every constraint type.
Constraint = InputBox | InputRate | OutputBound | StateBound
CONSTRAINT_TYPES: dict[str, type[_Bounds]] = {
    t.kind: t for t in (InputBox, InputRate, OutputBound, StateBound)
}


@dataclass(frozen=True)
class StageRows:
    """The rows of all constraints on one stage j (module docstring), the same for j = 0 … N−1.

    ``lo_j ≤ E_u u_j + E_p u_{j−1} + E_x x_{j+1} ≤ hi_j``, ``lo_j = lo + E_w w_{j+1}``.

    Attributes (m rows; rows open on both sides are left out)
    ----------
    E_u, E_p : ndarray, shape (m, nu)
    E_x : ndarray, shape (m, n)
    E_w : ndarray, shape (m, ny)
        Reference shift of the bounds (the corridor of a relative output bound).
    lo, hi : ndarray, shape (m,)
        ``-inf`` / ``inf`` where a side is open.
    weight, quadratic : ndarray, shape (m,)
        The soft penalty of each row; weight 0 for a hard row.
    source : ndarray of int, shape (m,)
        Index of the row's constraint in the tuple given to :func:`stage_rows`.
    kinds : tuple of str
        The kind of each constraint of that tuple.
    """

    E_u: np.ndarray
    E_p: np.ndarray
    E_x: np.ndarray
    E_w: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    weight: np.ndarray
    quadratic: np.ndarray
    source: np.ndarray
    kinds: tuple[str, ...] = field(default=())

    @property
    def m(self) -> int:
        """Rows per stage."""
        return int(self.lo.size)

    @functools.cached_property
    def with_state(self) -> np.ndarray:
        """Indices of the rows with a state part (E_x ≠ 0): output and state rows, those that
        tightening moves."""
        return np.flatnonzero(np.any(self.E_x != 0.0, axis=1))

    @property
    def hard(self) -> np.ndarray:
        """(m,) bool: the hard rows."""
        return self.weight == 0.0

    def bounds(self, W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(lo_j, hi_j)`` for j = 0 … N−1, each (N, m), from the preview W (N, ny) of w_{k+1} …
        w_{k+N}."""
        shift = W @ self.E_w.T
        return self.lo + shift, self.hi + shift

    def active_constraints(self, row_active: np.ndarray) -> np.ndarray:
        """(number of constraints,) bool: constraint c has an active row on some stage, from
        ``row_active`` (N, m) bool, a plan's active rows (:attr:`MPCSolution.active`)."""
        active = np.zeros(len(self.kinds), dtype=bool)
        active[self.source[np.any(row_active, axis=0)]] = True
        return active

    def fallback(self) -> StageRows:
        """These rows with every hard row that is not an input box made soft with
        :data:`FALLBACK` (the problem a step falls back to when the hard one is infeasible)."""
        soften = self.hard & (np.asarray([self.kinds[s] for s in self.source]) != "input")
        weight = np.where(soften, FALLBACK.weight, self.weight)
        quadratic = np.where(soften, FALLBACK.quadratic, self.quadratic)
        return dataclasses.replace(self, weight=weight, quadratic=quadratic)

    def values(self, u: np.ndarray, u_prev: np.ndarray, x_next: np.ndarray) -> np.ndarray:
        """``E_u u + E_p u_prev + E_x x_next`` for steps stacked on the first axis: u, u_prev
        (T, nu), x_next (T, n) → (T, m)."""
        return u @ self.E_u.T + u_prev @ self.E_p.T + x_next @ self.E_x.T

    def violation(self, values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        """How far ``values`` (T, m) lie outside ``[lo, hi]`` (T, m each): ≥ 0, 0 inside."""
        return np.maximum(np.maximum(lo - values, values - hi), 0.0)


def stage_rows(constraints: Iterable[Constraint], C: np.ndarray, nu: int) -> StageRows:
    """The constraints as the rows of one stage (:class:`StageRows`), sized by C (ny, n) and nu.

    Raises ValueError for sides of the wrong size or crossing bounds."""
    C = np.asarray(C, dtype=float)
    ny, n = C.shape
    blocks: list[tuple[np.ndarray, ...]] = []
    kinds: list[str] = []
    for index, constraint in enumerate(constraints):
        c = constraint.sized(n, nu, ny)
        kinds.append(c.kind)
        size = c._size(n, nu, ny)
        E_u, E_p = np.zeros((size, nu)), np.zeros((size, nu))
        E_x, E_w = np.zeros((size, n)), np.zeros((size, ny))
        if isinstance(c, InputBox):
            E_u[:] = np.eye(nu)
        elif isinstance(c, InputRate):
            E_u[:], E_p[:] = np.eye(nu), -np.eye(nu)
        elif isinstance(c, OutputBound):
            E_x[:] = C
            if c.relative:
                E_w[:] = np.eye(ny)
        else:
            E_x[:] = np.eye(n)
        keep = np.isfinite(c.lower) | np.isfinite(c.upper)
        soft = c.soft  # None: a hard row, weight 0
        weight = np.full(size, 0.0 if soft is None else soft.weight)
        quad = np.full(size, 0.0 if soft is None else soft.quadratic)
        rows = (E_u, E_p, E_x, E_w, c.lower, c.upper, weight, quad, np.full(size, index))
        blocks.append(tuple(a[keep] for a in rows))
    empty = (np.zeros((0, nu)), np.zeros((0, nu)), np.zeros((0, n)), np.zeros((0, ny)))
    blocks.append((*empty, *(np.zeros(0),) * 4, np.zeros(0, dtype=int)))  # sizes when none
    E_u, E_p, E_x, E_w, lo, hi, weight, quad, source = (
        np.concatenate([b[i] for b in blocks]) for i in range(9)
    )
    return StageRows(E_u, E_p, E_x, E_w, lo, hi, weight, quad, source.astype(int), tuple(kinds))


def input_bounds(
    constraints: Iterable[Constraint], nu: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The intersection of the hard :class:`InputBox` constraints as ``(lower, upper)`` (nu,)
    each, or None when there is none."""
    boxes = [c.sized(0, nu, 0) for c in constraints if isinstance(c, InputBox) and c.soft is None]
    if not boxes:
        return None
    lo = np.max([b.lower for b in boxes], axis=0)
    hi = np.min([b.upper for b in boxes], axis=0)
    if np.any(lo >= hi):
        raise ValueError(f"input bounds: the input boxes do not overlap ({lo} to {hi})")
    return lo, hi


def unsupported(constraints: Iterable[Constraint], supports: frozenset[type]) -> list[str]:
    """The kinds of the constraints in ``constraints`` whose type ``supports`` lacks (sorted)."""
    return sorted({c.kind for c in constraints if type(c) not in supports})
