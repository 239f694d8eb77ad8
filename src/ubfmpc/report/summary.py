"""The study table of ``report.md``: per group of the study (:mod:`~ubfmpc.report.study`), the
main figures of merit as mean ± ci95 over its seeds, in the units a reader reads (mm, mrad, %,
ms), one row per group.

A :class:`Column` is one figure of merit of a run in the unit shown; the same columns are the
panels of the trend figures (:mod:`~ubfmpc.report.trends`), and the constraint table
(:mod:`~ubfmpc.report.constraints`) builds its own. A column applies to a run when its value is
finite: a group none of whose runs it applies to shows "—", and a column that applies to no run
of the study is left out (the hold figures of runs that do not stop and hold).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..archive import StoredRun
from .study import Study, axis_text, ci95


@dataclass(frozen=True)
class Cell:
    """Mean and ci95 half-width (:func:`~ubfmpc.report.study.ci95`; NaN for n < 2) of the n
    finite values of a group."""

    mean: float
    ci95: float
    n: int

    @staticmethod
    def of(values: Sequence[float]) -> Cell:
        """The cell of ``values``, NaN and ±inf left out."""
        finite = [v for v in values if math.isfinite(v)]
        return Cell(float(np.mean(finite)) if finite else math.nan, ci95(finite), len(finite))

    def text(self) -> str:
        """``"1.03 ± 0.012"`` (3 significant digits, the half-width to 2), ``"1.03"`` for one
        value or equal values, ``"—"`` for none."""
        if self.n == 0:
            return "—"
        if self.n == 1 or not math.isfinite(self.ci95) or self.ci95 == 0.0:
            return f"{self.mean:.3g}"
        return f"{self.mean:.3g} ± {self.ci95:.2g}"


@dataclass(frozen=True)
class Column:
    """One figure of merit of a run, shown as ``factor · value(run)`` in ``unit`` (``""``:
    none); ``value`` is NaN for a run it does not apply to."""

    title: str
    unit: str
    factor: float
    value: Callable[[StoredRun], float]

    def cell(self, runs: Sequence[StoredRun]) -> Cell:
        """Mean ± ci95 of the shown values of ``runs``."""
        return Cell.of([self.factor * self.value(r) for r in runs])

    @property
    def heading(self) -> str:
        """The title with its unit: ``"RMSE of x_TCP (eq. 31) [mm]"``."""
        return f"{self.title} [{self.unit}]" if self.unit else self.title


def _component(metric: str, i: int) -> Callable[[StoredRun], float]:
    """Component ``i`` of a vector figure of merit (NaN where the run has none)."""

    def value(run: StoredRun) -> float:
        stored = run.metrics.get(metric)
        return math.nan if stored is None else float(np.ravel(np.asarray(stored, float))[i])

    return value


def main_columns(runs: Sequence[StoredRun]) -> list[Column]:
    """The main figures of merit of ``runs`` (of one plant: names and units from the first): the
    RMSE of each output (eq. 31), the RMS input increment (mean over inputs), the enclosure rate
    (mean over the measured states), the median step time, and — when some run stops and holds
    — the std of each true output over the hold."""
    info = runs[0].plant
    outputs = list(zip(info.output_names, info.output_units, strict=True))
    columns = [Column(f"RMSE of {name} (eq. 31)", *shown_unit(unit), _component("rmse_y", i))
               for i, (name, unit) in enumerate(outputs)]  # fmt: skip
    measured = list(info.measured)
    columns += [
        Column("RMS input increment (mean over inputs)",
               *shown_unit(info.input_units[0] if info.input_units else ""),
               lambda r: float(np.mean(r.metrics["du_rms"]))),
        Column("enclosure of the measured states", "%", 100.0,
               lambda r: float(np.mean(np.asarray(r.metrics["enclosure_rate"])[measured]))),
        Column("median step time", "ms", 1e3, lambda r: float(r.metrics["step_median"])),
    ]  # fmt: skip
    hold = [Column(f"hold std of {name}", *shown_unit(unit), _component("hold_std", i))
            for i, (name, unit) in enumerate(outputs)]  # fmt: skip
    return columns + [c for c in hold if any(math.isfinite(c.value(r)) for r in runs)]


def shown_unit(unit: str) -> tuple[str, float]:
    """The unit shown for a signal in ``unit`` (``"-"`` for none) and the factor to it."""
    from ..plots import display

    shown, factor = display(unit)
    return shown or "-", factor


def summary_markdown(
    study: Study, columns: Sequence[Column], keys: Sequence[tuple[str, ...]] | None = None
) -> str:
    """One row per group (those of ``keys``, default all): its axis values, each column's mean
    ± ci95 over the seeds, and n."""
    axes = list(study.axes)
    head = [*(f"`{a}`" for a in axes), *(c.heading for c in columns), "n"]
    lines = ["| " + " | ".join(head) + " |",
             "|" + "---|" * len(axes) + "---:|" * (len(columns) + 1)]  # fmt: skip
    for key in study.groups if keys is None else keys:
        runs, point = study.groups[key], study.point(key)
        cells = [axis_text(point[a]) for a in axes] + [c.cell(runs).text() for c in columns]
        lines.append("| " + " | ".join([*cells, str(len(runs))]) + " |")
    return "\n".join(lines) + "\n"
