"""Linear Kalman filter baseline on the same time-varying model (docs/model.md).

The uniform bounds become variances of the uniform distributions::

    Q = diag(ρ²/3),   R = diag(r²/3),   P_0 = diag(((x̄_0 − x̲_0)/2)²/3),   x̂_0 = prior centre.

The set is the 3σ ellipsoid (x − x̂)ᵀ P⁻¹ (x − x̂) ≤ 3², whose box is x̂ ± 3σ with
σ = sqrt(diag P) (neither is a guaranteed enclosure).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ubfmpc.estimators.base import Estimate, EstimatorSettings, prior_estimate
from ubfmpc.sets import Ellipsoid

BOX_SIGMAS = 3.0
"""κ of the reported ellipsoid and box: half-widths in standard deviations."""


def kf_predict(
    x: np.ndarray, P: np.ndarray, A: np.ndarray, Bu: np.ndarray, Q: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Time update: x⁻ = A x + B u (n,), P⁻ = A P Aᵀ + Q (n, n)."""
    return A @ x + Bu, A @ P @ A.T + Q


def kf_update(
    x: np.ndarray, P: np.ndarray, C: np.ndarray, y: np.ndarray, R: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Data update in Joseph form (symmetric and positive semidefinite under rounding)::

    S = C P Cᵀ + R,  K = P Cᵀ S⁻¹,  x⁺ = x + K (y − C x),
    P⁺ = (I − K C) P (I − K C)ᵀ + K R Kᵀ
    """
    PCt = P @ C.T
    S = C @ PCt + R  # innovation covariance (ny, ny)
    K = np.linalg.solve(S, PCt.T).T  # gain (n, ny); S is symmetric
    IKC = np.eye(P.shape[0]) - K @ C
    P_new = IKC @ P @ IKC.T + K @ R @ K.T
    return x + K @ (y - C @ x), 0.5 * (P_new + P_new.T)


@dataclass(frozen=True)
class KFOptions:
    """The Kalman filter has no options of its own (its variances come from ρ, r, the prior)."""


class KF:
    """Kalman filter keeping (x̂, P); see the module docstring for Q, R, P_0 and the box."""

    Options = KFOptions

    def __init__(self, settings: EstimatorSettings, options: KFOptions | None = None):
        self.settings = settings
        self.options = KFOptions() if options is None else options
        self.Q = np.diag(settings.rho**2 / 3.0)
        self.R = np.diag(settings.r**2 / 3.0)
        self.initial()

    def initial(self) -> Estimate:
        """The prior centre and box at k = 0 (y_0 is not assimilated); resets the filter."""
        s = self.settings
        self.x = 0.5 * (s.prior_lo + s.prior_hi)
        self.P = np.diag((0.5 * (s.prior_hi - s.prior_lo)) ** 2 / 3.0)
        return prior_estimate(s)

    def step(self, u_prev: np.ndarray, A: np.ndarray, B: np.ndarray, y: np.ndarray) -> Estimate:
        """One cycle k−1 → k: predict with A_{k−1}, B_{k−1} u_{k−1}, then assimilate y_k."""
        x, P = kf_predict(self.x, self.P, A, B @ u_prev, self.Q)
        self.x, self.P = kf_update(x, P, self.settings.C, y, self.R)
        return Estimate(self.x.copy(), Ellipsoid(self.x.copy(), self.P.copy(), BOX_SIGMAS), 0)
