"""Robust constraint tightening from the estimate's set (an extension beyond the paper).

The MPC predicts from the centre x̂_k with the frozen model, x_{j+1} = A x_j + B u_j. The true
state differs by the error e_j = x_{k+j} − x_j, which starts in the estimate's set minus its
centre, e_0 ∈ E_k = X_k − x̂_k, and, with the plan's inputs applied open loop (no feedback on
the error), grows as

    e_{j+1} = A e_j + ν_j = A^{j+1} e_0 + Σ_{i=0}^{j} A^{j−i} ν_i,     ν_i ∈ [−ρ, ρ]       (eq. 1)

A row ``lo_j ≤ E_u u_j + E_p u_{j−1} + E_x x_{j+1} ≤ hi_j`` of stage j (the rows of
:class:`~ubfmpc.mpc.constraints.StageRows`, a ∈ ℝⁿ the row of E_x) holds for every such error when
the nominal plan keeps the tightened row

    lo_j + μ⁻_j ≤ row ≤ hi_j − μ⁺_j,
    μ^±_j = h_{E_k}(±(A^{j+1})ᵀ a) + Σ_{i=0}^{j} h_{[−ρ,ρ]}(±(A^{i})ᵀ a),

h_S(v) = max_{s∈S} vᵀs the support function (for the box [−ρ, ρ]: |v|ᵀρ). Two modes
(``controller.robust``):

- ``"estimate"`` — the first term only: the estimation error, not the disturbances to come;
- ``"tube"`` — both terms: the disturbance tube of Chisci, Rossiter & Zappa (2001, Automatica
  37(7), "Systems with persistent disturbances: predictive control with restricted
  constraints"), with the feedback gain of their scheme set to zero (the error is not fed back;
  the tube of a marginally stable A then grows linearly in j, an unstable one geometrically).

Rows without a state part (input and input-rate rows: a = 0) are not tightened. For the Kalman
filter's ellipsoid the scale is ``sigma`` (``controller.kf_sigma``) times its covariance's
square root, whatever scale the estimate carries.

What it guarantees: if x_k ∈ X_k and the plant is the model with a disturbance in [−ρ, ρ], a
plan that keeps the tightened rows of stage 0 keeps the rows on the true x_{k+1} (and on the
applied u_k). Cost: N products (n, n)·(n, m_x) on the m_x rows with a state part, and two support
evaluations of all N m_x directions at once.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ubfmpc.mpc.constraints import StageRows
from ubfmpc.sets import ConvexSet, Ellipsoid

#: The values of ``controller.robust``.
ROBUST_MODES = ("none", "estimate", "tube")


def margins(
    rows: StageRows,
    A: np.ndarray,
    x_hat: np.ndarray,
    error_set: ConvexSet,
    rho: np.ndarray | None,
    N: int,
    mode: str,
    sigma: float = 3.0,
) -> tuple[np.ndarray, np.ndarray]:
    """The tightenings ``(μ⁻, μ⁺)``, each (N, m) ≥ 0 (module docstring), to add to ``lo`` and
    subtract from ``hi`` of :meth:`StageRows.bounds`.

    Parameters
    ----------
    rows : StageRows
    A : ndarray, shape (n, n)
        The frozen model of the horizon.
    x_hat : ndarray, shape (n,)
        The centre the prediction starts from.
    error_set : ConvexSet
        The estimate's set X_k (its ``support``); E_k = X_k − x̂_k.
    rho : ndarray, shape (n,), or None
        The disturbance bound of eq. 1 (``"tube"`` needs it).
    N : int
        Horizon.
    mode : str
        ``"estimate"`` or ``"tube"`` (``"none"``: zeros).
    sigma : float
        The scale of an :class:`~ubfmpc.sets.Ellipsoid` set (the Kalman filter's σ-multiple).
    """
    m = rows.m
    lo_margin, hi_margin = np.zeros((N, m)), np.zeros((N, m))
    if mode == "none" or m == 0:
        return lo_margin, hi_margin
    if mode not in ROBUST_MODES:
        raise ValueError(f"robust must be one of {', '.join(ROBUST_MODES)}, got {mode!r}")
    if mode == "tube" and rho is None:
        raise ValueError("robust 'tube' needs the disturbance bound rho")
    if isinstance(error_set, Ellipsoid):
        error_set = dataclasses.replace(error_set, kappa=sigma)
    state = rows.with_state
    ms = state.size
    if ms == 0:
        return lo_margin, hi_margin
    V = np.empty((N + 1, A.shape[0], ms))  # V[i] = (A^i)ᵀ aᵀ for the state rows
    V[0] = rows.E_x[state].T
    At = np.ascontiguousarray(A.T)
    for i in range(N):
        np.dot(At, V[i], out=V[i + 1])
    D = V[1:].transpose(1, 0, 2).reshape(A.shape[0], N * ms)  # stage j: (A^{j+1})ᵀ aᵀ
    centre = D.T @ x_hat
    h = np.asarray(error_set.support(np.concatenate((D, -D), axis=1)))  # h(D), h(−D) at once
    hi = h[: N * ms] - centre
    lo = h[N * ms :] + centre
    if mode == "tube":  # Σ_{i≤j} |(A^i)ᵀ a|ᵀ ρ, symmetric
        tube = np.cumsum(np.abs(V[:-1]).transpose(0, 2, 1) @ rho, axis=0).reshape(-1)
        hi, lo = hi + tube, lo + tube
    hi_margin[:, state] = hi.reshape(N, ms)
    lo_margin[:, state] = lo.reshape(N, ms)
    return np.maximum(lo_margin, 0.0), np.maximum(hi_margin, 0.0)


def tightened_bounds(
    rows: StageRows,
    W: np.ndarray,
    A: np.ndarray,
    x_hat: np.ndarray,
    error_set: ConvexSet,
    mode: str,
    rho: np.ndarray | None,
    sigma: float,
) -> tuple[np.ndarray, np.ndarray]:
    """``rows.bounds(W)`` tightened by :func:`margins` (N = W's rows), each (N, m): what a
    solver hands its constrained core. A side the margins cross (lo > hi) makes the hard
    problem infeasible, and the step falls back to the soft one."""
    lo, hi = rows.bounds(W)
    if mode == "none":
        return lo, hi
    lo_margin, hi_margin = margins(rows, A, x_hat, error_set, rho, W.shape[0], mode, sigma)
    return lo + lo_margin, hi - hi_margin
