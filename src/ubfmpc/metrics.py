"""Figures of merit of a run (docs/archive.md), computed from a :class:`RunResult` alone.

All statistics use the steps the run completed; sizes and ``C`` come from the run's plant.
Units follow the signals (the robot: outputs in [m, m, rad], states in [m, m, rad, m/s, m/s,
rad/s], inputs in [N·m]); times in [s].
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .loop import TIMING_PARTS, RunResult
from .mpc.constraints import Constraint, OutputBound, StageRows, stage_rows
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
    "model_error_max": "state_names",
    "r_hat_ratio": "output_names",
}


#: The figures of merit with one value per constraint of the run (in the order of
#: ``controller.constraints``, then ``u_max``), labelled by that index.
PER_CONSTRAINT = (
    "constraint_violated_steps",
    "constraint_max_violation",
    "constraint_active_steps",
)


def is_scalar(metric: str) -> bool:
    """True for the figures of merit that are one number (events, step times, real-time
    factor)."""
    scalars = ("empty_events", "infeasible_steps", "step_median", "step_p99", "real_time_factor")
    return metric in scalars or (
        metric.startswith("timing_") and metric.endswith(("_median", "_p99"))
    )


def component_names(metric: str, plant: PlantInfo, size: int) -> list[str]:
    """Labels of the ``size`` components of ``metric``: the plant's signal names for the
    metrics of :data:`COMPONENTS`, else indices (always for :data:`PER_CONSTRAINT`: the
    constraint's index); ``[""]`` for one number."""
    attr = COMPONENTS.get(metric)
    names = list(getattr(plant, attr)) if attr else []
    if len(names) == size:
        return names
    return [str(i) for i in range(size)] if size > 1 or metric in PER_CONSTRAINT else [""]


def display_unit(metric: str) -> tuple[float, str, str]:
    """How ``ubfmpc run`` and ``ubfmpc compare`` print ``metric``: (scale, unit, format) —
    the value times ``scale`` is in ``unit`` (10⁻³ of the signal's unit, %, ms, µs or, ``""``,
    as stored), written with ``format``."""
    if metric in ("rmse_y", "rmse_y_true", "hold_p2p", "hold_std", "rmse_x_hat"):
        return 1e3, "10⁻³", "{:.3f}"
    if metric == "enclosure_rate":
        return 100.0, "%", "{:.1f}"
    if metric in ("constraint_max_violation", "model_error_max"):
        return 1.0, "", "{:.3g}"
    if metric == "r_hat_ratio":
        return 1.0, "", "{:.3f}"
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


#: A row value outside its bound by at most this, relative to max(1, |bound|), is rounding
#: (a plan on its bound, applied), not a violation.
VIOLATION_TOL = 1e-9


@dataclass(frozen=True)
class TrueRows:
    """The constraints' rows (:class:`~ubfmpc.mpc.constraints.StageRows`) evaluated on what the
    true plant did: at step k = 0 … K−1 (K = steps − 1, the moves applied) on the applied input
    u_k, the one before it u_{k−1} (u_{−1} = the run's ``u_prev``, zero when None) and the true
    state x_{k+1} it led to (output rows on the noise-free C x_{k+1}), against the bounds of that
    stage (a corridor shifted by w_{k+1}).

    Attributes
    ----------
    rows : StageRows (m rows)
    component : ndarray of int, shape (m,)
        The index of each row's signal: the input, output or state its constraint bounds.
    values, lo, hi : ndarray, shape (K, m)
    violation : ndarray, shape (K, m)
        How far each value lies outside [lo, hi], ≥ 0; rounding (:data:`VIOLATION_TOL`) as 0.
    """

    rows: StageRows
    component: np.ndarray
    values: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    violation: np.ndarray


def true_rows(result: RunResult) -> TrueRows | None:
    """The run's constraints on the true plant (:class:`TrueRows`), or None without any."""
    if not result.constraints:
        return None
    info = result.plant
    rows = stage_rows(result.constraints, info.C, info.nu)
    n = max(int(result.steps), 1)
    u_first = np.zeros(info.nu) if result.u_prev is None else result.u_prev
    u = result.u[: n - 1]
    u_before = np.vstack([u_first, result.u[: n - 2]])[: n - 1]
    values = rows.values(u, u_before, result.x[1:n])
    lo, hi = rows.bounds(result.w[1:n])
    bound = np.maximum(np.abs(np.where(np.isfinite(lo), lo, 0.0)),
                       np.abs(np.where(np.isfinite(hi), hi, 0.0)))  # fmt: skip
    violation = rows.violation(values, lo, hi)
    violation[violation <= VIOLATION_TOL * np.maximum(bound, 1.0)] = 0.0
    sizes = {"input": info.nu, "input_rate": info.nu, "output": info.ny, "state": info.n}
    component = np.concatenate(
        [np.arange(sizes[c.kind])[np.isfinite(s.lower) | np.isfinite(s.upper)]
         for c in result.constraints
         for s in [c.sized(info.n, info.nu, info.ny)]] or [np.zeros(0, dtype=int)]
    )  # fmt: skip
    return TrueRows(rows, component.astype(int), values, lo, hi, violation)


def constraint_label(index: int, c: Constraint) -> str:
    """How figures and tables name constraint ``index`` of a run: its index, kind, and whether
    it is soft — ``"1: output corridor (soft, weight 1e+04)"``, ``"0: input (hard)"``."""
    kind = "output corridor" if isinstance(c, OutputBound) and c.relative else c.kind
    how = "hard" if c.soft is None else f"soft, weight {c.soft.weight:g}"
    return f"{index}: {kind} ({how})"


def constraint_metrics(result: RunResult) -> dict[str, np.ndarray | int]:
    """The figures of merit of the run's constraints (none without constraints), one value per
    constraint c:

    constraint_violated_steps   steps k at which the true plant violated c (:func:`true_rows`)
    constraint_max_violation    the largest violation of c (in its rows' units; 0: none)
    constraint_active_steps     MPC steps whose plan had c active (:attr:`RunResult.active`)
    infeasible_steps (one)      MPC steps that fell back to the soft problem (events/infeasible)
    """
    checked = true_rows(result)
    if checked is None:
        return {}
    n = max(int(result.steps), 1)
    count = len(result.constraints)
    of = checked.rows.source[None, :] == np.arange(count)[:, None]  # (count, m)
    violated = checked.violation > 0.0
    active = np.zeros((n, count), dtype=bool) if result.active is None else result.active[:n]
    infeasible = result.events_infeasible
    return {
        "constraint_violated_steps": np.array([violated[:, r].any(axis=1).sum() for r in of]),
        "constraint_max_violation": np.array(
            [checked.violation[:, r].max(initial=0.0) for r in of]
        ),
        "constraint_active_steps": active.sum(axis=0).astype(np.int64),
        "infeasible_steps": 0 if infeasible is None else int(infeasible[:n].sum()),
    }


def model_error(result: RunResult) -> np.ndarray:
    """(n,) the largest |x_{k+1} − A_k x_k − B_k u_k| over the run, per state: the disturbance
    of eq. 1 that the true plant showed against the model the loop used at each step (on the
    ``discrete`` plant, the process noise; on ``rk4``, also the error of the linear-like model,
    its discretisation and its evaluation at the estimate). ``estimator.rho`` claims to bound
    it. NaN without two steps."""
    n = max(int(result.steps), 1)
    x, u = result.x[:n], result.u[: n - 1]
    if n < 2:
        return np.full(x.shape[1], np.nan)
    pred = np.einsum("kij,kj->ki", result.A[: n - 1], x[:-1])
    pred += np.einsum("kij,kj->ki", result.B[: n - 1], u)
    return np.abs(x[1:] - pred).max(axis=0)


def bound_estimate_ratio(result: RunResult) -> np.ndarray | None:
    """(ny,) the median over the steps with a full window (k ≥ M) of WIN's noise-bound estimate
    r̂_k over the simulated ``sensor.noise_bound``, per output (1: the true bound recovered);
    None for a run without bound estimates or without its config. NaN where the bound is 0."""
    r_hat = result.extras.get("r_hat")
    config = result.config
    if r_hat is None or "sensor" not in config:
        return None
    n = max(int(result.steps), 1)
    window = int(config.get("estimator", {}).get("win", {}).get("window", 0))
    bound = np.asarray(config["sensor"]["noise_bound"], dtype=float)
    if n <= window:  # a run that stopped before its window filled
        return np.full(bound.shape, np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(bound > 0, np.median(r_hat[window:n], axis=0) / bound, np.nan)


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
    model_error_max (n) the disturbance the true plant showed (:func:`model_error`)
    r_hat_ratio (ny)  WIN only: its noise-bound estimate over the true bound
                      (:func:`bound_estimate_ratio`)
    timing_<part>_median / _p99 for each part, step_median, step_p99 [s], and
    real_time_factor = Ts / median step time.
    With constraints, also those of :func:`constraint_metrics`.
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
    out["model_error_max"] = model_error(result)
    ratio = bound_estimate_ratio(result)
    if ratio is not None:
        out["r_hat_ratio"] = ratio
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
    out.update(constraint_metrics(result))
    return out
