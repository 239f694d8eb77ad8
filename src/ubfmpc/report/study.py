"""A study: the axes a sweep varied, its runs grouped by them, and the tidy table of every figure
of merit per group.

The axes are the config keys whose values differ between the complete runs, other than ``seed``
(the estimator and the cost among them when they vary). Runs are grouped by the values of all
axes at once — nothing is pooled — and only runs that differ in nothing but their seed are
replicates. ``name`` is an axis when it tells runs apart that the other axes do not (two
configs alike but for their names are two groups); a name that only labels the other axes'
values (``exp1``, ``exp2`` beside their ``reference.stop_at``) is left out of the table, where
it would repeat them. A key a resolved config leaves out at its neutral default
(``controller.robust: none``) reads as that default. Statistics per group:
mean, sample std (ddof 1) and the half-width of the 95 % confidence interval of the mean,
``ci95 = t_{0.975, n−1} · std / √n`` (Student's t over the seeds; NaN for one seed).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..archive import StoredRun
from ..config import flatten, schema_order, varying_keys
from ..metrics import component_names
from .groups import COST_ORDER, ESTIMATOR_ORDER

#: The key of the replicates, never an axis.
NOT_AXES = ("seed",)

#: An axis only when it separates runs that the other axes do not (module docstring).
LABEL_AXES = ("name",)


def ci95(values: Sequence[float]) -> float:
    """Half-width of the 95 % confidence interval of the mean (Student's t, n − 1 dof)."""
    from scipy.stats import t

    x = np.asarray([v for v in values if np.isfinite(v)], dtype=float)
    if x.size < 2:
        return math.nan
    return float(t.ppf(0.975, x.size - 1) * np.std(x, ddof=1) / math.sqrt(x.size))


def axis_text(value: Any) -> str:
    """An axis value as a label: numbers and strings as they are, lists and null as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def value_label(value: Any) -> str:
    """An axis value for a reader (legends, Markdown tables): :func:`axis_text`, but a list of
    one number repeated reads ``all 1e-07`` (a six-state ρ fits a legend)."""
    numbers = isinstance(value, list) and all(_is_number(v) for v in value)
    if numbers and len(value) > 1 and len(set(value)) == 1:
        return f"all {value[0]:g}"
    return axis_text(value)


@dataclass(frozen=True)
class Study:
    """The axes (key → distinct values, in order of appearance) and the groups: for each point
    of the axes present in the archive (a tuple of values, one per axis), its runs by seed."""

    axes: dict[str, list[Any]]
    groups: dict[tuple[str, ...], list[StoredRun]]

    def point(self, key: tuple[str, ...]) -> dict[str, Any]:
        """The axis values of a group, decoded from its key."""
        return {axis: json.loads(k) for axis, k in zip(self.axes, key, strict=True)}


def _sorted(key: str, values: list[Any]) -> list[Any]:
    """Numbers ascending, lists of numbers by their first entry; the estimator and the cost in
    the report's order (UBF, WIN, KF, …; InCF, StCF), other names (strings) with the schema's
    default first, then alphabetically; anything else as it came."""
    if all(_is_number(v) for v in values):
        return sorted(values)
    if all(isinstance(v, list) and v and _is_number(v[0]) for v in values):
        return sorted(values, key=lambda v: v[0])
    if key in NAMED_ORDER and all(isinstance(v, str) for v in values):
        return sorted(values, key=lambda v: (NAMED_ORDER[key].get(v, len(NAMED_ORDER[key])), v))
    if all(isinstance(v, str) for v in values):
        default = schema_default(key)
        return sorted(values, key=lambda v: (v != default, v))
    return values


#: The order of the values of the axes the report knows by name.
NAMED_ORDER = {"estimator.kind": ESTIMATOR_ORDER, "controller.cost": COST_ORDER}


def schema_default(key: str) -> Any:
    """The schema's default of the dotted ``key`` (that of the paper's robot for a plant-sized
    key); ``None`` for a key the schema does not have or a value that is not a plain number,
    name or flag (an empty list for an empty sequence)."""
    value: Any = _default_config()
    for part in key.split("."):
        value = getattr(value, part, None)
    if isinstance(value, tuple | list) and not value:
        return []
    return value if value is None or isinstance(value, str | int | float | bool) else None


@functools.cache
def _default_config() -> Any:
    from ..config import Config

    return Config()


def _values(runs: Sequence[StoredRun], keys: Sequence[str]) -> list[dict[str, Any]]:
    """Each run's values of the dotted ``keys``; a key its resolved config leaves out (the
    neutral default of a feature that is off, such as ``controller.robust: none``) takes the
    schema's default, so that it reads as that value, not as null."""
    flats = [flatten(r.config) for r in runs]
    return [{k: flat[k] if k in flat else schema_default(k) for k in keys} for flat in flats]


def run_point(run: StoredRun, keys: Sequence[str]) -> dict[str, Any]:
    """The values of the dotted ``keys`` in ``run``'s config, a key left out at its neutral
    default read as that default (as the study's groups do)."""
    return _values([run], keys)[0]


def find_study(runs: Sequence[StoredRun]) -> Study:
    """The axes of ``runs`` and the runs grouped by all of them (sorted by seed)."""
    keys = list(varying_keys([r.config for r in runs], ignore=NOT_AXES))
    values = _values(runs, keys)
    axes: dict[str, list[Any]] = {}
    for k in keys:
        distinct = list({json.dumps(v[k], sort_keys=True): v[k] for v in values}.values())
        if len(distinct) > 1:
            axes[k] = distinct
    for label in LABEL_AXES:
        if label in axes and not _separates(values, label, [a for a in axes if a != label]):
            del axes[label]
    order = schema_order()
    axes = {
        k: _sorted(k, v)
        for k, v in sorted(axes.items(), key=lambda kv: (order.get(kv[0], len(order)), kv[0]))
    }
    groups: dict[tuple[str, ...], list[StoredRun]] = {}
    for r, v in zip(runs, values, strict=True):
        groups.setdefault(_point(v, list(axes)), []).append(r)
    rank = {a: [json.dumps(v, sort_keys=True) for v in vals] for a, vals in axes.items()}
    ordered = sorted(groups, key=lambda k: [rank[a].index(v) for a, v in zip(axes, k, strict=True)])
    return Study(axes, {k: sorted(groups[k], key=lambda r: r.seed) for k in ordered})


def _separates(values: Sequence[Mapping[str, Any]], key: str, others: Sequence[str]) -> bool:
    """Whether runs (their ``values``) alike in every key of ``others`` differ in ``key``."""
    seen: dict[tuple[str, ...], tuple[str, ...]] = {}
    for v in values:
        if seen.setdefault(_point(v, others), _point(v, [key])) != _point(v, [key]):
            return True
    return False


def _point(values: Mapping[str, Any], keys: Sequence[str]) -> tuple[str, ...]:
    """The ``values`` of ``keys`` as JSON text (a group's key)."""
    return tuple(json.dumps(values[k], sort_keys=True) for k in keys)


def study_rows(study: Study) -> list[dict[str, Any]]:
    """The tidy table: one row per group × metric × component with one column per axis (its
    dotted key), ``metric``, ``component`` (a state/output/input name, empty for a scalar),
    ``mean``, ``std``, ``ci95`` and ``n`` (the runs with a finite value). SI units. A component
    with no finite value in a group has no row there: it does not apply to those runs (the hold
    figures of runs that do not stop and hold)."""
    rows: list[dict[str, Any]] = []
    for key, runs in study.groups.items():
        point = study.point(key)
        metrics = [m for m in runs[0].metrics if all(m in r.metrics for r in runs)]
        for metric in metrics:
            values = np.array([np.ravel(np.asarray(r.metrics[metric], dtype=float)) for r in runs])
            for i, component in enumerate(component_names(metric, runs[0].plant, values.shape[1])):
                col = values[:, i]
                finite = col[np.isfinite(col)]
                if not finite.size:
                    continue
                rows.append({
                    **point,
                    "metric": metric,
                    "component": component,
                    "mean": float(np.mean(finite)),
                    "std": float(np.std(finite, ddof=1)) if finite.size > 1 else math.nan,
                    "ci95": ci95(finite),
                    "n": int(finite.size),
                })  # fmt: skip
    return rows


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def archive_rows(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> list[dict[str, Any]]:
    """``rows`` for ``/tables/study``: an axis whose values are all numbers stays numeric; any
    other axis is text (strings as they are, lists, booleans and null as JSON text), so each
    column has one type."""
    textual = [a for a in axes if not all(_is_number(r[a]) for r in rows)]
    return [{**r, **{a: axis_text(r[a]) for a in textual}} for r in rows]


STUDY_COLUMNS = ("metric", "component", "mean", "std", "ci95", "n")


def study_csv(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> str:
    """The tidy table as CSV: the axis columns, then :data:`STUDY_COLUMNS`."""
    import csv
    import io

    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow([*axes, *STUDY_COLUMNS])
    for r in archive_rows(rows, axes):
        writer.writerow([r[c] for c in (*axes, *STUDY_COLUMNS)])
    return buf.getvalue()


def study_markdown(rows: Sequence[Mapping[str, Any]], axes: Sequence[str]) -> str:
    """The tidy table as Markdown (4 significant digits)."""
    head = [*axes, *STUDY_COLUMNS]
    lines = ["| " + " | ".join(f"`{h}`" if h in axes else h for h in head) + " |",
             "|" + "---|" * len(axes) + "---|---|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        cells = [value_label(r[a]) for a in axes] + [r["metric"], r["component"]]
        cells += [f"{r[c]:.4g}" for c in ("mean", "std", "ci95")] + [str(r["n"])]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"
