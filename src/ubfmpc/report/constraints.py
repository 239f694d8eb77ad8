"""The constraints of a study on the true plant, and what keeping them costs in tracking.

For each constraint of the runs (numbered as ``controller.constraints``, then ``u_max``;
:func:`ubfmpc.metrics.constraint_label`), one table with a row per group of the study, each a
mean ± ci95 over its seeds (:class:`~ubfmpc.report.summary.Cell`):

- the **violation rate**: ``constraint_violated_steps / (steps − 1)`` — the share of the moves
  the run applied after which the true plant was outside the bound (:func:`ubfmpc.metrics.
  true_rows` judges the steps k = 0 … steps − 2);
- the **largest violation** ``constraint_max_violation``, in the unit of the bounded signal;
- the **price**: the RMSE of the noise-free output (``rmse_y_true``, eq. 31 on C x) of each
  output the constraint bounds, and the mean over all outputs (a plant of several);
- the **fallbacks** ``infeasible_steps``: the steps whose hard problem was infeasible.

:func:`price_figure` draws, for each constraint, the violation rate against the RMSE of the
output it bounds (the mean over the outputs for a constraint on none or several): one point per
group with its ci95 in both directions — the price of the guarantee. Colour is the estimator
(or the study's first axis), the marker the robust mode (or the next axis), and each further
axis gets its own panels.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import product
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.container import ErrorbarContainer
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.text import Text
from matplotlib.transforms import Bbox

from ..archive import StoredRun
from ..metrics import constraint_label
from ..mpc.constraints import Constraint, InputRate, OutputBound
from .study import Study, axis_text
from .summary import Cell, Column, shown_unit

#: The caption of :func:`price_figure` in report.md; its file stem.
PRICE_CAPTION = "Violation rate against RMSE — the price of the guarantee"
PRICE_STEM = "constraints-price"

#: The axes drawn as colour and as marker, when the study has them (else its first axes).
COLOUR_AXIS, MARKER_AXIS = "estimator.kind", "controller.robust"

_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


@dataclass(frozen=True)
class Bound:
    """One constraint of a run as the report names it.

    index : its number in the run; label : :func:`~ubfmpc.metrics.constraint_label` and the
    signals it bounds (``"0: output (hard): x_TCP ≤ 80 mm"``); on : the signals without the
    numbers (``"x_TCP"``); outputs : the outputs it bounds (an output constraint), else ();
    unit : the SI unit of its rows when they share one, else ``""``.
    """

    index: int
    label: str
    on: str
    outputs: tuple[int, ...]
    unit: str


def bounds_of(run: StoredRun) -> list[Bound]:
    """The constraints of ``run`` (from its resolved config), one :class:`Bound` each; a
    config that no longer validates gives bare numbers."""
    from ..config import ConfigError, validate_config

    count = np.size(run.metrics.get("constraint_violated_steps", []))
    try:
        values = validate_config(run.config, f"run {run.run_id}").controller.constraint_values()
    except ConfigError:
        values = ()
    if len(values) != count:
        return [Bound(i, f"{i}: constraint", "", (), "") for i in range(count)]
    return [_bound(i, c, run) for i, c in enumerate(values)]


def _bound(index: int, c: Constraint, run: StoredRun) -> Bound:
    info = run.plant
    names, units = {
        "input": (info.input_names, info.input_units),
        "input_rate": (info.input_names, info.input_units),
        "output": (info.output_names, info.output_units),
        "state": (info.state_names, info.state_units),
    }[c.kind]
    sized = c.sized(info.n, info.nu, info.ny)
    lo, hi = np.asarray(sized.lower), np.asarray(sized.upper)
    on = [j for j in range(len(names)) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
    texts: dict[tuple[float, float, str], list[str]] = {}
    for j in on:
        name = names[j]
        if isinstance(c, OutputBound) and c.relative:
            name += " − w"
        elif isinstance(c, InputRate):
            name = "Δ" + name
        texts.setdefault((float(lo[j]), float(hi[j]), units[j]), []).append(name)
    parts = [_side_text(", ".join(which), a, b, unit) for (a, b, unit), which in texts.items()]
    shared = {units[j] for j in on}
    return Bound(
        index,
        f"{constraint_label(index, c)}: {'; '.join(parts)}",
        ", ".join(names[j] for j in on),
        tuple(on) if c.kind == "output" else (),
        shared.pop() if len(shared) == 1 else "",
    )


def _side_text(name: str, lo: float, hi: float, unit: str) -> str:
    """``"x_TCP ≤ 80 mm"``, ``"-4 ≤ u ≤ 4 N·m"`` in the unit shown."""
    shown, factor = shown_unit(unit)
    tail = f" {shown}" if shown != "-" else ""
    if math.isfinite(lo) and math.isfinite(hi):
        return f"{factor * lo:g} ≤ {name} ≤ {factor * hi:g}{tail}"
    if math.isfinite(hi):
        return f"{name} ≤ {factor * hi:g}{tail}"
    return f"{name} ≥ {factor * lo:g}{tail}"


def _of(metric: str, i: int | None = None) -> Callable[[StoredRun], float]:
    def value(run: StoredRun) -> float:
        stored = run.metrics.get(metric)
        if stored is None:
            return math.nan
        return float(np.ravel(np.asarray(stored, dtype=float))[i or 0])

    return value


def constraint_columns(bound: Bound, run: StoredRun) -> tuple[list[Column], Column]:
    """The columns of ``bound``'s table (module docstring), names and units from ``run``, and
    the one of them that is its price: the RMSE of the output it bounds, or the mean over the
    outputs when it bounds none or several (a plant of one output: that output's RMSE)."""
    info = run.plant
    i = bound.index
    shown, factor = shown_unit(bound.unit) if bound.unit else ("rows' units", 1.0)
    moves = lambda r: max(r.steps - 1, 1)  # noqa: E731 — the steps true_rows judges
    columns = [
        Column("violated steps", "%", 100.0,
               lambda r: _of("constraint_violated_steps", i)(r) / moves(r)),
        Column("largest violation", shown, factor, _of("constraint_max_violation", i)),
    ]  # fmt: skip
    outputs = bound.outputs if bound.outputs or info.ny > 1 else (0,)
    for j in outputs:
        unit, scale = shown_unit(info.output_units[j])
        columns.append(Column(f"RMSE of {info.output_names[j]} (true, eq. 31)", unit, scale,
                              _of("rmse_y_true", j)))  # fmt: skip
    price = columns[-1]
    if info.ny > 1:
        mean = Column("RMSE, mean of the outputs (true)", *_mean_unit(run),
                      lambda r: float(np.mean(r.metrics["rmse_y_true"])))  # fmt: skip
        columns.append(mean)
        price = price if len(outputs) == 1 else mean
    return [*columns, Column("fallback steps", "", 1.0, _of("infeasible_steps"))], price


def _mean_unit(run: StoredRun) -> tuple[str, float]:
    """The unit shown for a mean over the outputs (``"mm/mrad"``) and its factor (that of the
    first output; 1 when the outputs are shown with different factors)."""
    shown = [shown_unit(u) for u in run.plant.output_units]
    factors = {f for _, f in shown}
    names = "/".join(dict.fromkeys(u for u, _ in shown))
    return (names, shown[0][1]) if len(factors) == 1 else ("SI units", 1.0)


@dataclass(frozen=True)
class ConstraintTable:
    """The table of one constraint: its title (the label every group shares, or the bare kind
    and signals when the bounds differ between groups), its columns and the groups that have it
    (keys of :attr:`Study.groups`)."""

    index: int
    title: str
    columns: list[Column]
    keys: list[tuple[str, ...]]
    price: Column  # the RMSE it costs (constraint_columns)

    def cells(self, study: Study) -> dict[tuple[str, ...], list[Cell]]:
        """Each group's cells, in the order of :attr:`columns`."""
        return {k: [c.cell(study.groups[k]) for c in self.columns] for k in self.keys}


def constraint_tables(study: Study) -> list[ConstraintTable]:
    """One :class:`ConstraintTable` per constraint index of the study's runs (none without
    constraints)."""
    bounds = {key: bounds_of(runs[0]) for key, runs in study.groups.items()}
    count = max((len(b) for b in bounds.values()), default=0)
    tables = []
    for i in range(count):
        keys = [k for k, b in bounds.items() if len(b) > i]
        first = bounds[keys[0]][i]
        labels = {bounds[k][i].label for k in keys}
        title = first.label if len(labels) == 1 else first.label.split(":")[0] + f" on {first.on}"
        columns, price = constraint_columns(first, study.groups[keys[0]][0])
        tables.append(ConstraintTable(i, title, columns, keys, price))
    return tables


# --------------------------------------------------------------------------- the figure
def _channels(study: Study) -> tuple[str | None, str | None, list[str]]:
    """The axes drawn as colour, as marker, and as panels (module docstring)."""
    order = [a for a in (COLOUR_AXIS, MARKER_AXIS) if a in study.axes]
    order += [a for a in study.axes if a not in order]
    colour = order[0] if order else None
    marker = order[1] if len(order) > 1 else None
    return colour, marker, order[2:]


def price_figure(study: Study, tables: Sequence[ConstraintTable]) -> Figure:
    """Violation rate against the price (module docstring): a panel per constraint and per
    combination of the panel axes; each group one point with its ci95 in x and y (the x bar
    kept within 0 … 100 %), its container labelled by the group. Points that fall on one
    another (the guaranteed ones at 0 %, often) are named in a note beside them."""
    colour_axis, marker_axis, panel_axes = _channels(study)
    colours = {axis_text(v): f"C{j % 10}"
               for j, v in enumerate(study.axes.get(colour_axis or "", []))}  # fmt: skip
    markers = {axis_text(v): _MARKERS[j % len(_MARKERS)]
               for j, v in enumerate(study.axes.get(marker_axis or "", []))}  # fmt: skip
    combos = list(product(*(study.axes[a] for a in panel_axes)))
    panels = [(t, combo) for t in tables for combo in combos]
    cols = min(len(panels), 3)
    rows = math.ceil(len(panels) / cols)
    fig = Figure(figsize=(max(4.8 * cols, 6.4), 3.9 * rows + 1.3), dpi=120, layout="constrained")
    one = len(tables) == 1  # one quantity on each axis: panels share their scales
    axes = fig.subplots(rows, cols, squeeze=False, sharex=one, sharey=one).ravel()
    notes: list[tuple[Axes, list[tuple[str, ErrorbarContainer]]]] = []
    for ax, (table, combo) in zip(axes, panels, strict=False):
        fixed = dict(zip(panel_axes, (axis_text(v) for v in combo), strict=True))
        drawn: list[tuple[str, ErrorbarContainer]] = []
        for key in table.keys:
            point = {a: axis_text(v) for a, v in study.point(key).items()}
            if any(point[a] != v for a, v in fixed.items()):
                continue
            c, m = point.get(colour_axis or ""), point.get(marker_axis or "")
            bars = _point(ax, study.groups[key], table, point, colours.get(c or "", "C0"),
                          markers.get(m or "", "o"))  # fmt: skip
            drawn.append((" ".join(v for v in (c, m) if v is not None), bars))
        where = ", ".join(f"{a} = {v}" for a, v in fixed.items())
        ax.set_title(table.title + (f"\n{where}" if where else ""), fontsize="medium")
        ax.set_xlabel("steps violated on the true plant [%]")
        ax.set_ylabel(table.price.heading)
        ax.axvline(0.0, color="0.6", lw=0.8, zorder=0)
        ax.grid(True, alpha=0.3)
        notes.append((ax, drawn))
    for ax, _ in notes:  # once every panel is drawn: shared panels scale to all their points
        ax.autoscale_view()
        ax.set_xlim(left=min(ax.get_xlim()[0], -1.0))
    for ax in axes[len(panels) :]:
        ax.set_visible(False)
    handles = _legend(colour_axis, colours, marker_axis, markers)
    fig.legend(handles=handles, loc="outside lower center", ncols=2 if markers else 1,
               fontsize="small")  # fmt: skip
    seeds = sorted({len(r) for r in study.groups.values()})
    fig.suptitle(f"{PRICE_CAPTION}\nmean ± 95 % CI over {'/'.join(map(str, seeds))} seed(s) "
                 "per group")  # fmt: skip
    _name_overlaps(fig, notes)
    return fig


def _point(ax: Axes, runs: Sequence[StoredRun], table: ConstraintTable, point: dict[str, Any],
           colour: str, marker: str) -> ErrorbarContainer:  # fmt: skip
    """One group: its mean violation rate and price with their ci95 (NaN bars left out)."""
    x, y = table.columns[0].cell(runs), table.price.cell(runs)
    dx, dy = np.nan_to_num(x.ci95), np.nan_to_num(y.ci95)
    xerr = [[min(dx, x.mean)], [min(dx, 100.0 - x.mean)]]  # a rate stays within 0 … 100 %
    return ax.errorbar([x.mean], [y.mean], xerr=xerr, yerr=[[dy], [dy]], fmt=marker, color=colour,
                ms=7, mfc=colour, mec="k", mew=0.6, elinewidth=1.0, capsize=3,
                label=", ".join(f"{a} = {v}" for a, v in point.items()) or "all runs")  # fmt: skip


#: Points closer than this on the figure [px at its dpi], in both directions, hide one another.
_OVERLAP_PX = 10.0

#: Where a note may go, in fractions of the axes: beside its cluster (offsets from it), or in
#: the corners; the one that covers the fewest points and error bars is taken.
_NOTE_OFFSETS = ((0.05, 0.0), (0.05, 0.22), (0.05, -0.22), (0.3, 0.3), (0.3, -0.3))
_NOTE_CORNERS = ((0.6, 0.88), (0.6, 0.55), (0.3, 0.88))

#: How a note looks: small text in a white box, a grey line to its cluster.
_NOTE: dict[str, Any] = {
    "textcoords": "axes fraction",
    "va": "center",
    "fontsize": "x-small",
    "bbox": {"fc": "w", "ec": "0.7", "alpha": 0.9, "lw": 0.5},
    "arrowprops": {"arrowstyle": "-", "color": "0.5", "lw": 0.6},
}


def _name_overlaps(fig: Figure, panels: Sequence[tuple[Axes, list[tuple[str, Any]]]]) -> None:
    """For each cluster of points that hide one another, a note naming its groups with a line
    to it, put where it covers the fewest points and error bars of its panel. Measured on the
    laid-out figure (final limits and positions), so that the figure file shows what was
    measured."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw_without_rendering()
    for ax, drawn in panels:
        px = [ax.transData.transform(c.lines[0].get_xydata()[0]) for _, c in drawn]
        marks = [_marks(ax, c) for _, c in drawn]
        for members in (m for m in _clusters(px) if len(m) > 1):
            at = np.mean([c.lines[0].get_xydata()[0] for j, (_, c) in enumerate(drawn)
                          if j in members], axis=0)  # fmt: skip
            others = np.vstack([np.zeros((0, 2)), *(marks[j] for j in range(len(drawn))
                                                     if j not in members)])  # fmt: skip
            frac = ax.transAxes.inverted().transform(np.mean([px[j] for j in members], axis=0))
            places = [(frac[0] + dx, frac[1] + dy) for dx, dy in _NOTE_OFFSETS]
            text = "\n".join(sorted(drawn[j][0] for j in members))
            note = ax.annotate(text, (float(at[0]), float(at[1])), xytext=places[0], **_NOTE)
            inside = ax.get_window_extent(renderer)
            size = Text.get_window_extent(note, renderer).padded(4.0)  # the text, not its line
            best, fewest = places[0], math.inf
            for place in [*places, *_NOTE_CORNERS]:
                left, mid = ax.transAxes.transform(place)  # the text's left middle [px]
                box = Bbox.from_bounds(left - 4.0, mid - size.height / 2, size.width, size.height)
                if not (inside.x0 <= box.x0 and box.x1 <= inside.x1 and inside.y0 <= box.y0
                        and box.y1 <= inside.y1):  # fmt: skip
                    continue
                covered = int(
                    np.sum(
                        (others[:, 0] >= box.x0)
                        & (others[:, 0] <= box.x1)
                        & (others[:, 1] >= box.y0)
                        & (others[:, 1] <= box.y1)
                    )
                )
                if covered < fewest:
                    best, fewest = place, covered
            note.set_position(best)


def _marks(ax: Axes, container: ErrorbarContainer) -> np.ndarray:
    """A group's marker and points along its error bars, in pixels (what a note would cover)."""
    along = np.linspace(0.0, 1.0, 12)[:, None]
    pts = [container.lines[0].get_xydata()]
    for bars in container.lines[2]:
        for a, b in bars.get_segments():
            pts.append(np.asarray(a) + along * (np.asarray(b) - np.asarray(a)))
    data = np.vstack(pts)
    return np.asarray(ax.transData.transform(data))


def _clusters(px: Sequence[np.ndarray]) -> list[list[int]]:
    """The points (in pixels) in groups that hide one another (:data:`_OVERLAP_PX`)."""
    clusters: list[list[int]] = []
    for i, p in enumerate(px):
        near = [c for c in clusters if any(np.all(np.abs(p - px[j]) < _OVERLAP_PX) for j in c)]
        clusters = [c for c in clusters if c not in near] + [[i, *(j for c in near for j in c)]]
    return clusters


def _legend(colour_axis: str | None, colours: dict[str, str], marker_axis: str | None,
            markers: dict[str, str]) -> list[Line2D]:  # fmt: skip
    """Colour entries (filled circles) in the first column, marker entries (grey) in the
    second (blank entries pad the shorter)."""
    first = [
        Line2D(
            [], [], ls="", marker="o", color=c, mec="k", mew=0.6, ms=7, label=f"{colour_axis} = {v}"
        )
        for v, c in colours.items()
    ]
    second = [
        Line2D(
            [],
            [],
            ls="",
            marker=m,
            color="0.55",
            mec="k",
            mew=0.6,
            ms=7,
            label=f"{marker_axis} = {v}",
        )
        for v, m in markers.items()
    ]
    if not second:
        return first
    rows = max(len(first), len(second))
    blank = Line2D([], [], ls="", label=" ")
    return [*first, *[blank] * (rows - len(first)), *second, *[blank] * (rows - len(second))]
