"""The contract every state estimator keeps: settings, the estimate record and the protocol.

Model (paper eq. 1, docs/estimators.md §1)::

    x_k = A_{k-1} x_{k-1} + B_{k-1} u_{k-1} + ν_k,   ν_k ~ U(−ρ, ρ)
    y_k = C x_k + n_k,                                n_k ~ U(−r, r)
    x_0 ~ U(prior_lo, prior_hi)

Timing convention (docs/estimators.md §2.9): ``initial()`` is the estimate at k = 0, the prior
centre and the prior box; ``y_0`` is **not** assimilated (the prior box is taken as already
conditioned on whatever was known at k = 0). Each ``step`` then advances k by one: it takes
``u_{k-1}``, the discrete model ``A_{k-1}, B_{k-1}`` and the new measurement ``y_k``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ubfmpc.sets import Box, ConvexSet


def _vector(name: str, value: np.ndarray, size: int | None = None) -> np.ndarray:
    """``value`` as a finite 1-D float array (of length ``size`` when given)."""
    v = np.array(value, dtype=float).reshape(-1)
    if size is not None and v.shape != (size,):
        raise ValueError(f"{name}: expected {size} values, got {v.size}")
    if not np.all(np.isfinite(v)):
        raise ValueError(f"{name}: values must be finite")
    return v


@dataclass(frozen=True)
class EstimatorSettings:
    """What every estimator needs besides the per-step model and data (each estimator's own
    options are its ``Options`` class, e.g. :class:`~ubfmpc.estimators.ubf.UBFOptions`).

    Attributes
    ----------
    rho : (n,) state-disturbance bound ρ > 0 (paper eq. 1), units of the state.
    r : (ny,) measurement-noise bound r > 0, units of the output.
    prior_lo, prior_hi : (n,) the prior box x_0 ∈ [prior_lo, prior_hi] (paper eq. 2).
    C : (ny, n) output matrix.

    Arrays are copied to float arrays and checked on construction.
    """

    rho: np.ndarray
    r: np.ndarray
    prior_lo: np.ndarray
    prior_hi: np.ndarray
    C: np.ndarray

    def __post_init__(self) -> None:
        C = np.array(self.C, dtype=float)
        if C.ndim != 2 or not np.all(np.isfinite(C)):
            raise ValueError(f"C: expected a finite (ny, n) matrix, got shape {C.shape}")
        ny, n = C.shape
        fields = {
            "C": C,
            "rho": _vector("rho", self.rho, n),
            "r": _vector("r", self.r, ny),
            "prior_lo": _vector("prior_lo", self.prior_lo, n),
            "prior_hi": _vector("prior_hi", self.prior_hi, n),
        }
        for name, value in fields.items():
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        if np.any(self.rho <= 0) or np.any(self.r <= 0):
            raise ValueError("rho and r must be positive")
        if np.any(self.prior_lo > self.prior_hi):
            raise ValueError("prior_lo must not exceed prior_hi")

    @property
    def n(self) -> int:
        """State dimension."""
        return self.C.shape[1]

    @property
    def ny(self) -> int:
        """Output dimension."""
        return self.C.shape[0]


@dataclass(frozen=True)
class Estimate:
    """One estimator output: the point estimate and the estimator's set.

    Attributes
    ----------
    x_hat : (n,) point estimate.
    set : the estimator's set of states (:mod:`ubfmpc.sets`: the UBF's and WIN's box, the
        Kalman filter's κσ ellipsoid); its hull always contains ``x_hat``.
    events : empty-intersection (UBF) or infeasible/failed-LP (WIN) events in this step.
    rho_hat : (n,) WIN only: the estimated bound θρ̄.
    r_hat : (ny,) WIN only: the estimated bound θr̄.
    extras : name → array, what else an estimator records at each step (the same names and
        shapes at every step, e.g. the zonotope filter's ``zono_centre``); the loop keeps each
        as a (T, …) trajectory in ``RunResult.extras`` (docs/archive.md).
    """

    x_hat: np.ndarray
    set: ConvexSet
    events: int
    rho_hat: np.ndarray | None = None
    r_hat: np.ndarray | None = None
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)

    @classmethod
    def point(cls, x: np.ndarray) -> Estimate:
        """The exact state ``x`` as an estimate (state feedback): the set is the point itself."""
        x = np.asarray(x, dtype=float)
        return cls(x, Box(x, x), 0)

    @property
    def x_lo(self) -> np.ndarray:
        """(n,) lower edge of the set's interval hull (what the archive records)."""
        return self.set.hull().lo

    @property
    def x_hi(self) -> np.ndarray:
        """(n,) upper edge of the set's interval hull."""
        return self.set.hull().hi


class Estimator(Protocol):
    """A recursive state estimator (see the module docstring for the timing convention).

    Built as ``Kind(settings, options)`` from the common :class:`EstimatorSettings` and its own
    options, an instance of its class attribute ``Options`` (a frozen dataclass of
    :mod:`ubfmpc.options`; the config section ``estimator.<kind>`` is built from it).
    """

    def initial(self) -> Estimate:
        """The estimate at k = 0: the prior centre and the prior box; also resets the estimator."""
        ...

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """One filter cycle: x_k from the previous state, u_{k-1} (nu,), A_{k-1} (n, n),
        B_{k-1} (n, nu) and y_k (ny,)."""
        ...


class EmptyIntersectionError(RuntimeError):
    """The data contradict the model or the bounds (raised with ``on_empty="raise"``)."""


def prior_estimate(
    settings: EstimatorSettings,
    rho_hat: np.ndarray | None = None,
    r_hat: np.ndarray | None = None,
) -> Estimate:
    """The k = 0 estimate shared by all estimators: prior centre and prior box, no events."""
    lo, hi = settings.prior_lo.copy(), settings.prior_hi.copy()
    return Estimate(0.5 * (lo + hi), Box(lo, hi), 0, rho_hat, r_hat)
