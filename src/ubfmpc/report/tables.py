"""Table I (Experiment I, RMSE of eq. 31 per estimator × cost × output, mean ± std over seeds, the
paper's value beside) and the per-group table of other plants, as Markdown, CSV and LaTeX.
"""

from __future__ import annotations

import csv
import functools
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..paper import TABLE1, TABLE1_ORDER, combo_label
from .claims import _OUTPUT_UNITS
from .groups import GroupedMetrics, GroupKey, _sort_key
from .stats import Stat, _metric, _per_seed

FORMATS = ("md", "csv", "tex")


def table1_rows(groups: GroupedMetrics) -> list[dict[str, Any]]:
    """Table I in long form: one row per (estimator variant, cost, output) on Experiment I.

    The paper's four combinations come first in :data:`~ubfmpc.paper.TABLE1_ORDER` (a row with
    ``n = 0`` and NaN statistics when the archive lacks one), then every other variant present.
    Each row: ``estimator``, ``cost``, ``label``, ``output`` (1-based), ``mean``, ``std``
    (sample, ddof = 1), ``n`` (seeds: runs of one seed that differ only in the keys the paper
    leaves free, such as ``name``, are averaged into one replicate) and ``paper`` (NaN where the
    paper gives none), in SI units (m, rad) — the columns of
    :data:`~ubfmpc.archive.TABLE1_DTYPE` plus ``label``.
    """
    present = {(k.estimator, k.cost) for k in groups if k.experiment == "I"}
    extra = sorted(present - set(TABLE1_ORDER), key=_sort_key)
    rows: list[dict[str, Any]] = []
    for est, cost in (*TABLE1_ORDER, *extra):
        runs = groups.get(GroupKey("I", est, cost), ())
        paper = TABLE1.get((est, cost))
        for i in range(3):
            per_seed = _per_seed(runs, functools.partial(_metric, name="rmse_y", index=i))
            st = Stat.of(list(per_seed.values()))
            rows.append(
                {
                    "estimator": est,
                    "cost": cost,
                    "label": combo_label(est, cost),
                    "output": i + 1,
                    "mean": st.mean,
                    "std": st.std,
                    "n": st.n,
                    "paper": math.nan if paper is None else paper[i],
                }
            )
    return rows


def _columns(rows: Sequence[Mapping[str, Any]]) -> list[tuple[str, str]]:
    seen: list[tuple[str, str]] = []
    for r in rows:
        if (r["estimator"], r["cost"]) not in seen:
            seen.append((r["estimator"], r["cost"]))
    return seen


def _cell(row: Mapping[str, Any], paper: bool = True) -> str:
    if row["n"] == 0:
        ours = "—"
    elif row["n"] == 1:
        ours = f"{1e3 * row['mean']:.3f}"
    else:
        ours = f"{1e3 * row['mean']:.3f} ± {1e3 * row['std']:.3f}"
    if paper and np.isfinite(row["paper"]):
        ours += f" ({1e3 * row['paper']:.2f})"
    return ours


def table1_grid(rows: Sequence[Mapping[str, Any]]) -> tuple[list[str], list[list[str]]]:
    """Table I laid out as the paper's: header ``["i", "UBF & InCF", …]`` and one row per output
    (``"1.012 ± 0.013 (1.01)"``: ours × 10⁻³, mean ± std over seeds, the paper's in brackets),
    then a row ``n`` of the number of seeds per column. Ready for rich or Markdown."""
    cols = _columns(rows)
    by = {(r["estimator"], r["cost"], r["output"]): r for r in rows}
    header = ["i", *(combo_label(e, c) for e, c in cols)]
    body = [[str(i), *(_cell(by[(e, c, i)]) for e, c in cols)] for i in (1, 2, 3)]
    body.append(["n", *(str(by[(e, c, 1)]["n"]) for e, c in cols)])
    return header, body


def _table1_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    header, body = table1_grid(rows)
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---", *(["---:"] * (len(header) - 1))]) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in body]
    return "\n".join(lines) + "\n"


TABLE1_CAPTION = (
    "Experiment (I): RMSE_i (eq. 31) × 10⁻³ per output i (1: x_TCP [m], 2: y_TCP [m], 3: ψ [rad]), "
    "mean ± sample std over the n seeds, the paper's Table I value in brackets."
)


def _table1_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    cols = ["estimator", "cost", "label", "output", "unit", "mean", "std", "n", "paper"]
    writer = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow(
            {
                **{k: r[k] for k in ("estimator", "cost", "label", "output", "n")},
                "unit": _OUTPUT_UNITS[r["output"] - 1],
                **{
                    k: "" if not np.isfinite(r[k]) else repr(float(r[k]))
                    for k in ("mean", "std", "paper")
                },
            }
        )
    return buf.getvalue()


def _tex_cell(row: Mapping[str, Any]) -> str:
    if row["n"] == 0:
        ours = "--"
    elif row["n"] == 1:
        ours = f"${1e3 * row['mean']:.3f}$"
    else:
        ours = f"${1e3 * row['mean']:.3f} \\pm {1e3 * row['std']:.3f}$"
    if np.isfinite(row["paper"]):
        ours += f" ({1e3 * row['paper']:.2f})"
    return ours


def _table1_tex(rows: Sequence[Mapping[str, Any]]) -> str:
    cols = _columns(rows)
    by = {(r["estimator"], r["cost"], r["output"]): r for r in rows}
    heads = [combo_label(e, c).replace("&", r"\&") for e, c in cols]
    lines = [
        "% ubfmpc report: Table I (paper: Kuklisova Pavelkova & Belda, CoDIT 2020); needs booktabs",
        r"\begin{table}[t]",
        r"\centering",
        r"\caption{Experiment (I): $\mathrm{RMSE}_i$ (31) $\times 10^{-3}$, mean $\pm$ std over "
        r"$n$ seeds; the paper's values in brackets.}",
        r"\label{tab:table1}",
        r"\begin{tabular}{l" + "r" * len(cols) + "}",
        r"\toprule",
        "$i$ & " + " & ".join(heads) + r" \\",
        r"\midrule",
    ]
    for i in (1, 2, 3):
        lines.append(f"{i} & " + " & ".join(_tex_cell(by[(e, c, i)]) for e, c in cols) + r" \\")
    lines.append(r"\midrule")
    lines.append("$n$ & " + " & ".join(str(by[(e, c, 1)]["n"]) for e, c in cols) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(lines)
