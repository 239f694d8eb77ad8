"""Turning-point reference trajectories (docs/robot.md §9, docs/configuration.md).

The path starts at rest at turning point 0 and, after ``lead_in`` seconds, moves along straight
segments in the output space (the robot's: x, y, ψ) to each following turning point with the
rest-to-rest quintic time law

    s(τ) = 10τ³ − 15τ⁴ + 6τ⁵,   τ = t_loc / T_seg ∈ [0, 1],

which has zero velocity and acceleration at both ends, then dwells ``dwell`` seconds. After the
last point it rests for ``tail`` seconds. Experiment II (``stop_at = j``) drives through points
1 … j and then holds point j for ``hold`` seconds (instead of the final dwell and tail).

With the defaults (6 points, T_seg = 2 s, dwell 0.2 s, lead-in and tail 0.5 s) Experiment I lasts
0.5 + 5·(2 + 0.2) + 0.5 = 12.0 s: 1201 samples at Ts = 0.01 s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Reference:
    """A sampled reference: t (T,) [s]; w, w_dot, w_ddot (T, ny) the outputs (the robot: its pose
    [m, m, rad]) and their derivatives;
    arrivals (P−1,) the times each moving segment reaches its turning point; hold_start the time
    the held point is reached (Experiment II) or ``None``."""

    t: np.ndarray
    w: np.ndarray
    w_dot: np.ndarray
    w_ddot: np.ndarray
    arrivals: np.ndarray
    hold_start: float | None

    def preview(self, k: int, N: int) -> np.ndarray:
        """W = (w_{k+1}, …, w_{k+N}) (N, ny); past the end the last point is repeated."""
        idx = np.minimum(np.arange(k + 1, k + N + 1), self.t.shape[0] - 1)
        return self.w[idx]


def quintic(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(τ), s'(τ), s''(τ) of the rest-to-rest quintic, τ clipped to [0, 1]."""
    tau = np.clip(tau, 0.0, 1.0)
    s = tau**3 * (10 - 15 * tau + 6 * tau**2)
    ds = 30 * tau**2 * (1 - tau) ** 2
    dds = 60 * tau * (1 - tau) * (1 - 2 * tau)
    return s, ds, dds


def build_reference(
    points: np.ndarray,
    Ts: float,
    segment_time: float,
    dwell: float,
    lead_in: float,
    tail: float,
    stop_at: int | None = None,
    hold: float = 0.0,
) -> Reference:
    """Sample the turning-point trajectory at t_k = k·Ts.

    points : (P, ny) turning points in the plant's output space; Ts, segment_time, dwell,
    lead_in, tail, hold in seconds;
    stop_at : index of the turning point to stop and hold at (Experiment II), or ``None``.
    """
    points = np.asarray(points, dtype=float)
    last = points.shape[0] - 1 if stop_at is None else int(stop_at)
    starts = lead_in + np.arange(last) * (segment_time + dwell)
    arrivals = starts + segment_time
    if stop_at is None:
        duration = lead_in + last * (segment_time + dwell) + tail
        hold_start = None
    else:
        duration = float(arrivals[-1]) + hold if last > 0 else lead_in + hold
        hold_start = float(arrivals[-1]) if last > 0 else lead_in
    T = round(duration / Ts) + 1
    t = np.arange(T) * Ts
    w = np.repeat(points[:1], T, axis=0)
    w_dot = np.zeros_like(w)
    w_ddot = np.zeros_like(w)
    for j in range(last):
        delta = points[j + 1] - points[j]
        s, ds, dds = quintic((t - starts[j]) / segment_time)
        w += s[:, None] * delta
        w_dot += (ds / segment_time)[:, None] * delta
        w_ddot += (dds / segment_time**2)[:, None] * delta
    return Reference(t, w, w_dot, w_ddot, arrivals, hold_start)
