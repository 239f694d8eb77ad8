"""A zonotopic set-membership filter for the model of paper eq. 1.

The set of states consistent with the model and the data is kept as a zonotope
``Z = ⟨c, G⟩ = {c + G ξ : ‖ξ‖∞ ≤ 1}`` (c (n,), G (n, q)), which keeps the correlations that the
UBF's box loses to the wrapping effect; beside it the filter keeps a box B, and the estimate's set
is ``Z ∩ B`` (:class:`ubfmpc.sets.Zonotope` with ``bound = B``). One step k−1 → k:

1. **Time update** (exact for zonotopes; Alamo, Bravo & Camacho, Automatica 41(6), 2005)::

       Z⁻ = A Z ⊕ {B u} ⊕ [−ρ, ρ]:   c⁻ = A c + B u,   G⁻ = [A G, diag ρ]

2. **Measurement update**, one output row hᵢᵀ = C[i] at a time, strip
   ``Sᵢ = {x : |yᵢ − hᵢᵀ x| ≤ rᵢ}``. For every λ ∈ ℝⁿ (the family of Alamo et al. 2005)::

       ⟨c, G⟩ ∩ Sᵢ ⊆ ⟨c + λ (yᵢ − hᵢᵀ c), [(I − λ hᵢᵀ) G, rᵢ λ]⟩

   with λ the minimiser of the F-radius ‖[(I − λhᵢᵀ)G, rᵢλ]‖_F (the Frobenius norm of the new
   generator matrix; Combastel, Automatica 55, 2015, the Zonotopic Kalman Filter's gain)::

       λ = G Gᵀ hᵢ / (hᵢᵀ G Gᵀ hᵢ + rᵢ²)

   — a Kalman gain with P = G Gᵀ and R = rᵢ². The same λ minimises every weighted F-radius
   ‖W^{1/2}·‖_F (W ≻ 0 drops out of the stationarity condition), so the choice does not depend
   on the states' units. Rows in turn give exactly the joint update of all rows,
   ``⟨c + Λ(y − C c), [(I − ΛC) G, Λ diag r]⟩`` with ``Λ = GGᵀCᵀ(CGGᵀCᵀ + diag r²)⁻¹`` (the
   Kalman filter's sequential-processing identity), so the order of the rows changes only
   rounding.

3. **Order reduction** to at most ``order · n`` generators: Girard's method (HSCC 2005, LNCS
   3414): the ``q − order·n + n`` generators with the smallest ‖g‖₁ − ‖g‖∞ are replaced by
   the box diag(Σ |g|) that encloses their sum; the result encloses the input. The score is
   taken in coordinates scaled by the hull's half-widths (:func:`reduce_girard`), so that the
   choice does not depend on the states' units.

4. **The box.** B⁻ = (the UBF's interval time update of B, paper eq. 9–10) ∩ hull(Z⁻), then B⁺ =
   (B⁻ clipped by each strip) ∩ hull(Z⁺), the hull taken before the reduction. The clip of a box
   by one strip is its tight bounding box (closed form, :func:`clip_strip`; for a row with one
   non-zero entry, the UBF's clip of paper eq. 11). So for unit-row C (each output measures one
   state, as on the robot) the reported box is, at every step and on every coordinate, inside the
   paper-mode UBF's box on the same data (by induction: both updates are monotone in the box) and
   inside the zonotope's hull: never wider than what the measurements alone allow.

The point estimate is the centre c, projected onto B⁺ when it lies outside (the estimate's hull
must hold it; projection onto a box that holds the state never increases a coordinate's error).

Data that contradict the prediction (a strip that misses Z⁻, ``|yᵢ − hᵢᵀc⁻| > ‖G⁻ᵀhᵢ‖₁ + rᵢ``,
or an empty box) are an event, handled by ``ZonoOptions.on_empty`` as in the UBF
(docs/estimators.md §2.6): ``"raise"``, ``"skip"`` (keep the prediction) or ``"inflate_r"``
(redo the update with the least common inflation of r that makes both the zonotope and the box
meet the strips, two small LPs; if the box is still empty it restarts from the zonotope's hull).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numba import njit

from ubfmpc.estimators.base import (
    EmptyIntersectionError,
    Estimate,
    EstimatorSettings,
    prior_estimate,
)
from ubfmpc.estimators.ubf import FEAS_TOL, INFLATE_MARGIN, _close, _time_update, min_inflation
from ubfmpc.options import check_options
from ubfmpc.sets import Box, Zonotope


@dataclass(frozen=True)
class ZonoOptions:
    """The zonotope filter's own options (``estimator.zono`` in a config).

    The default order 20 is a measured trade-off: on a lightly damped two-mass system (positions
    measured, 20 s) the velocities' box over the second half is 0.50, 0.11, 0.06, 0.04, 0.04 of
    the paper-mode UBF's at orders 1, 5, 10, 20, 40 (no gain beyond 20), at ≈ 20 + 0.15·order·n
    µs a step (n = 6, ny = 3); docs/estimators.md §6.
    """

    order: int = field(
        default=20,
        metadata={"doc": "at most order·n generators (n the state dimension) after the "
                         "reduction; 1 keeps a box-like zonotope (docs/estimators.md §6)",
                  "ge": 1},
    )  # fmt: skip
    store_generators: bool = field(
        default=False,
        metadata={"doc": "archive the zonotope at every step: extras zono_centre (T, n) and "
                         "zono_generators (T, n, order·n), zero-padded (docs/archive.md)"},
    )  # fmt: skip
    on_empty: Literal["inflate_r", "skip", "raise"] = field(
        default="inflate_r",
        metadata={"doc": "policy when the data contradict the prediction (as the UBF's, "
                         "docs/estimators.md §2.6)"},
    )  # fmt: skip

    def __post_init__(self) -> None:
        check_options(self)


# --------------------------------------------------------------------------- the zonotope
#
# Numba kernels: the step runs every sample, and at n = 6, ny = 3 with 60 generators the same
# steps in numpy took ≈ 290 µs against ≈ 30 µs for these (numpy's per-call overhead on small
# arrays). Each is a pure function over arrays and can be called from Python.


@njit(cache=True)
def time_update(c, G, A, Bu, rho):
    """Exact time update ``A ⟨c, G⟩ ⊕ {B u} ⊕ [−ρ, ρ] = ⟨A c + B u, [A G, diag ρ]⟩``.

    Parameters: c (n,), G (n, q), A (n, n), Bu (n,) the input term B u, rho (n,) > 0.
    Returns (c⁻ (n,), G⁻ (n, q + n)).
    """
    n, q = G.shape
    c_new = Bu.copy()
    G_new = np.zeros((n, q + n))
    for i in range(n):
        for j in range(n):
            a = A[i, j]
            c_new[i] += a * c[j]  # A c + B u
            for k in range(q):
                G_new[i, k] += a * G[j, k]  # A G
        G_new[i, q + i] = rho[i]  # the disturbance box [−ρ, ρ]
    return c_new, G_new


@njit(cache=True)
def strip_update(c, G, h, y, r):
    """A zonotope enclosing ``⟨c, G⟩ ∩ {x : |y − hᵀx| ≤ r}`` (module docstring, step 2)::

        p = Gᵀh,   λ = G p / (pᵀp + r²),   c⁺ = c + λ (y − hᵀc),   G⁺ = [G − λ pᵀ, r λ]

    (the family of Alamo et al. 2005 with Combastel 2015's F-radius-minimal λ.)

    Parameters: c (n,), G (n, q), h (n,) the output row, y the measurement, r > 0 its bound.
    Returns (c⁺ (n,), G⁺ (n, q + 1)).
    """
    n, q = G.shape
    p = np.zeros(q)  # Gᵀh
    for j in range(n):
        if h[j] != 0.0:
            for k in range(q):
                p[k] += h[j] * G[j, k]
    lam = G @ p / (p @ p + r * r)  # λ = G Gᵀh / (hᵀG Gᵀh + r²)
    G_new = np.empty((n, q + 1))
    for i in range(n):
        for k in range(q):
            G_new[i, k] = G[i, k] - lam[i] * p[k]  # (I − λhᵀ) G
        G_new[i, q] = r * lam[i]  # r λ
    return c + lam * (y - h @ c), G_new


@njit(cache=True)
def reduce_girard(G, q_max):
    """Girard's order reduction (HSCC 2005) to at most ``q_max ≥ n`` generators.

    When q > q_max, the m = q − q_max + n generators with the smallest ‖D⁻¹g‖₁ − ‖D⁻¹g‖∞ (ties
    by position) are replaced by the n generators of the box diag(Σ_j |g_j|), which encloses
    their Minkowski sum; the kept generators come first, in their order. ⟨c, result⟩ ⊇ ⟨c, G⟩.
    D = diag(|G| 𝟙), the hull's half-widths: Girard's score taken in coordinates scaled to the
    set's own size, so that the choice does not depend on the states' units (positions in m
    beside velocities in m/s); the box is the same in either coordinates (D diag(Σ|D⁻¹g|) =
    diag(Σ|g|)), so only which generators go changes.

    Parameters: G (n, q); q_max ≥ n (not checked here: ``ZonoOptions.order ≥ 1``).
    Returns a copy of G when q ≤ q_max, else (n, q_max).
    """
    n, q = G.shape
    if q <= q_max:
        return G.copy()
    radius = np.abs(G).sum(axis=1)  # the hull's half-widths: the scale of each coordinate
    scale = np.where(radius > 0.0, 1.0 / np.where(radius > 0.0, radius, 1.0), 0.0)
    score = np.empty(q)  # ‖D⁻¹g‖₁ − ‖D⁻¹g‖∞
    for k in range(q):
        s, m = 0.0, 0.0
        for i in range(n):
            a = abs(G[i, k]) * scale[i]
            s += a
            m = max(m, a)
        score[k] = s - m
    order = np.argsort(score, kind="mergesort")  # stable: ties by position
    n_drop = q - q_max + n
    dropped = np.zeros(q, dtype=np.bool_)
    dropped[order[:n_drop]] = True
    out = np.zeros((n, q_max))
    kept = 0
    for k in range(q):
        if dropped[k]:
            for i in range(n):
                out[i, q_max - n + i] += abs(G[i, k])  # the box over the dropped ones
        else:
            out[:, kept] = G[:, k]
            kept += 1
    return out


@njit(cache=True)
def zonotope_hull(c, G):
    """The interval hull ``c ± |G| 𝟙``: (lo (n,), hi (n,))."""
    band = np.abs(G).sum(axis=1)
    return c - band, c + band


# --------------------------------------------------------------------------- the box


@njit(cache=True)
def clip_strip(lo, hi, h, y, r, tol):
    """The tight bounding box of ``[lo, hi] ∩ {x : |y − hᵀx| ≤ r}``: (lo⁺, hi⁺, nonempty).

    With the terms' ranges ``t̲ⱼ = min(hⱼlⱼ, hⱼuⱼ)``, ``t̄ⱼ = max(…)`` and their sums S̲, S̄, the
    term hⱼxⱼ ranges over ``[max(t̲ⱼ, y − r − (S̄ − t̄ⱼ)), min(t̄ⱼ, y + r − (S̲ − t̲ⱼ))]``; divide by
    hⱼ (ends swapped when hⱼ < 0). Coordinates with hⱼ = 0 are unchanged. For h = a·eⱼ this is
    the UBF's clip (paper eq. 11). Empty when ``[S̲, S̄]`` misses ``[y − r, y + r]`` by more than
    ``tol·(1 + |y| + |S̲| + |S̄|)`` (then the box is returned unchanged); a coordinate inverted by
    rounding is collapsed to its midpoint.

    Parameters: lo, hi (n,); h (n,); y the measurement; r ≥ 0 its bound; tol (FEAS_TOL).
    """
    n = lo.shape[0]
    t_lo, t_hi = np.empty(n), np.empty(n)
    for j in range(n):
        a, b = h[j] * lo[j], h[j] * hi[j]
        t_lo[j], t_hi[j] = min(a, b), max(a, b)
    s_lo, s_hi = t_lo.sum(), t_hi.sum()
    slack = tol * (1.0 + abs(y) + abs(s_lo) + abs(s_hi))
    lo_new, hi_new = lo.copy(), hi.copy()
    if s_lo > y + r + slack or s_hi < y - r - slack:
        return lo_new, hi_new, False
    for j in range(n):
        if h[j] == 0.0:
            continue
        a = max(t_lo[j], y - r - (s_hi - t_hi[j])) / h[j]
        b = min(t_hi[j], y + r - (s_lo - t_lo[j])) / h[j]
        lo_new[j], hi_new[j] = (a, b) if h[j] > 0.0 else (b, a)
        if lo_new[j] > hi_new[j]:
            lo_new[j] = hi_new[j] = 0.5 * (lo_new[j] + hi_new[j])
    return lo_new, hi_new, True


@njit(cache=True)
def meet(lo, hi, lo2, hi2, tol):
    """``[lo, hi] ∩ [lo2, hi2]``: (lo⁺, hi⁺, nonempty); empty when inverted beyond
    ``tol·(1 + |x|)``, rounding inversions collapsed to their midpoint (ubf's rule)."""
    lo_new, hi_new = np.maximum(lo, lo2), np.minimum(hi, hi2)
    return lo_new, hi_new, _close(lo_new, hi_new, tol)


# --------------------------------------------------------------------------- one step


@njit(cache=True)
def misses(c, G, C, y, r, tol):
    """Whether some strip misses ⟨c, G⟩: ``|yᵢ − hᵢᵀc| > ‖Gᵀhᵢ‖₁ + rᵢ`` (beyond
    ``tol·(1 + |yᵢ| + reach)``) for a row hᵢᵀ of C (ny, n)."""
    CG = C @ G
    for i in range(C.shape[0]):
        reach = np.abs(CG[i]).sum() + r[i]
        if abs(y[i] - C[i] @ c) > reach + tol * (1.0 + abs(y[i]) + reach):
            return True
    return False


@njit(cache=True)
def data_update(c, G, lo, hi, C, y, r, tol):
    """The measurement update of the zonotope and of the box (module docstring, steps 2 and 4).

    Parameters: c (n,), G (n, q) the predicted zonotope; lo, hi (n,) the predicted box B⁻
    (inside its hull); C (ny, n); y, r (ny,); tol (FEAS_TOL).
    Returns (c⁺ (n,), G⁺ (n, q + ny) before reduction, lo⁺, hi⁺, whether the box is non-empty).
    """
    ok = True
    for i in range(C.shape[0]):
        c, G = strip_update(c, G, C[i], y[i], r[i])  # Z ∩ Sᵢ ⊆ ⟨c + λ s, [(I − λhᵀ)G, rλ]⟩
        if ok:
            lo, hi, ok = clip_strip(lo, hi, C[i], y[i], r[i], tol)  # bbox(B ∩ Sᵢ)
    z_lo, z_hi = zonotope_hull(c, G)
    if ok:
        lo, hi, ok = meet(lo, hi, z_lo, z_hi, tol)  # B⁺ ∩ hull(Z⁺)
    return c, G, lo, hi, ok


@njit(cache=True)
def predict(c, G, lo, hi, A, Bu, rho, tol):
    """The time update of the zonotope and of the box: (c⁻, G⁻, lo⁻, hi⁻) with
    ``B⁻ = (c_B⁺ ± (|A| d_B + ρ)) ∩ hull(Z⁻)`` (paper eq. 9–10; the hull alone if rounding
    empties the intersection: both enclose A(Z ∩ B) ⊕ B u ⊕ [−ρ, ρ])."""
    c, G = time_update(c, G, A, Bu, rho)
    b_lo, b_hi = _time_update(lo, hi, A, Bu, rho)
    z_lo, z_hi = zonotope_hull(c, G)
    p_lo, p_hi, ok = meet(b_lo, b_hi, z_lo, z_hi, tol)
    if not ok:
        return c, G, z_lo, z_hi
    return c, G, p_lo, p_hi


@njit(cache=True)
def zono_step(c, G, lo, hi, A, Bu, rho, C, y, r, q_max, tol):
    """One filter cycle (module docstring, steps 1–4) when the data agree with the prediction.

    Returns (c⁺ (n,), G⁺ (n, ≤ q_max) reduced, lo⁺, hi⁺ (n,), consistent): ``consistent`` is
    False when a strip misses the predicted zonotope or the box (an event; the other outputs
    are then not to be used).
    """
    c, G, lo, hi = predict(c, G, lo, hi, A, Bu, rho, tol)
    bad = misses(c, G, C, y, r, tol)
    c, G, lo, hi, ok = data_update(c, G, lo, hi, C, y, r, tol)
    return c, reduce_girard(G, q_max), lo, hi, ok and not bad


# --------------------------------------------------------------------------- the filter


class ZONO:
    """The zonotope filter (module docstring); keeps the zonotope, the box and the event books.

    Parameters
    ----------
    settings : ``rho``, ``r``, the prior box and ``C``.
    options : the filter's own (:class:`ZonoOptions`: ``order``, ``store_generators``,
        ``on_empty``).

    Attributes
    ----------
    k : the time index of the current estimate.
    n_events : data-contradicts-prediction events so far.
    last_inflation : the common inflation of r of the latest ``inflate_r`` event (1.0 if none).
    """

    Options = ZonoOptions

    def __init__(self, settings: EstimatorSettings, options: ZonoOptions | None = None):
        self.settings = settings
        self.options = ZonoOptions() if options is None else options
        self.q_max = self.options.order * settings.n
        self.initial()

    def initial(self) -> Estimate:
        """The prior centre and box at k = 0 (y_0 is not assimilated), the set the prior box as
        a zonotope (n generators); resets the filter."""
        self.k, self.n_events, self.last_inflation = 0, 0, 1.0
        prior = prior_estimate(self.settings)
        box = prior.set.hull()
        z = Zonotope.from_box(box)
        self._c, self._G, self._box = z.c, z.G, (box.lo.copy(), box.hi.copy())
        return self._estimate(prior.x_hat, 0)

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """One cycle k−1 → k from u_{k−1}, A_{k−1}, B_{k−1} and y_k; see the module docstring."""
        s = self.settings
        self.k += 1
        Bu = B @ u_prev
        lo, hi = self._box
        c, G, lo, hi, ok = zono_step(
            self._c, self._G, lo, hi, A, Bu, s.rho, s.C, y, s.r, self.q_max, FEAS_TOL
        )
        events = 0
        if not ok:
            events = 1
            self.n_events += 1
            c, G, lo, hi = self._on_empty(A, Bu, y)
        self._c, self._G, self._box = c, G, (lo, hi)
        return self._estimate(np.clip(c, lo, hi), events)  # the centre, projected onto the box

    def _estimate(self, x_hat: np.ndarray, events: int) -> Estimate:
        """The estimate of the current zonotope and box; with ``store_generators`` its extras
        ``zono_centre`` (n,) and ``zono_generators`` (n, order·n), zero-padded."""
        c, G = self._c.copy(), self._G.copy()
        extras = {}
        if self.options.store_generators:
            padded = np.zeros((G.shape[0], self.q_max))
            padded[:, : G.shape[1]] = G
            extras = {"zono_centre": c, "zono_generators": padded}
        box = Box(self._box[0].copy(), self._box[1].copy())
        return Estimate(x_hat, Zonotope(c, G, box), events, extras=extras)

    def _on_empty(
        self, A: np.ndarray, Bu: np.ndarray, y: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Apply the ``on_empty`` policy (module docstring) to this step's prediction."""
        s, tol, policy = self.settings, FEAS_TOL, self.options.on_empty
        c, G, lo, hi = predict(self._c, self._G, *self._box, A, Bu, s.rho, tol)
        residual = y - s.C @ c
        if policy == "raise":
            reach = np.abs(s.C @ G).sum(axis=1) + s.r
            bad = np.flatnonzero(np.abs(residual) > reach * (1.0 + tol))
            which = (
                f"output(s) {bad.tolist()} lie outside the predicted zonotope's reach"
                if bad.size
                else f"outputs {list(range(s.ny))} miss the predicted box"
            )
            raise EmptyIntersectionError(
                f"zonotope filter step k={self.k}: the data contradict the prediction: {which} "
                f"(residual y − C c⁻ = {residual.tolist()}, r = {s.r.tolist()})"
            )
        if policy == "skip":
            return c, reduce_girard(G, self.q_max), lo, hi
        box_lam = min_inflation(0.5 * (hi - lo), s.C, y - s.C @ (0.5 * (lo + hi)), s.r)
        zono_lam = min_inflation(np.ones(G.shape[1]), s.C @ G, residual, s.r)
        self.last_inflation = max(box_lam, zono_lam)
        r = self.last_inflation * (1.0 + INFLATE_MARGIN) * s.r
        c, G, lo, hi, ok = data_update(c, G, lo, hi, s.C, y, r, tol)
        if not ok:  # the box still misses (it meets each strip, not all): restart from the hull
            lo, hi = zonotope_hull(c, G)
        return c, reduce_girard(G, self.q_max), lo, hi
