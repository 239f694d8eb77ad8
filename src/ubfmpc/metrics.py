"""Figures of merit of a run (docs/archive.md), computed from a :class:`RunResult` alone.

All statistics use the steps the run completed; sizes and ``C`` come from the run's plant.
Units follow the signals (the robot: outputs in [m, m, rad], states in [m, m, rad, m/s, m/s,
rad/s], inputs in [N·m]); times in [s].
"""

from __future__ import annotations

import numpy as np

from .loop import TIMING_PARTS, RunResult
from .plants.base import PlantInfo

#: The vector figures of merit and the plant signals their components belong to (the
#: PlantInfo attribute holding their names).
COMPONENTS: dict[str, str] = {
    "rmse_y": "output_names",
    "rmse_y_true": "output_names",
    "hold_p2p": "output_names",
    "hold_std": "output_names",
    "rmse_x_hat": "state_names",
    "enclosure_rate": "state_names",
    "du_rms": "input_names",
}


def is_scalar(metric: str) -> bool:
    """True for the figures of merit that are one number (events, step times, real-time
    factor)."""
    return metric in ("empty_events", "step_median", "step_p99", "real_time_factor") or (
        metric.startswith("timing_") and metric.endswith(("_median", "_p99"))
    )


def component_names(metric: str, plant: PlantInfo, size: int) -> list[str]:
    """Labels of the ``size`` components of ``metric``: the plant's signal names for the
    metrics of :data:`COMPONENTS`, else indices; ``[""]`` for one number."""
    attr = COMPONENTS.get(metric)
    names = list(getattr(plant, attr)) if attr else []
    if len(names) == size:
        return names
    return [str(i) for i in range(size)] if size > 1 else [""]


def display_unit(metric: str) -> tuple[float, str, str]:
    """How ``ubfmpc run`` and ``ubfmpc compare`` print ``metric``: (scale, unit, format) —
    the value times ``scale`` is in ``unit`` (10⁻³ of the signal's unit, %, ms, µs or, ``""``,
    as stored), written with ``format``."""
    if metric in ("rmse_y", "rmse_y_true", "hold_p2p", "hold_std", "rmse_x_hat"):
        return 1e3, "10⁻³", "{:.3f}"
    if metric == "enclosure_rate":
        return 100.0, "%", "{:.1f}"
    if metric.startswith("step_"):
        return 1e3, "ms", "{:.2f}"
    if metric.startswith("timing_"):
        return 1e6, "µs", "{:.0f}"
    return 1.0, "", "{:.1f}" if metric == "real_time_factor" else "{:g}"


#: Seconds of settling after the hold starts before Experiment II's hold statistics.
HOLD_SETTLING = 1.0


def rmse(e: np.ndarray) -> np.ndarray:
    """Root mean square per column over the rows (paper eq. 31); NaN without rows."""
    if e.shape[0] == 0:
        return np.full(e.shape[1:], np.nan)
    return np.sqrt(np.mean(e**2, axis=0))


def compute_metrics(
    result: RunResult, Ts: float, hold_start: float | None = None
) -> dict[str, np.ndarray | float | int]:
    """The figures of merit (docs/archive.md, "Figures of merit").

    rmse_y (ny)       eq. 31: measured outputs y_k against w_k, k = 1 … T−1 (paper Table I)
    rmse_y_true (ny)  the same with the noise-free outputs C x_k
    rmse_x_hat (n)    estimation error x̂_k − x_k, k = 1 … T−1
    du_rms (nu)       RMS of u_k − u_{k−1}: control smoothness (paper Fig. 3)
    hold_p2p (ny), hold_std (ny)   true output over the hold after 1 s of settling (Exp. II,
                      paper Fig. 4); NaN without a hold, or with fewer than 2 samples after
                      the settling (a hold of at most 1 s)
    enclosure_rate (n)  fraction of steps with x_lo ≤ x ≤ x_hi;  empty_events (total)
    timing_<part>_median / _p99 for each part, step_median, step_p99 [s], and
    real_time_factor = Ts / median step time.
    """
    C = result.plant.C
    ny = C.shape[0]
    n = max(int(result.steps), 1)
    sl = slice(1, n)  # k = 1 … steps−1 (the last completed index is steps−1)
    y, w, x = result.y[:n], result.w[:n], result.x[:n]
    out: dict[str, np.ndarray | float | int] = {
        "rmse_y": rmse(y[sl] - w[sl]),
        "rmse_y_true": rmse(x[sl] @ C.T - w[sl]),
        "rmse_x_hat": rmse(result.x_hat[sl] - x[sl]),
        "du_rms": rmse(np.diff(result.u[:n], axis=0)),
    }
    inside = (result.x_lo[:n] <= x) & (x <= result.x_hi[:n])
    out["enclosure_rate"] = inside.mean(axis=0)
    out["empty_events"] = int(result.events_empty[:n].sum())
    hold = np.full(ny, np.nan), np.full(ny, np.nan)
    if hold_start is not None:
        mask = result.t[:n] >= hold_start + HOLD_SETTLING - 1e-9
        if mask.sum() >= 2:  # a spread needs two samples; a hold ≤ 1 s has none to judge
            y_true = x[mask] @ C.T
            hold = np.ptp(y_true, axis=0), np.std(y_true, axis=0)
    out["hold_p2p"], out["hold_std"] = hold
    steps = np.zeros(max(n - 1, 1))
    for part in TIMING_PARTS:
        tp = result.timing[part][: max(n - 1, 1)]
        steps = steps + tp
        out[f"timing_{part}_median"] = float(np.median(tp))
        out[f"timing_{part}_p99"] = float(np.percentile(tp, 99))
    out["step_median"] = float(np.median(steps))
    out["step_p99"] = float(np.percentile(steps, 99))
    out["real_time_factor"] = Ts / out["step_median"] if out["step_median"] > 0 else np.inf
    return out
