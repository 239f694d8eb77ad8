"""Sets of states: what an estimator knows besides its point estimate.

Every set keeps the :class:`ConvexSet` protocol — its ``centre``, its interval ``hull()``, the
support function ``support(v) = max_{x ∈ S} vᵀx`` and ``contains(x)`` — which is all that the
archive (the hull's edges), the plots and the controller's constraint tightening need. Two kinds
so far:

- :class:`Box` — ``{x : lo ≤ x ≤ hi}``, the UBF's and WIN's set; ``h(v) = vᵀc + |v|ᵀd`` with the
  centre ``c = (lo + hi)/2`` and the radius ``d = (hi − lo)/2``.
- :class:`Ellipsoid` — ``{x : (x − c)ᵀ P⁻¹ (x − c) ≤ κ²}``, the Kalman filter's κσ region;
  ``h(v) = vᵀc + κ √(vᵀPv)``; its hull is the band ``c ± κ √diag P``.

A direction ``v`` is one vector (n,) or the columns of a matrix (n, m); ``support`` returns a
float or an (m,) array.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class ConvexSet(Protocol):
    """A compact convex set of states (module docstring)."""

    @property
    def centre(self) -> np.ndarray: ...

    def hull(self) -> Box: ...

    def support(self, v: np.ndarray) -> np.ndarray | float: ...

    def contains(self, x: np.ndarray, tol: float = 0.0) -> bool: ...


@dataclass(slots=True)
class Box:
    """The box ``lo ≤ x ≤ hi`` (each (n,)); ``lo ≤ hi`` is the caller's to keep.

    A value, never changed after it is made; not a frozen dataclass only because the UBF and
    WIN make one every step and a frozen one costs 0.67 µs to build where this costs 0.26 µs
    (≈ 5 % of a paper-mode UBF step)."""

    lo: np.ndarray
    hi: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """(lo + hi)/2, (n,)."""
        return 0.5 * (self.lo + self.hi)

    @property
    def radius(self) -> np.ndarray:
        """(hi − lo)/2, (n,)."""
        return 0.5 * (self.hi - self.lo)

    def hull(self) -> Box:
        """The box itself."""
        return self

    def support(self, v: np.ndarray) -> np.ndarray | float:
        """h(v) = vᵀc + |v|ᵀd."""
        v = np.asarray(v, dtype=float)
        return v.T @ self.centre + np.abs(v).T @ self.radius

    def contains(self, x: np.ndarray, tol: float = 0.0) -> bool:
        """lo − tol ≤ x ≤ hi + tol componentwise."""
        x = np.asarray(x, dtype=float)
        return bool(np.all(x >= self.lo - tol) and np.all(x <= self.hi + tol))


@dataclass(frozen=True)
class Ellipsoid:
    """``(x − c)ᵀ P⁻¹ (x − c) ≤ κ²`` with centre c (n,), shape P (n, n) symmetric positive
    semidefinite, and scale κ (``kappa``, e.g. 3 for a 3σ region of a Gaussian with covariance P).
    """

    c: np.ndarray
    P: np.ndarray
    kappa: float

    @property
    def centre(self) -> np.ndarray:
        """c, (n,)."""
        return self.c

    def hull(self) -> Box:
        """The band c ± κ √diag P (negative diagonal entries from rounding count as 0)."""
        band = self.kappa * np.sqrt(np.maximum(np.diag(self.P), 0.0))
        return Box(self.c - band, self.c + band)

    def support(self, v: np.ndarray) -> np.ndarray | float:
        """h(v) = vᵀc + κ √(vᵀPv)."""
        v = np.asarray(v, dtype=float)
        quad = np.einsum("i...,ij,j...->...", v, self.P, v)
        return v.T @ self.c + self.kappa * np.sqrt(np.maximum(quad, 0.0))

    def contains(self, x: np.ndarray, tol: float = 0.0) -> bool:
        """(x − c)ᵀ P⁺ (x − c) ≤ (κ + tol)², P⁺ the pseudo-inverse (a flat ellipsoid contains
        only points in the range of P)."""
        e = np.asarray(x, dtype=float) - self.c
        z, *_ = np.linalg.lstsq(self.P, e, rcond=None)
        in_range = np.allclose(self.P @ z, e, atol=1e-12 + tol)
        return bool(in_range and e @ z <= (self.kappa + tol) ** 2)


@dataclass(frozen=True)
class Zonotope:
    """The zonotope ``⟨c, G⟩ = {c + G ξ : ‖ξ‖∞ ≤ 1}`` with centre c (n,) and generators G (n, q),
    optionally cut by a box: the set is ``⟨c, G⟩ ∩ bound`` when ``bound`` is given.

    Closed under linear maps, ``M⟨c, G⟩ = ⟨M c, M G⟩``, and Minkowski sums,
    ``⟨c₁, G₁⟩ ⊕ ⟨c₂, G₂⟩ = ⟨c₁ + c₂, [G₁ G₂]⟩`` (:meth:`linear_map`, :meth:`plus`; both drop the
    bound). Without a bound ``h(v) = vᵀc + ‖Gᵀv‖₁`` and the hull is ``c ± |G| 𝟙``; with one, the
    hull is that band cut by the bound and ``support`` is ``min(h_Z(v), h_bound(v))``, an upper
    bound of the exact support of the intersection (an LP), which is what a conservative use (a
    constraint tightening) needs. The zonotope filter (``estimators.zono``) reports its set this
    way: the zonotope and the box it keeps beside it.
    """

    c: np.ndarray
    G: np.ndarray
    bound: Box | None = None

    @classmethod
    def from_box(cls, box: Box) -> Zonotope:
        """The box as a zonotope: ``⟨(lo + hi)/2, diag((hi − lo)/2)⟩``."""
        return cls(box.centre, np.diag(box.radius))

    @property
    def centre(self) -> np.ndarray:
        """c, (n,)."""
        return self.c

    def hull(self) -> Box:
        """The band ``c ± |G| 𝟙`` (row sums of |G|), cut by the bound when there is one."""
        band = np.abs(self.G).sum(axis=1)
        lo, hi = self.c - band, self.c + band
        if self.bound is not None:
            lo, hi = np.maximum(lo, self.bound.lo), np.minimum(hi, self.bound.hi)
        return Box(lo, hi)

    def support(self, v: np.ndarray) -> np.ndarray | float:
        """``h(v) = vᵀc + ‖Gᵀv‖₁``; with a bound, ``min(h(v), h_bound(v))`` (class docstring)."""
        v = np.asarray(v, dtype=float)
        h = v.T @ self.c + np.abs(self.G.T @ v).sum(axis=0)
        return h if self.bound is None else np.minimum(h, self.bound.support(v))

    def contains(self, x: np.ndarray, tol: float = 0.0) -> bool:
        """∃ξ: ‖ξ‖∞ ≤ 1 + tol, ‖G ξ − (x − c)‖∞ ≤ tol (an LP, solved by HiGHS: for tests and
        checks, not for a loop), and x in the bound (± tol) when there is one."""
        from scipy.optimize import linprog

        x = np.asarray(x, dtype=float)
        if self.bound is not None and not self.bound.contains(x, tol):
            return False
        e = x - self.c
        q = self.G.shape[1]
        if q == 0:
            return bool(np.all(np.abs(e) <= tol))
        res = linprog(
            np.zeros(q),
            A_ub=np.vstack((self.G, -self.G)),
            b_ub=np.r_[e + tol, tol - e],
            bounds=[(-1.0 - tol, 1.0 + tol)] * q,
            method="highs",
        )
        return bool(res.status == 0)

    def linear_map(self, M: np.ndarray) -> Zonotope:
        """``M Z = ⟨M c, M G⟩`` for M (m, n) (the bound is dropped)."""
        return Zonotope(M @ self.c, M @ self.G)

    def plus(self, other: Zonotope | Box) -> Zonotope:
        """The Minkowski sum ``Z ⊕ other = ⟨c + c', [G G']⟩`` (a box enters as its zonotope;
        the bounds are dropped)."""
        z = Zonotope.from_box(other) if isinstance(other, Box) else other
        return Zonotope(self.c + z.c, np.hstack((self.G, z.G)))
