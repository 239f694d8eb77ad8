"""Constraints of the MPC as values, and which solver supports which.

A constraint is a small frozen value held in ``MPCSettings.constraints``; a solver class
declares the constraint types it keeps in ``SUPPORTS`` (a frozenset of types), and the choice
of solver (:func:`ubfmpc.mpc.solver_for`, the config's check) reads that declaration, nowhere
else. Adding a constraint type is its class here and the ``SUPPORTS`` of the solvers that keep
it.

Types (an extension beyond the paper, which has no constraints):

- :class:`InputBox` — ``lower ≤ u_{k+j} ≤ upper`` (nu,) on every step j = 0 … N−1 of the
  horizon [the plant's input unit, N·m for the robot]; ``±inf`` leaves a side open.
  ``controller.u_max`` is the symmetric ``InputBox(−u_max, u_max)``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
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
class InputBox:
    """``lower ≤ u_{k+j} ≤ upper`` for j = 0 … N−1 (each (nu,), or a scalar for every input)."""

    kind: ClassVar[str] = "input"  # the name users know it by (messages, config)
    lower: np.ndarray
    upper: np.ndarray

    @classmethod
    def symmetric(cls, u_max: object) -> InputBox:
        """``|u_{k+j}| ≤ u_max`` (``controller.u_max``)."""
        bound = np.array(u_max, dtype=float)
        return cls(-bound, bound)

    def sized(self, nu: int) -> InputBox:
        """This box with both sides as (nu,) vectors; ValueError if they do not fit or cross."""
        lo = _side("input lower bound", self.lower, nu)
        hi = _side("input upper bound", self.upper, nu)
        if np.any(lo >= hi):
            raise ValueError(f"input bounds: lower must be below upper, got {lo} and {hi}")
        return InputBox(lo, hi)


#: Every constraint type (a union as the types grow).
Constraint = InputBox


def input_bounds(
    constraints: Iterable[Constraint], nu: int
) -> tuple[np.ndarray, np.ndarray] | None:
    """The intersection of the :class:`InputBox` constraints as ``(lower, upper)`` (nu,) each,
    or None when there is none."""
    boxes = [c.sized(nu) for c in constraints if isinstance(c, InputBox)]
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
