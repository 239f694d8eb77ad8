"""Health of a run: warnings when the data contradict the assumptions of the estimator.

A function of the config and the data only — never of the machine (no real-time warnings) — so a
run warns the same on every machine and executor. Five rules:

* **empty intersections** above :data:`EMPTY_EVENTS_LIMIT` (1 %) of the steps: the data do not fit
  the estimator's bounds ρ, r (the UBF had to inflate r or keep its prediction; WIN's LP failed);
* **enclosure** of a measured state (one that ``C`` reads) below :data:`ENCLOSURE_LIMIT` (50 %):
  the estimator's box misses the true state most of the time. (The paper's runs stay at 81–100 %;
  paper-mode UBF loses ψ now and then because ρ = 10⁻⁶ is below the one-step model mismatch — see
  docs/estimators.md §2.7 — while a run whose true noise is twice ``r`` falls to about 10 %);
* a **declared mismatch**: ``estimator.r`` below the simulated ``sensor.noise_bound`` in some
  component — the estimator is told the noise is smaller than it is (also reported by
  ``ubfmpc validate`` before anything runs);
* **infeasible hard constraints** at any step: the MPC fell back to the soft problem there
  (``events/infeasible``), so the plan of that step violates a hard constraint. The run goes
  on and completes (exit status 0): the warning, not a failure, is how it is told;
* the **true plant crossed a hard constraint** at some step (the figures of merit
  ``constraint_violated_steps``): the plan kept it, the plant did not.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .loop import RunResult
from .metrics import true_rows
from .mpc.constraints import FALLBACK

#: Largest fraction of steps with empty-intersection events that passes without a warning.
EMPTY_EVENTS_LIMIT = 0.01
#: Smallest enclosure rate of a measured state that passes without a warning.
ENCLOSURE_LIMIT = 0.5


def _fmt(values: np.ndarray) -> str:
    return "[" + ", ".join(f"{v:.3g}" for v in values) + "]"


def declared_mismatch(config: Mapping[str, Any], output_names: Sequence[str]) -> list[str]:
    """The warning when ``estimator.r`` is below ``sensor.noise_bound`` in some output."""
    r = np.asarray(config["estimator"]["r"], dtype=float)
    bound = np.asarray(config["sensor"]["noise_bound"], dtype=float)
    below = np.flatnonzero(r < bound)
    if below.size == 0:
        return []
    names = ", ".join(output_names[int(i)] for i in below)
    return [
        f"estimator.r = {_fmt(r)} is below the simulated sensor.noise_bound = {_fmt(bound)} in "
        f"{names}: the estimator is told the noise is smaller than it is"
    ]


def run_warnings(result: RunResult, config: Mapping[str, Any]) -> list[str]:
    """The warnings of a finished run (module docstring), each one line."""
    info = result.plant
    out = declared_mismatch(config, info.output_names)
    n = max(int(result.steps), 1)
    steps = max(n - 1, 1)  # estimator steps k = 1 … n−1
    events = int(result.events_empty[:n].sum())
    if events > EMPTY_EVENTS_LIMIT * steps:
        out.append(
            f"{events} empty-intersection events in {steps} steps ({100 * events / steps:.1f} % "
            f"> {100 * EMPTY_EVENTS_LIMIT:g} %): the data contradict the estimator's bounds "
            "(estimator.rho, estimator.r)"
        )
    infeasible = 0 if result.events_infeasible is None else int(result.events_infeasible[:n].sum())
    if infeasible:
        out.append(
            f"the hard constraints were infeasible at {infeasible} of {n} MPC steps "
            f"(events/infeasible): those steps fell back to the soft problem, the hard rows "
            f"other than input boxes softened with weight {FALLBACK.weight:g}, so their plans "
            "violate a hard constraint (docs/constraints.md)"
        )
    checked = true_rows(result)
    if checked is not None and checked.rows.hard.any():
        crossed = checked.violation[:, checked.rows.hard]
        steps_crossed = int((crossed > 0.0).any(axis=1).sum())
        if steps_crossed:
            out.append(
                f"the true plant crossed a hard constraint at {steps_crossed} of "
                f"{crossed.shape[0]} steps (by up to {crossed.max():.3g} in the constraint's "
                "unit): a hard constraint holds on the plan, not on the plant, unless "
                "controller.robust tightens it under the conditions of docs/constraints.md"
            )
    x, lo, hi = result.x[:n], result.x_lo[:n], result.x_hi[:n]
    inside = ((lo <= x) & (x <= hi)).mean(axis=0)
    for i in info.measured:
        if inside[i] < ENCLOSURE_LIMIT:
            out.append(
                f"the estimate's box encloses the true {info.state_names[i]} in only "
                f"{100 * inside[i]:.1f} % of the steps (< {100 * ENCLOSURE_LIMIT:g} %): the "
                "estimator's bounds do not hold for this run"
            )
    return out


def with_warnings(result: RunResult, config: Mapping[str, Any]) -> RunResult:
    """``result`` with its :func:`run_warnings`."""
    return dataclasses.replace(result, warnings=tuple(run_warnings(result, config)))
