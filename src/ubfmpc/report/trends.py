"""Figures of a study: the main figures of merit against each numeric axis, and a heatmap when
two axes are numeric.

An axis is numeric when its values are numbers, or lists whose entries all vary by one common
factor (a noise bound ``[1e-3, 1e-3, 1e-3] → [2e-3, 2e-3, 2e-3]``): then the x value is the
first entry. Each panel shows the mean over seeds with a ±ci95 band, one line per combination of
the other axes' values; axes that advance together (``--zip``, ``zip:``) are one axis, drawn
once and labelled by their keys (``sensor.noise_bound = estimator.r``). Panels: the RMSE of each
output (eq. 31), the RMS input increment (mean over inputs), the enclosure rate (mean over the
measured states), the median step time and, for runs that hold, the hold std of each output
(:func:`~ubfmpc.report.summary.main_columns`, the columns of report.md's study table).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..archive import StoredRun
from .study import Study, axis_text, value_label
from .summary import main_columns


def numeric_x(values: Sequence[Any]) -> list[float] | None:
    """The x coordinates of an axis's values, or ``None`` if the axis is not numeric."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return [float(v) for v in values]
    if all(
        isinstance(v, list) and v and all(isinstance(e, int | float) for e in v) for v in values
    ):
        first = np.asarray(values[0], dtype=float)
        if np.any(first == 0):
            return None
        for v in values[1:]:
            ratio = np.asarray(v, dtype=float) / first
            if ratio.shape != first.shape or not np.allclose(ratio, ratio[0], rtol=1e-9):
                return None
        return [float(v[0]) for v in values]
    return None


def _together(study: Study, a: str, b: str) -> bool:
    """True when axes ``a`` and ``b`` advance together (a ``--zip``): each value of one goes
    with one value of the other in every group."""
    pairs = {(axis_text(study.point(k)[a]), axis_text(study.point(k)[b])) for k in study.groups}
    return len(pairs) == len(study.axes[a]) == len(study.axes[b])


def zipped_with(study: Study, axis: str) -> list[str]:
    """The other axes that advance together with ``axis`` (a ``--zip``), in the study's order:
    with ``axis`` they are one axis, whose value fixes theirs."""
    return [b for b in study.axes if b != axis and _together(study, axis, b)]


def axis_label(study: Study, axis: str) -> str:
    """``axis`` named by its keys: ``"sensor.noise_bound = estimator.r"`` for zipped axes."""
    return " = ".join([axis, *zipped_with(study, axis)])


def numeric_axes(study: Study) -> list[str]:
    """The axes of ``study`` that are numeric (module docstring), in order; an axis that
    advances together with an earlier one (zipped) is left out, its figure would repeat."""
    out: list[str] = []
    for a, vals in study.axes.items():
        numeric = len(vals) > 1 and numeric_x(vals) is not None
        if numeric and not any(_together(study, a, b) for b in out):
            out.append(a)
    return out


def _log(xs: Sequence[float]) -> bool:
    """A log axis for positive values that span a factor of 4 or more (evenly spaced ticks
    for doubling and decade steps)."""
    return min(xs) > 0 and max(xs) / min(xs) >= 4


def trend_figure(study: Study, axis: str) -> Figure:
    """The main figures of merit against ``axis`` (mean ± ci95 over seeds), one line for each
    value of the other axes; the axes zipped with ``axis`` are part of it, not other axes."""
    names = [a for a in study.axes if a not in zipped_with(study, axis)]
    along = axis_label(study, axis)
    xs_of = dict(zip((axis_text(v) for v in study.axes[axis]), numeric_x(study.axes[axis]) or [],
                     strict=True))  # fmt: skip
    panels = main_columns([r for runs in study.groups.values() for r in runs])
    cols = 3 if len(panels) > 4 else 2
    rows = math.ceil(len(panels) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows + 0.8), dpi=120, layout="constrained")
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    lines: dict[str, list[tuple[float, list[StoredRun]]]] = {}
    for key, runs in study.groups.items():
        point = study.point(key)
        others = ", ".join(f"{a} = {value_label(point[a])}" for a in names if a != axis)
        others = others or "all runs"
        lines.setdefault(others, []).append((xs_of[axis_text(point[axis])], runs))
    log_x = _log(list(xs_of.values()))
    list_axis = isinstance(study.axes[axis][0], list)
    for column, ax in zip(panels, axes, strict=False):
        for j, (label, pts) in enumerate(lines.items()):
            pts = sorted(pts, key=lambda p: p[0])
            x = [p[0] for p in pts]
            cells = [column.cell(runs) for _, runs in pts]
            mean = np.array([c.mean for c in cells])
            half = np.nan_to_num(np.array([c.ci95 for c in cells]))
            lo, hi = np.maximum(mean - half, 0.0), mean + half  # every panel's figure is ≥ 0
            if column.unit == "%":  # a rate: its band stays within 0 … 100 %
                hi = np.minimum(hi, 100.0)
            colour = f"C{j % 10}"
            ax.plot(x, mean, "o-", color=colour, lw=1.2, ms=4, label=label)
            ax.fill_between(x, lo, hi, color=colour, alpha=0.2, lw=0)
        ax.set_title(column.title, fontsize="medium")
        ax.set_ylabel(column.unit)
        ax.set_xlabel(along if not list_axis else f"{along}\n(first entry; all scale together)")
        if log_x:
            ax.set_xscale("log")
        if len(xs_of) <= 8:
            ax.set_xticks(sorted(xs_of.values()), [f"{v:.3g}" for v in sorted(xs_of.values())])
            ax.minorticks_off()
        ax.grid(True, alpha=0.3)
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    n_seeds = sorted({len(r) for r in study.groups.values()})
    fig.suptitle(f"Figures of merit against {along}: mean ± 95 % CI over "
                 f"{'/'.join(map(str, n_seeds))} seed(s)")  # fmt: skip
    fig.legend(*axes[0].get_legend_handles_labels(), loc="outside lower center",
               ncols=min(3, len(lines)), fontsize="small")  # fmt: skip
    return fig


def heatmap_figure(study: Study, x_axis: str, y_axis: str) -> Figure:
    """Mean RMSE over the outputs (eq. 31, mean over seeds) on the grid of two numeric axes,
    at the first value of every other axis (the axes zipped with either are part of it)."""
    xs = numeric_x(study.axes[x_axis]) or []
    ys = numeric_x(study.axes[y_axis]) or []
    grid = np.full((len(ys), len(xs)), np.nan)
    own = {x_axis, y_axis, *zipped_with(study, x_axis), *zipped_with(study, y_axis)}
    others = [a for a in study.axes if a not in own]
    for key, runs in study.groups.items():
        point = study.point(key)
        if any(point[a] != study.axes[a][0] for a in others):
            continue
        i = [axis_text(v) for v in study.axes[y_axis]].index(axis_text(point[y_axis]))
        j = [axis_text(v) for v in study.axes[x_axis]].index(axis_text(point[x_axis]))
        grid[i, j] = np.mean([np.mean(r.metrics["rmse_y"]) for r in runs])
    fig = Figure(figsize=(6.5, 5.0), dpi=120, layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [f"{v:.3g}" for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:.3g}" for v in ys])
    ax.set_xlabel(axis_label(study, x_axis))
    ax.set_ylabel(axis_label(study, y_axis))
    for i in range(len(ys)):
        for j in range(len(xs)):
            if np.isfinite(grid[i, j]):
                ax.text(j, i, f"{grid[i, j]:.3g}", ha="center", va="center", color="w",
                        fontsize="small")  # fmt: skip
    fig.colorbar(im, ax=ax, label="mean RMSE of the outputs (eq. 31)")
    fixed = ", ".join(f"{a} = {value_label(study.axes[a][0])}" for a in others)
    fig.suptitle("Mean RMSE of the outputs" + (f" ({fixed})" if fixed else ""), fontsize="medium")
    return fig
