"""Comparing runs (``ubfmpc compare``): what differs in their configs, and how their figures of
merit differ.

Each side of a comparison is an archive (all its complete runs, seeds as replicates) or one run
of it (``path.h5:RUN_ID``). For every figure of merit and component the comparison gives each
side's mean over its runs and the difference to the first side; where two sides share seeds,
the runs pair up by seed and it also gives the paired mean difference (other − first) with the
half-width of its 95 % confidence interval (Student's t over the pairs; NaN for one pair).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .api import Run, load
from .archive import ArchiveError
from .config import flatten, varying_keys
from .metrics import COMPONENTS, component_names
from .plants.base import PlantInfo
from .report.study import ci95


class CompareError(ValueError):
    """The runs cannot be compared: they are of different plants."""


@dataclass(frozen=True)
class Side:
    """One side of a comparison: a label (the argument as given) and its complete runs."""

    label: str
    runs: list[Run]


def resolve(arg: str) -> Side:
    """``path.h5`` (its complete runs) or ``path.h5:RUN_ID`` (that run) as a :class:`Side`;
    :class:`~ubfmpc.archive.ArchiveError` naming what is missing."""
    path, _, rid = arg.rpartition(":") if ":" in Path(arg).name else (arg, "", "")
    runs = [r for r in load(path) if r.status == "complete"]
    if rid:
        runs = [r for r in runs if r.run_id == rid]
        if not runs:
            raise ArchiveError(
                f"{path}: no complete run {rid!r}; `ubfmpc show {path}` lists its runs"
            )
    elif not runs:
        raise ArchiveError(f"{path}: no complete run to compare")
    return Side(arg, runs)


#: What makes two runs' signals the same signals: the plant's name, and the names and units of
#: its states, inputs and outputs (PlantInfo attributes).
SIGNALS = ("name", "output_names", "output_units", "state_names", "state_units", "input_names",
           "input_units")  # fmt: skip


def _plant_difference(a: PlantInfo, b: PlantInfo) -> str | None:
    """How plant record ``b`` differs from ``a`` (:data:`SIGNALS`), or ``None``."""
    for attr in SIGNALS:
        va, vb = getattr(a, attr), getattr(b, attr)
        if va != vb:
            return "" if attr == "name" else f", whose {attr.replace('_', ' ')} differ: {va}, {vb}"
    return None


def same_plant(sides: Sequence[Side]) -> None:
    """Raise :class:`CompareError`, naming both plants, unless every run of every side is of
    the plant of side A's first run — the same plant name and the same names and units of its
    states, inputs and outputs: a difference of metrics is meaningless otherwise (an angle in
    rad minus a position in m)."""
    first = sides[0].runs[0].plant
    for i, side in enumerate(sides):
        for run in side.runs:
            detail = _plant_difference(first, run.plant)
            if detail is not None:
                raise CompareError(
                    f"compare: A ({sides[0].label}) is of plant {first.name!r} and "
                    f"{chr(65 + i)} ({side.label}, run {run.run_id}) of plant "
                    f"{run.plant.name!r}{detail}; runs of different plants cannot be compared "
                    "signal by signal — compare runs of one plant"
                )


def config_differences(sides: Sequence[Side]) -> dict[str, list[str]]:
    """The config keys that differ between the sides (``name`` aside), each with every side's
    value — or ``"…"`` (varies) when a side's runs disagree — as text."""
    import json

    per_side = [varying_keys([r.config for r in s.runs]) for s in sides]
    values = [[flatten(r.config) for r in s.runs] for s in sides]
    keys = varying_keys([r.config for s in sides for r in s.runs], ignore=("name",))
    out: dict[str, list[str]] = {}
    for key in keys:
        row = ["…" if key in inner else json.dumps(flat[0].get(key))
               for inner, flat in zip(per_side, values, strict=True)]  # fmt: skip
        if len(set(row)) > 1 or "…" in row:
            out[key] = row
    return out


def _values(run: Run, metric: str) -> tuple[np.ndarray, list[str]]:
    arr = np.ravel(np.asarray(run.metrics[metric], dtype=float))
    return arr, component_names(metric, run.plant, arr.size)


def _units(metric: str, plant: PlantInfo, size: int) -> list[str]:
    """The units of the signals the ``size`` components of ``metric`` belong to, ``""`` each
    for the metrics that are not per signal."""
    attr = COMPONENTS.get(metric)
    units = list(getattr(plant, attr.replace("_names", "_units"))) if attr else []
    return units if len(units) == size else [""] * size


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return float(np.mean(finite)) if finite else math.nan


def metric_rows(sides: Sequence[Side]) -> list[dict[str, Any]]:
    """One row per figure of merit × component shared by every side: ``metric``,
    ``component``, ``unit`` (of its signal, SI; ``""`` if not per signal), ``means`` (one per
    side), ``diffs`` (each side − the first) and ``paired`` (per other side: (mean of the
    per-seed differences, ci95, pairs) or None without shared seeds); all in SI units. A row
    that does not apply to any side (NaN in every run: the hold figures of runs that do not
    hold) is left out. :class:`CompareError` if the runs are of different plants
    (:func:`same_plant`)."""
    same_plant(sides)
    metrics = [
        m for m in sides[0].runs[0].metrics if all(m in r.metrics for s in sides for r in s.runs)
    ]
    rows = []
    first = {r.seed: r for r in sides[0].runs}
    for metric in metrics:
        arrays = [[_values(r, metric)[0] for r in s.runs] for s in sides]
        names = _values(sides[0].runs[0], metric)[1]
        units = _units(metric, sides[0].runs[0].plant, len(names))
        for i, component in enumerate(names):
            means = [_mean([a[i] for a in side]) for side in arrays]
            if not any(math.isfinite(m) for m in means):
                continue
            paired: list[tuple[float, float, int] | None] = []
            for s in sides[1:]:
                d = [_values(r, metric)[0][i] - _values(first[r.seed], metric)[0][i]
                     for r in s.runs if r.seed in first]  # fmt: skip
                d = [x for x in d if math.isfinite(x)]
                paired.append((float(np.mean(d)), ci95(d), len(d)) if d else None)
            rows.append({"metric": metric, "component": component, "unit": units[i],
                         "means": means, "diffs": [m - means[0] for m in means[1:]],
                         "paired": paired})  # fmt: skip
    return rows


def run_labels(sides: Sequence[Side], per_side: int) -> list[tuple[str, Run]]:
    """The first ``per_side`` runs of every side, each with a label that says which run it is:
    the side's letter and file (and run id, if given), the values of the config keys that
    differ between the sides (:func:`config_differences`) and, where a side has several runs,
    the seed — e.g. ``A: a.h5, controller.horizon=3``."""
    keys = list(config_differences(sides))
    out = []
    for i, side in enumerate(sides):
        for run in side.runs[:per_side]:
            flat = flatten(run.config)
            parts = [f"{chr(65 + i)}: {Path(side.label).name}"]
            parts += [f"{k}={_text(flat.get(k))}" for k in keys if k != "seed"]
            if len(side.runs) > 1 or "seed" in keys:
                parts.append(f"seed {run.seed}")
            out.append((", ".join(parts), run))
    return out


def _text(value: Any) -> str:
    import json

    return value if isinstance(value, str) else json.dumps(value)
