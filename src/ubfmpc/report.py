"""The paper's results regenerated from an archive: Table I, Fig. 2–4, the claims (docs/model.md).

:func:`make_report` reads a ubfmpc archive (one run or a sweep) and writes, into ``out_dir``,

* ``table1.md`` / ``table1.csv`` / ``table1.tex`` — Table I (Experiment I, RMSE_i of eq. 31,
  × 10⁻³) as mean ± std over seeds, the paper's value beside each, plus extra columns for any
  other estimator variant in the archive (KF, UBF joint update, …);
* ``fig2-wireframe``, ``fig3-inputs``, ``fig4-outputs``, ``estimation-bands`` — each as PNG and
  PDF; a figure whose runs are missing is skipped with a note;
* ``report.md`` — the table, the four claims with their decision rules, numbers and verdicts,
  links to the figures, the runs used, the failed runs and the provenance.

It also writes ``/tables/table1`` into the archive (:data:`ubfmpc.archive.TABLE1_DTYPE`), the
only write it makes there. It never simulates: every number comes from the stored ``metrics/``
of the runs and every curve from their stored trajectories (habit 10).

Runs and groups
---------------
A run's experiment comes from its stored config: ``reference.stop_at`` null → Experiment I (the
whole path), set → Experiment II (stop and hold). Runs are grouped by :class:`GroupKey` =
(experiment, estimator variant, cost); the variant is the estimator kind, with the UBF update
appended when it is not the paper's (``ubf`` = paper two-stage update, ``ubf-joint``). Seeds are
replicates. Failed runs (and runs that cannot be read) are listed and excluded.

Decision rules of the claims (docs/model.md)
----------------------------------------
Every comparison sets side A (the claim's subject) against side B over the seeds of a group.
Statistics: mean and sample std (ddof = 1; NaN for one seed) over the runs of a group.

* ``A < B``: holds iff mean(A) < mean(B). ``A > B`` likewise.
* ``A ≈ B``: holds iff ``TOLERANCE[0] ≤ mean(A)/mean(B) ≤ TOLERANCE[1]`` (= [0.8, 1.25]).

Seed agreement, reported beside each comparison (it does not change the verdict): seeds present
on both sides are paired, and the agreement is the fraction of pairs for which the per-seed
comparison goes the same way as the rule; the per-pair ratio A/B is given as mean ± std. Without
common seeds every run of A is paired with every run of B ("unpaired").

A claim *holds* iff each of its deciding comparisons holds, *does not hold* if any fails, and
*cannot be checked* when none of them can be made (a side has no complete run). Comparisons
that can be made while others cannot are decided, and the missing ones are named in the claim.

(a) smoother control: for each cost, ``mean(du_rms)`` over the 4 inputs, UBF < WIN (Exp. I).
(b) comparable RMSE: for each cost and each output i, ``rmse_y[i]`` UBF ≈ WIN (Exp. I).
(c) InCF larger RMSE: for each estimator (UBF, WIN) and outputs 1–2, ``rmse_y[i]`` InCF > StCF
    (Exp. I).
(d) better stabilisation: for each cost and outputs 1–2, ``hold_std[i]`` UBF < WIN (Exp. II);
    ``hold_p2p[i]`` is reported beside it as supporting evidence, not deciding.
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import os
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from . import __version__
from .archive import Archive, ArchiveError, StoredRun, load_result
from .loop import RunResult
from .paper import COST_NAMES, TABLE1, TABLE1_ORDER, combo_label, is_paper_plant

FORMATS = ("md", "csv", "tex")

#: The interval of the ratio UBF/WIN within which claim (b) calls two RMSEs comparable.
TOLERANCE: tuple[float, float] = (0.8, 1.25)

#: Width of the zoom window of Fig. 3 [s].
FIG3_WINDOW = 1.5

#: Inputs (0-based) and outputs (0-based) of the paper's Fig. 3 and Fig. 4.
FIG3_INPUTS = (1, 3)
FIG4_OUTPUTS = (0, 1)

Experiment = Literal["I", "II"]
Verdict = Literal["holds", "does not hold", "cannot be checked"]

_ESTIMATOR_ORDER = {"ubf": 0, "ubf-joint": 1, "win": 2, "kf": 3}
_COST_ORDER = {"incf": 0, "stcf": 1}
_OUTPUT_NAMES = ("x_TCP", "y_TCP", "ψ")
_OUTPUT_UNITS = ("m", "m", "rad")
_STATE_NAMES = ("x", "y", "ψ", "ẋ", "ẏ", "ψ̇")
_STATE_UNITS = ("mm", "mm", "mrad", "mm/s", "mm/s", "mrad/s")
_DPI = 120


class ReportError(ValueError):
    """The report cannot be made as asked (no complete run, unwritable output, bad format)."""


# --------------------------------------------------------------------------- runs and groups
class GroupKey(NamedTuple):
    """Runs that differ only in their seed: ``experiment`` "I"/"II", ``estimator`` variant
    (``ubf``, ``ubf-joint``, ``win``, ``kf``), ``cost`` (``incf``/``stcf``)."""

    experiment: str
    estimator: str
    cost: str


def _sort_key(key: tuple[str, str]) -> tuple[int, str, int, str]:
    est, cost = key
    return (_ESTIMATOR_ORDER.get(est, 9), est, _COST_ORDER.get(cost, 9), cost)


def classify(config: Mapping[str, Any]) -> tuple[str, str, str]:
    """(experiment, estimator variant, cost) of a resolved config.

    Experiment I iff ``reference.stop_at`` is null; the UBF variant is ``ubf`` for the paper's
    update and ``ubf-<update>`` otherwise. Raises ``KeyError`` for a config without these keys.
    """
    experiment = "I" if config["reference"]["stop_at"] is None else "II"
    kind = str(config["estimator"]["kind"])
    if kind == "ubf":
        update = str(config["estimator"].get("ubf", {}).get("update", "paper"))
        if update != "paper":
            kind = f"ubf-{update}"
    return experiment, kind, str(config["controller"]["cost"])


def group_key(run: StoredRun) -> GroupKey:
    """The group of a run: its experiment, estimator variant and cost (experiment ``"?"`` for
    a run stored without its config)."""
    try:
        return GroupKey(*classify(run.config))
    except (KeyError, TypeError, AttributeError):
        return GroupKey("?", run.estimator, run.cost)


def _exp(run: StoredRun) -> str:
    return group_key(run).experiment


def _combo(run: StoredRun) -> tuple[str, str]:
    key = group_key(run)
    return key.estimator, key.cost


def run_label(run: StoredRun) -> str:
    """``"UBF & InCF"`` etc."""
    return combo_label(*_combo(run))


def is_paper_run(run: StoredRun) -> bool:
    """A run of the paper's robot (the only ones Table I, the claims and Figs. 2–4 use)."""
    return is_paper_plant(run.plant.name)


#: Per group, the (seed, metrics) of its complete runs — what the rules below consume.
GroupedMetrics = Mapping[GroupKey, Sequence[tuple[int, Mapping[str, Any]]]]


def group_metrics(
    entries: Iterable[StoredRun],
) -> dict[GroupKey, list[tuple[int, Mapping[str, Any]]]]:
    """Complete runs grouped by :class:`GroupKey`, each as (seed, metrics), by seed."""
    out: dict[GroupKey, list[tuple[int, Mapping[str, Any]]]] = {}
    for e in entries:
        out.setdefault(group_key(e), []).append((e.seed, e.metrics))
    return {k: sorted(v, key=lambda sv: sv[0]) for k, v in out.items()}


#: The figures of merit tabulated per group for plants other than the paper's robot, with the
#: plant's names their components are labelled by.
GROUP_METRICS: dict[str, str] = {
    "rmse_y": "output_names",
    "rmse_y_true": "output_names",
    "rmse_x_hat": "state_names",
    "du_rms": "input_names",
    "enclosure_rate": "state_names",
    "empty_events": "",
    "step_median": "",
}


def plant_group_rows(entries: Sequence[StoredRun]) -> list[dict[str, Any]]:
    """Long-form table of :data:`GROUP_METRICS` per group — runs with the same plant, name,
    estimator and cost, seeds as replicates: one row per group × metric × component with the
    mean, the sample std (ddof 1; NaN for one run) and n. SI units."""
    groups: dict[tuple[str, str, str, str], list[StoredRun]] = {}
    for e in entries:
        groups.setdefault((e.plant.name, e.name, *_combo(e)), []).append(e)
    rows: list[dict[str, Any]] = []
    for (plant, name, est, cost), runs in sorted(groups.items()):
        info = runs[0].plant
        for metric, names_attr in GROUP_METRICS.items():
            names = getattr(info, names_attr) if names_attr else ("",)
            for i, component in enumerate(names):
                values = [
                    float(np.ravel(e.metrics[metric])[i]) for e in runs if metric in e.metrics
                ]
                st = Stat.of(values)
                rows.append({"plant": plant, "name": name, "estimator": est, "cost": cost,
                             "metric": metric, "component": component, "mean": st.mean,
                             "std": st.std, "n": st.n})  # fmt: skip
    return rows


_GROUP_COLUMNS = ("plant", "name", "estimator", "cost", "metric", "component", "mean", "std", "n")


def _groups_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(_GROUP_COLUMNS), lineterminator="\n")
    writer.writeheader()
    writer.writerows({k: r[k] for k in _GROUP_COLUMNS} for r in rows)
    return buf.getvalue()


def _groups_markdown(rows: Sequence[Mapping[str, Any]]) -> str:
    lines = [
        "| plant | name | combination | metric | component | mean | std | n |",
        "|---|---|---|---|---|---:|---:|---:|",
    ]
    lines += [
        f"| {r['plant']} | {r['name']} | {combo_label(r['estimator'], r['cost'])} | "
        f"{r['metric']} | {r['component']} | {r['mean']:.4g} | {r['std']:.3g} | {r['n']} |"
        for r in rows
    ]
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- statistics
@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation (ddof = 1; NaN for n < 2) of n values."""

    mean: float
    std: float
    n: int

    @staticmethod
    def of(values: Sequence[float]) -> Stat:
        """The statistics of the finite ``values`` (NaN mean when there are none)."""
        v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
        if v.size == 0:
            return Stat(math.nan, math.nan, 0)
        std = float(np.std(v, ddof=1)) if v.size > 1 else math.nan
        return Stat(float(np.mean(v)), std, int(v.size))


def _metric(metrics: Mapping[str, Any], name: str, index: int | slice | None = None) -> float:
    """A scalar figure of merit: ``metrics[name][index]``, the mean over a slice, NaN if absent."""
    if name not in metrics:
        return math.nan
    value = np.asarray(metrics[name], dtype=float)
    if index is None:
        return float(np.mean(value))
    return float(np.mean(np.atleast_1d(value[index])))


def _per_seed(
    runs: Sequence[tuple[int, Mapping[str, Any]]], f: Callable[[Mapping[str, Any]], float]
) -> dict[int, float]:
    """seed → f(metrics), averaging runs that share a seed; NaN values are dropped."""
    acc: dict[int, list[float]] = {}
    for seed, m in runs:
        v = f(m)
        if np.isfinite(v):
            acc.setdefault(seed, []).append(v)
    return {s: float(np.mean(v)) for s, v in sorted(acc.items())}


# --------------------------------------------------------------------------- comparisons
Relation = Literal["<", ">", "≈"]


@dataclass(frozen=True)
class Comparison:
    """One decided comparison of a claim: side A ``relation`` side B on one figure of merit.

    ``a``, ``b``: statistics over the runs of each side; ``ratio_of_means`` = mean(A)/mean(B);
    ``pair_ratio``: mean ± std of the per-pair ratios A/B; ``agree``: fraction of pairs for
    which the per-pair comparison goes the rule's way (NaN without pairs); ``paired``: whether
    pairs share a seed; ``holds``: the rule's answer, ``None`` when a side has no value.
    ``decides``: whether the claim's verdict uses it (others are supporting evidence).
    """

    what: str
    metric: str
    relation: Relation
    a_label: str
    b_label: str
    a: Stat
    b: Stat
    ratio_of_means: float
    pair_ratio: Stat
    n_pairs: int
    agree: float
    paired: bool
    holds: bool | None
    unit: str = ""
    scale: float = 1.0
    decides: bool = True
    missing: str = ""


def _relation_holds(relation: Relation, a: float, b: float) -> bool:
    if relation == "<":
        return a < b
    if relation == ">":
        return a > b
    ratio = a / b if b != 0 else math.inf
    return TOLERANCE[0] <= ratio <= TOLERANCE[1]


def compare(
    what: str,
    metric: str,
    relation: Relation,
    a: tuple[str, Mapping[int, float]],
    b: tuple[str, Mapping[int, float]],
    *,
    unit: str = "",
    scale: float = 1.0,
    decides: bool = True,
) -> Comparison:
    """Decide ``A relation B`` by the means over seeds (module docstring, "Decision rules").

    ``a``, ``b``: (label, seed → value). A side without values gives ``holds = None`` and
    ``missing`` naming it.
    """
    (a_label, av), (b_label, bv) = a, b
    sa, sb = Stat.of(list(av.values())), Stat.of(list(bv.values()))
    missing = " and ".join(lbl for lbl, st in ((a_label, sa), (b_label, sb)) if st.n == 0)
    if missing:
        nan = math.nan
        return Comparison(
            what,
            metric,
            relation,
            a_label,
            b_label,
            sa,
            sb,
            nan,
            Stat(nan, nan, 0),
            0,
            nan,
            False,
            None,
            unit,
            scale,
            decides,
            missing,
        )
    common = sorted(set(av) & set(bv))
    paired = bool(common)
    pairs = (
        [(av[s], bv[s]) for s in common]
        if paired
        else [(x, y) for x in av.values() for y in bv.values()]
    )
    ratios = [x / y if y != 0 else math.inf for x, y in pairs]
    agree = float(np.mean([_relation_holds(relation, x, y) for x, y in pairs]))
    ratio_of_means = sa.mean / sb.mean if sb.mean != 0 else math.inf
    return Comparison(
        what=what,
        metric=metric,
        relation=relation,
        a_label=a_label,
        b_label=b_label,
        a=sa,
        b=sb,
        ratio_of_means=ratio_of_means,
        pair_ratio=Stat.of(ratios),
        n_pairs=len(pairs),
        agree=agree,
        paired=paired,
        holds=_relation_holds(relation, sa.mean, sb.mean),
        unit=unit,
        scale=scale,
        decides=decides,
    )


@dataclass(frozen=True)
class Claim:
    """A claim of the paper (docs/model.md) with its rule, the comparisons and the verdict."""

    key: str
    statement: str
    rule: str
    comparisons: tuple[Comparison, ...]
    verdict: Verdict
    notes: tuple[str, ...] = ()


def decide(key: str, statement: str, rule: str, comparisons: Sequence[Comparison]) -> Claim:
    """The verdict from the deciding comparisons: holds iff all that can be made hold; cannot
    be checked iff none can be made. Missing comparisons are named in ``notes``."""
    deciding = [c for c in comparisons if c.decides]
    made = [c for c in deciding if c.holds is not None]
    notes = tuple(
        f"not checked: {c.what} (no complete run of {c.missing})"
        for c in deciding
        if c.holds is None
    )
    verdict: Verdict
    if not made:
        verdict = "cannot be checked"
    elif all(c.holds for c in made):
        verdict = "holds"
    else:
        verdict = "does not hold"
    return Claim(key, statement, rule, tuple(comparisons), verdict, notes)


def _side(
    groups: GroupedMetrics, key: GroupKey, f: Callable[[Mapping[str, Any]], float]
) -> tuple[str, dict[int, float]]:
    label = combo_label(key.estimator, key.cost) + f" (Exp. {key.experiment})"
    return label, _per_seed(groups.get(key, ()), f)


def _per_output(
    groups: GroupedMetrics,
    label: tuple[str, str],
    metric: str,
    i: int,
    relation: Relation,
    a: GroupKey,
    b: GroupKey,
    *,
    micro: bool = False,
    decides: bool = True,
) -> Comparison:
    """``metric[i]`` of group ``a`` against group ``b``; ``label`` = (what is fixed, "A vs B"),
    shown in 10⁻³ units of output i (10⁻⁶ with ``micro``)."""

    def f(m: Mapping[str, Any]) -> float:
        return _metric(m, metric, i)

    return compare(
        f"{label[0]}, y{i + 1} ({_OUTPUT_NAMES[i]}): {label[1]}",
        f"{metric}[{i + 1}]",
        relation,
        _side(groups, a, f),
        _side(groups, b, f),
        unit=f"{'10⁻⁶' if micro else '10⁻³'} {_OUTPUT_UNITS[i]}",
        scale=1e6 if micro else 1e3,
        decides=decides,
    )


def claim_smoother_control(groups: GroupedMetrics) -> Claim:
    """(a) UBF gives smoother control than WIN: mean du_rms over the 4 inputs, UBF < WIN, for
    each cost, Experiment I."""

    def f(m: Mapping[str, Any]) -> float:
        return _metric(m, "du_rms")

    comparisons = [
        compare(
            f"{COST_NAMES[c]}: UBF vs WIN",
            "mean du_rms (4 inputs)",
            "<",
            _side(groups, GroupKey("I", "ubf", c), f),
            _side(groups, GroupKey("I", "win", c), f),
            unit="10⁻³ N·m",
            scale=1e3,
        )
        for c in ("incf", "stcf")
    ]
    return decide(
        "a",
        "UBF gives smoother control than WIN (paper Fig. 3)",
        "for each cost (InCF, StCF) on Exp. I: mean over seeds of du_rms (RMS of u_k − u_{k−1}, "
        "averaged over the 4 inputs) is smaller for UBF than for WIN",
        comparisons,
    )


def claim_comparable_rmse(groups: GroupedMetrics) -> Claim:
    """(b) UBF and WIN give comparable RMSE: rmse_y[i] UBF/WIN within :data:`TOLERANCE`, for
    each cost and output, Experiment I."""
    comparisons = [
        _per_output(
            groups,
            (COST_NAMES[c], "UBF vs WIN"),
            "rmse_y",
            i,
            "≈",
            GroupKey("I", "ubf", c),
            GroupKey("I", "win", c),
        )
        for c in ("incf", "stcf")
        for i in range(3)
    ]
    lo, hi = TOLERANCE
    return decide(
        "b",
        "UBF and WIN give comparable RMSE (paper Table I)",
        f"for each cost and each output i = 1, 2, 3 on Exp. I: the ratio of the mean RMSE_i "
        f"(eq. 31) UBF / WIN lies within [{lo:g}, {hi:g}]",
        comparisons,
    )


def claim_incf_larger_rmse(groups: GroupedMetrics) -> Claim:
    """(c) InCF gives larger RMSE than StCF on outputs 1–2: for each estimator (UBF, WIN),
    rmse_y[i] InCF > StCF, i = 1, 2, Experiment I."""
    comparisons = [
        _per_output(
            groups,
            (est.upper(), "InCF vs StCF"),
            "rmse_y",
            i,
            ">",
            GroupKey("I", est, "incf"),
            GroupKey("I", est, "stcf"),
        )
        for est in ("ubf", "win")
        for i in range(2)
    ]
    return decide(
        "c",
        "InCF gives larger RMSE than StCF on outputs 1–2 (paper Table I)",
        "for each estimator (UBF, WIN) and outputs i = 1, 2 on Exp. I: the mean RMSE_i (eq. 31) "
        "with InCF is larger than with StCF",
        comparisons,
    )


def claim_better_stabilisation(groups: GroupedMetrics) -> Claim:
    """(d) In Experiment II UBF stabilises the output better than WIN: hold_std[i] UBF < WIN for
    each cost and outputs 1–2 (deciding); hold_p2p[i] alike (supporting)."""
    comparisons = [
        _per_output(
            groups,
            (COST_NAMES[c], "UBF vs WIN"),
            metric,
            i,
            "<",
            GroupKey("II", "ubf", c),
            GroupKey("II", "win", c),
            micro=True,
            decides=deciding,
        )
        for metric, deciding in (("hold_std", True), ("hold_p2p", False))
        for c in ("incf", "stcf")
        for i in range(2)
    ]
    return decide(
        "d",
        "In Exp. II, UBF stabilises the output better than WIN (paper Fig. 4)",
        "for each cost and outputs i = 1, 2 on Exp. II: the mean hold_std_i (standard deviation "
        "of the true output over the hold, after 1 s of settling) is smaller for UBF than for "
        "WIN; hold_p2p (peak-to-peak) is shown as supporting evidence and does not decide",
        comparisons,
    )


CLAIMS: tuple[Callable[[GroupedMetrics], Claim], ...] = (
    claim_smoother_control,
    claim_comparable_rmse,
    claim_incf_larger_rmse,
    claim_better_stabilisation,
)


def check_claims(groups: GroupedMetrics) -> list[Claim]:
    """The four claims (a)–(d) of docs/model.md on grouped metrics."""
    return [rule(groups) for rule in CLAIMS]


# --------------------------------------------------------------------------- Table I
def table1_rows(groups: GroupedMetrics) -> list[dict[str, Any]]:
    """Table I in long form: one row per (estimator variant, cost, output) on Experiment I.

    The paper's four combinations come first in :data:`~ubfmpc.paper.TABLE1_ORDER` (a row with
    ``n = 0`` and NaN statistics when the archive lacks one), then every other variant present.
    Each row: ``estimator``, ``cost``, ``label``, ``output`` (1-based), ``mean``, ``std``
    (sample, ddof = 1), ``n`` (runs) and ``paper`` (NaN where the paper gives none), in SI
    units (m, rad) — the columns of :data:`~ubfmpc.archive.TABLE1_DTYPE` plus ``label``.
    """
    present = {(k.estimator, k.cost) for k in groups if k.experiment == "I"}
    extra = sorted(present - set(TABLE1_ORDER), key=_sort_key)
    rows: list[dict[str, Any]] = []
    for est, cost in (*TABLE1_ORDER, *extra):
        runs = groups.get(GroupKey("I", est, cost), ())
        paper = TABLE1.get((est, cost))
        for i in range(3):
            st = Stat.of([_metric(m, "rmse_y", i) for _, m in runs])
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
    then a row ``n`` of the number of runs per column. Ready for rich or Markdown."""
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
    "mean ± sample std over the seeds (n runs), the paper's Table I value in brackets."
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
        r"seeds ($n$ runs); the paper's values in brackets.}",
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


# --------------------------------------------------------------------------- figures
class _MissingRunsError(Exception):
    """A figure cannot be drawn from this archive; the message says which runs are missing."""


def _save_figure(fig: Figure, out_dir: Path, stem: str) -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``, each via a temporary file + rename."""
    paths = []
    for ext in ("png", "pdf"):
        path = out_dir / f"{stem}.{ext}"
        tmp = out_dir / f".{stem}.{ext}.{uuid.uuid4().hex[:8]}.tmp"
        try:
            with open(tmp, "xb") as fh:
                fig.savefig(fh, format=ext, dpi=_DPI)
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        paths.append(path)
    return paths


def fig3_window(
    results: Sequence[RunResult], inputs: Sequence[int] = FIG3_INPUTS, width: float = FIG3_WINDOW
) -> tuple[float, float]:
    """The zoom window of Fig. 3: the ``width``-second span, centred while the reference moves,
    with the largest summed input activity Σ_runs Σ_j Σ_k |u_{k,j} − u_{k−1,j}| over ``inputs``.

    The paper zooms on a part of the motion where the inputs differ; the increments are what
    separates a smooth from a rough input. Falls back to the whole run if it is shorter.
    """
    T = min(r.n_steps for r in results)
    t = results[0].t[:T]
    Ts = float(t[1] - t[0]) if T > 1 else 1.0
    n = max(1, round(width / Ts))
    if n >= T - 1:
        return float(t[0]), float(t[-1])
    activity = np.zeros(T - 1)
    for r in results:
        du = np.abs(np.diff(r.u[:T][:, list(inputs)], axis=0)).sum(axis=1)
        activity += np.nan_to_num(du)
    sums = np.convolve(activity, np.ones(n), mode="valid")  # start s: diffs s … s+n−1
    moving = np.any(np.diff(results[0].w[:T], axis=0) != 0.0, axis=1)
    centre_moving = moving[np.arange(sums.size) + n // 2]
    if centre_moving.any():
        sums = np.where(centre_moving, sums, -np.inf)
    s = int(np.argmax(sums))
    return float(t[s]), float(t[s + n])


def _fig2(stored: StoredRun, res: RunResult) -> Figure:
    from .config import ConfigError, build_plant, validate_config
    from .plots import plot_path

    try:
        robot, _ = build_plant(validate_config(dict(stored.config), f"run {stored.run_id}"))
    except ConfigError as exc:  # e.g. written by another version of ubfmpc
        raise _MissingRunsError(
            f"the config of run {stored.run_id} does not validate: {exc}"
        ) from None
    fig = plot_path(res, robot)
    fig.suptitle(
        "Fig. 2 — robot wireframe (home pose) and the testing trajectory (reference, magenta); "
        f"true TCP path of {combo_label(res.estimator, res.cost)}, Exp. I, seed {res.seed}",
        fontsize="medium",
    )
    return fig


def _fig3(by_label: Mapping[str, RunResult], seed: int) -> Figure:
    from .plots import plot_comparison_inputs

    window = fig3_window(list(by_label.values()))
    fig = plot_comparison_inputs(by_label, inputs=FIG3_INPUTS, window=window)
    fig.suptitle(
        f"Fig. 3 — Exp. I, seed {seed}: inputs $u_2$ (left) and $u_4$ (right), zoom "
        f"{window[0]:.2f}–{window[1]:.2f} s\n(the {FIG3_WINDOW:g} s of motion with the largest "
        "Σ(|Δu₂| + |Δu₄|) over the runs shown)",
        fontsize="medium",
    )
    return fig


def _fig4(by_label: Mapping[str, RunResult], seed: int) -> Figure:
    from .plots import hold_window, plot_comparison_outputs

    first = next(iter(by_label.values()))
    window = hold_window(first)
    fig = plot_comparison_outputs(by_label, outputs=FIG4_OUTPUTS, window=window)
    fig.suptitle(
        f"Fig. 4 — Exp. II, seed {seed}: true outputs $y_1$ (left) and $y_2$ (right) over the "
        f"hold, {window[0]:.2f}–{window[1]:.2f} s, reference magenta",
        fontsize="medium",
    )
    return fig


def _band_figure(by_label: Mapping[str, RunResult], cost: str, seed: int) -> Figure:
    """Box width x_hi − x_lo per state of each estimator (log scale); the paper's UBF and WIN
    are drawn last (on top), other variants dashed. Each axes' title gives the RMSE of x̂ − x."""
    from .plots import paper_colour

    fig = Figure(figsize=(11.0, 8.0), dpi=_DPI, layout="constrained")
    grid = fig.add_gridspec(3, 2)
    axes: list[Axes] = []
    for i in range(6):
        axes.append(fig.add_subplot(grid[i % 3, i // 3], sharex=axes[0] if axes else None))
    extra = iter(f"C{j}" for j in (4, 5, 6, 7, 8, 9))
    first = next(iter(by_label.values()))
    r_noise = _noise_bound(first)
    paper_first = sorted(by_label.items(), key=lambda kv: paper_colour(kv[0]) is not None)
    lows: list[np.ndarray] = []
    rms_text: list[list[str]] = [[] for _ in range(6)]
    for label, res in by_label.items():  # in the table's order
        rms = 1e3 * np.sqrt(np.nanmean((res.x_hat - res.x)[1:] ** 2, axis=0))
        for i in range(6):
            rms_text[i].append(f"{label.split(' & ')[0]} {rms[i]:.3g}")
    for label, res in paper_first:
        colour = paper_colour(label) or next(extra)
        name = label.split(" & ")[0]
        width = 1e3 * (res.x_hi - res.x_lo)
        ls = "-" if paper_colour(label) is not None else "--"
        for i, ax in enumerate(axes):
            ax.plot(res.t, width[:, i], color=colour, lw=1.0, ls=ls, label=name, gid=label)
        finite = width[1:][np.isfinite(width[1:]).all(axis=1)]
        if finite.size:
            lows.append(np.percentile(finite, 0.5, axis=0))
    for i, ax in enumerate(axes):
        if i < 3 and r_noise is not None:
            ax.axhline(
                2e3 * r_noise[i], color="0.4", ls=":", lw=1.0, label="2r (measurement strip)"
            )
        ax.set_yscale("log")
        if lows:  # the prior box at k = 0 may be far narrower; do not let it set the scale
            low = float(np.min([lo[i] for lo in lows]))
            if low > 0:
                ax.set_ylim(bottom=0.5 * low)
        ax.set_ylabel(f"width {_STATE_NAMES[i]} [{_STATE_UNITS[i]}]")
        ax.set_title(
            f"RMSE of x̂ − x [{_STATE_UNITS[i]}]: " + ", ".join(rms_text[i]), fontsize="x-small"
        )
        ax.grid(True, which="both", alpha=0.3)
        if i % 3 == 2:
            ax.set_xlabel("time t [s]")
    fig.legend(handles=axes[0].get_lines(), loc="outside lower center", ncols=6, fontsize="small")
    fig.suptitle(
        f"Estimation bands — Exp. I, {COST_NAMES.get(cost, cost)}, seed {seed}: box width "
        "x_hi − x_lo per state (UBF box, WIN window-end box, KF ±3σ), log scale",
        fontsize="medium",
    )
    return fig


def _noise_bound(res: RunResult) -> np.ndarray | None:
    import yaml

    try:
        cfg = yaml.safe_load(res.config_yaml)
        return np.asarray(cfg["sensor"]["noise_bound"], dtype=float)
    except Exception:
        return None


# --------------------------------------------------------------------------- the report
@dataclass(frozen=True)
class Report:
    """What :func:`make_report` made.

    archive, out_dir : the paths read and written.
    runs : the complete runs used (each a :class:`~ubfmpc.archive.StoredRun` without its
        trajectories), by group then seed.
    failed : runs excluded — failed, unreadable, or without a classifiable config.
    table1_rows : Table I in long form (:func:`table1_rows`; SI units, ``label`` to display),
        from the runs of the paper's robot only.
    plant_rows : the figures of merit of the other plants' runs per group
        (:func:`plant_group_rows`).
    claims : the four :class:`Claim` (a)–(d) with verdicts and numbers.
    figures : figure name → written paths (PNG, PDF); skipped figures are absent.
    notes : figures skipped and why, warnings about the groups.
    files : every file written into ``out_dir``.
    provenance : archive path, ubfmpc version of the report and of the runs, git commits.
    """

    archive: Path
    out_dir: Path
    runs: list[StoredRun]
    failed: list[StoredRun]
    table1_rows: list[dict[str, Any]]
    claims: list[Claim]
    figures: dict[str, list[Path]]
    notes: list[str]
    files: list[Path]
    provenance: dict[str, Any] = field(default_factory=dict)
    plant_rows: list[dict[str, Any]] = field(default_factory=list)

    def table1_grid(self) -> tuple[list[str], list[list[str]]]:
        """Header and rows of Table I as strings, laid out as the paper's (see
        :func:`table1_grid`)."""
        return table1_grid(self.table1_rows)


def _check_out_dir(out_dir: Path) -> None:
    """Create ``out_dir`` if needed and prove it writable, or raise :class:`ReportError`."""
    if out_dir.exists() and not out_dir.is_dir():
        raise ReportError(f"{out_dir}: exists and is not a directory; pass another output dir")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        probe = out_dir / f".ubfmpc-report-probe-{uuid.uuid4().hex[:8]}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ReportError(
            f"{out_dir}: cannot write the report there ({exc.strerror or exc}); pass a writable "
            "output directory"
        ) from None


def _load_all(archive: Archive) -> tuple[list[StoredRun], list[StoredRun]]:
    """The complete runs to report (their trajectories read once to check them, then dropped)
    and the runs excluded: failed, unreadable, or stored without a config."""
    used, excluded = [], []
    for info in archive.list_runs():
        try:
            archive.load_run(info.run_id)
        except ArchiveError as exc:
            excluded.append(dataclasses.replace(info, status="unreadable", error=str(exc)))
            continue
        if info.status != "complete":
            excluded.append(info)
        elif _exp(info) == "?":
            excluded.append(dataclasses.replace(info, error="no stored config: experiment unknown"))
        else:
            used.append(info)
    key = lambda e: (_exp(e), *_sort_key(_combo(e)), e.seed, e.run_id)  # noqa: E731
    return sorted(used, key=key), sorted(excluded, key=lambda e: e.run_id)


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, str]:
    out: dict[str, str] = {}
    for k, v in d.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = json.dumps(v, sort_keys=True)
    return out


def _group_warnings(entries: Sequence[StoredRun]) -> list[str]:
    """Groups whose runs differ in more than the seed (or repeat a seed) are pooled; say so."""
    notes = []
    by: dict[GroupKey, list[StoredRun]] = {}
    for e in entries:
        by.setdefault(group_key(e), []).append(e)
    for key, runs in by.items():
        flats = [_flatten(e.config) for e in runs]
        keys = set().union(*flats)
        differ = sorted(
            k for k in keys if k not in ("seed", "name") and len({f.get(k) for f in flats}) > 1
        )
        label = f"{combo_label(key.estimator, key.cost)}, Exp. {key.experiment}"
        if differ:
            notes.append(
                f"group {label} pools runs whose configs differ in {', '.join(differ[:6])}"
                + (" …" if len(differ) > 6 else "")
            )
        seeds = [e.seed for e in runs]
        if len(set(seeds)) < len(seeds):
            notes.append(f"group {label} has several runs with the same seed; pairs use their mean")
    return notes


def _pick(
    entries: Sequence[StoredRun], experiment: str, combos: Sequence[tuple[str, str]]
) -> tuple[int, dict[tuple[str, str], StoredRun]]:
    """The runs of ``combos`` on ``experiment`` at the smallest seed present (preferring the
    smallest seed all of them share)."""
    cands = [e for e in entries if _exp(e) == experiment and _combo(e) in combos]
    if not cands:
        return -1, {}
    by_combo: dict[tuple[str, str], set[int]] = {}
    for e in cands:
        by_combo.setdefault(_combo(e), set()).add(e.seed)
    shared = set.intersection(*by_combo.values())
    seed = min(shared) if shared else min(e.seed for e in cands)
    chosen: dict[tuple[str, str], StoredRun] = {}
    for e in cands:
        if e.seed == seed and _combo(e) not in chosen:
            chosen[_combo(e)] = e
    return seed, {c: chosen[c] for c in combos if c in chosen}


def _missing(combos: Sequence[tuple[str, str]], have: Mapping[tuple[str, str], Any]) -> str:
    return ", ".join(combo_label(*c) for c in combos if c not in have)


def _make_figures(
    archive: Archive, entries: Sequence[StoredRun], out_dir: Path
) -> tuple[dict[str, list[Path]], list[str]]:
    figures: dict[str, list[Path]] = {}
    notes: list[str] = []
    # Fig. 3/4 overlay order: the paper's caption order, so UBF (red) lands on top
    paper = [("win", "stcf"), ("win", "incf"), ("ubf", "stcf"), ("ubf", "incf")]

    def load(e: StoredRun) -> RunResult:
        return load_result(archive, e.run_id)

    def fig2() -> Figure:
        exp1 = [e for e in entries if _exp(e) == "I"]
        if not exp1:
            raise _MissingRunsError("no complete Exp. I run")
        first = sorted(exp1, key=lambda e: (*_sort_key(_combo(e)), e.seed))[0]
        return _fig2(first, load(first))

    def paper_comparison(experiment: str, fig: str, draw: Callable[..., Figure]) -> Figure:
        """Fig. 3 (Exp. I) or Fig. 4 (Exp. II): the paper's four combinations, one seed."""
        seed, have = _pick(entries, experiment, paper)
        where = f"no complete Exp. {experiment} run"
        if not have:
            raise _MissingRunsError(f"{where} of the paper's four combinations")
        if len(have) < len(paper):
            notes.append(f"{fig} lacks {_missing(paper, have)} ({where})")
        return draw({combo_label(*c): load(e) for c, e in have.items()}, seed)

    def fig3() -> Figure:
        return paper_comparison("I", "Fig. 3", _fig3)

    def fig4() -> Figure:
        return paper_comparison("II", "Fig. 4", _fig4)

    def bands() -> Figure:
        exp1 = [e for e in entries if _exp(e) == "I"]
        if not exp1:
            raise _MissingRunsError("no complete Exp. I run")
        costs = {e.cost for e in exp1}
        cost = "incf" if "incf" in costs else sorted(costs)[0]
        variants = sorted(
            {_combo(e)[0] for e in exp1 if e.cost == cost}, key=lambda v: _sort_key((v, cost))
        )
        seed, have = _pick(entries, "I", [(v, cost) for v in variants])
        return _band_figure({combo_label(*c): load(e) for c, e in have.items()}, cost, seed)

    makers: dict[str, Callable[[], Figure]] = {
        "fig2-wireframe": fig2,
        "fig3-inputs": fig3,
        "fig4-outputs": fig4,
        "estimation-bands": bands,
    }
    for stem, make in makers.items():
        try:
            fig = make()
        except _MissingRunsError as why:
            notes.append(f"{stem} skipped: {why}")
            continue
        figures[stem] = _save_figure(fig, out_dir, stem)
    return figures, notes


def _provenance(archive_path: Path, entries: Sequence[StoredRun]) -> dict[str, Any]:
    commits = sorted(
        {e.provenance.git_commit + ("+dirty" if e.provenance.git_dirty else "") for e in entries}
    )
    versions = sorted({e.ubfmpc_version for e in entries})
    return {
        "archive": str(archive_path),
        "report_ubfmpc_version": __version__,
        "runs_ubfmpc_versions": versions,
        "runs_git_commits": commits,
    }


def make_report(
    archive: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    formats: Sequence[str] = FORMATS,
    *,
    table_in_archive: bool = True,
) -> Report:
    """Table I, Fig. 2–4, estimation bands and the claims (a)–(d) of an archive, into ``out_dir``.

    Parameters
    ----------
    archive : a ubfmpc HDF5 archive (one run or a sweep). Read only, except ``/tables/table1``,
        which is (re)written unless ``table_in_archive=False``.
    out_dir : created if missing; receives ``report.md``, ``table1.<fmt>`` for each of
        ``formats`` (``md``, ``csv``, ``tex``) and the figures as PNG and PDF.

    Raises
    ------
    ArchiveError : the archive is missing, not a ubfmpc archive or damaged (from :mod:`archive`).
    ReportError : no complete run; ``out_dir`` or the archive not writable; unknown format.
        Raised before anything is written.
    """
    archive_path, out = Path(archive), Path(out_dir)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ReportError(f"formats: unknown {unknown}; expected some of {list(FORMATS)}")
    with Archive(archive_path, "r") as arc:
        entries, excluded = _load_all(arc)
        if not entries:
            what = f"{len(excluded)} run(s), none complete" if excluded else "no runs"
            raise ReportError(
                f"{archive_path}: nothing to report — the archive holds {what}; run "
                "`ubfmpc run` or `ubfmpc sweep` first"
            )
        if table_in_archive and not os.access(archive_path, os.W_OK):
            raise ReportError(
                f"{archive_path}: not writable, so /tables/table1 cannot be stored; make it "
                "writable or report without the archive table (table_in_archive=False)"
            )
        _check_out_dir(out)
        paper_runs = [e for e in entries if is_paper_run(e)]
        groups = group_metrics(paper_runs)
        rows = table1_rows(groups) if paper_runs else []
        claims = check_claims(groups) if paper_runs else []
        notes = _group_warnings(paper_runs)
        figures, fig_notes = _make_figures(arc, paper_runs, out) if paper_runs else ({}, [])
    notes += fig_notes
    plant_rows = plant_group_rows([e for e in entries if not is_paper_run(e)])
    if not paper_runs:
        table_in_archive = False  # Table I is the paper's robot's
        notes.append(
            "no run of the paper's robot (plant.model: pkm4rrr): Table I, the claims and "
            "Figs. 2–4 are left out; the figures of merit per group are in groups.md"
        )
    files = [p for paths in figures.values() for p in paths]
    writers = {"md": _table1_markdown, "csv": _table1_csv, "tex": _table1_tex}
    for fmt in formats if rows else ():
        files.append(_write_text(out / f"table1.{fmt}", writers[fmt](rows)))
    if plant_rows:
        files.append(_write_text(out / "groups.md", _groups_markdown(plant_rows)))
        files.append(_write_text(out / "groups.csv", _groups_csv(plant_rows)))
    report = Report(
        archive=archive_path,
        out_dir=out,
        runs=entries,
        failed=excluded,
        table1_rows=rows,
        plant_rows=plant_rows,
        claims=claims,
        figures=figures,
        notes=notes,
        files=files,
        provenance={**_provenance(archive_path, entries), "table_in_archive": table_in_archive},
    )
    files.append(_write_text(out / "report.md", render_markdown(report)))
    if table_in_archive:
        with Archive(archive_path, "a") as arc:
            arc.write_table(
                "table1",
                [
                    {k: r[k] for k in ("estimator", "cost", "output", "mean", "std", "n", "paper")}
                    for r in rows
                ],
                attrs={
                    "description": TABLE1_CAPTION.replace("× 10⁻³ ", "") + " Values in SI units.",
                    "std_ddof": 1,
                    "report_ubfmpc_version": __version__,
                },
            )
    return report


def _write_text(path: Path, text: str) -> Path:
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    return path


# --------------------------------------------------------------------------- report.md
def _num(st: Stat, scale: float) -> str:
    if st.n == 0:
        return "—"
    if st.n == 1:
        return f"{scale * st.mean:.4g}"
    return f"{scale * st.mean:.4g} ± {scale * st.std:.2g}"


def _comparison_row(c: Comparison) -> str:
    if c.holds is None:
        return f"| {c.what} | {c.metric} | — | — | — | — | — | not checked ({c.missing} missing) |"
    ratio = f"{c.pair_ratio.mean:.3g}" + (
        f" ± {c.pair_ratio.std:.2g}" if c.pair_ratio.n > 1 else ""
    )
    agree = f"{round(c.agree * c.n_pairs)}/{c.n_pairs}" + ("" if c.paired else " (unpaired)")
    mark = "yes" if c.holds else "**no**"
    if not c.decides:
        mark += " (supporting)"
    unit = f" [{c.unit}]" if c.unit else ""
    return (
        f"| {c.what} | {c.metric}{unit} | {_num(c.a, c.scale)} | {_num(c.b, c.scale)} | "
        f"{c.ratio_of_means:.3g} | {ratio} | {agree} | {mark} |"
    )


def _relation_text(c: Comparison) -> str:
    if c.relation == "≈":
        return f"A/B within [{TOLERANCE[0]:g}, {TOLERANCE[1]:g}]"
    return f"A {c.relation} B"


def _table1_links(report: Report) -> str:
    files = [f"[{f.name}]({f.name})" for f in report.files if f.stem == "table1"]
    where = "Also as " + ", ".join(files) + "; " if files else ""
    stored = report.provenance.get("table_in_archive", True)
    return where + ("stored in the archive as `/tables/table1` (SI units)." if stored else "")


def render_markdown(report: Report) -> str:
    """``report.md``: provenance, Table I, the claims, the figures, the runs."""
    p = report.provenance
    lines = [
        f"# ubfmpc report: {report.archive.name}",
        "",
        f"Archive `{p['archive']}`; report by ubfmpc {p['report_ubfmpc_version']}; runs written by "
        f"ubfmpc {', '.join(p['runs_ubfmpc_versions'])} at git commit(s) "
        f"{', '.join(f'`{c}`' for c in p['runs_git_commits'])}. {len(report.runs)} complete "
        f"run(s) used, {len(report.failed)} excluded. Reproduces Kuklišová Pavelková & Belda, "
        "CoDIT 2020; every number below comes from the runs' stored metrics (nothing was "
        "re-simulated). Our robot's parameters are our own, so numbers agree with the paper in "
        "magnitude, not digit by digit (docs/model.md).",
        "",
        "## Table I",
        "",
        TABLE1_CAPTION,
        "",
        _table1_markdown(report.table1_rows)
        if report.table1_rows
        else "No run of the paper's robot (`plant.model: pkm4rrr`): no Table I.",
        _table1_links(report) if report.table1_rows else "",
        "",
        "## Claims (docs/model.md)",
        "",
        "Each comparison sets side A (the claim's subject, first named) against side B. A rule "
        "`A < B` holds iff the mean over seeds of A is below that of B; `A/B within [lo, hi]` "
        "iff the ratio of the means lies in it. *seeds agreeing*: pairs of runs with the same "
        "seed for which the per-seed comparison goes the same way (every A×B pair if no seed "
        "is shared); *per-seed A/B*: mean ± std of the per-pair ratios. Statistics: mean ± "
        "sample std over runs. A claim holds iff every deciding comparison holds; it cannot be "
        "checked if none can be made.",
        "",
        "| claim | verdict |",
        "|---|---|",
    ]
    lines += [f"| ({c.key}) {c.statement} | **{c.verdict}** |" for c in report.claims]
    lines.append("")
    for c in report.claims:
        lines += [
            f"### ({c.key}) {c.statement}: **{c.verdict}**",
            "",
            f"Rule: {c.rule}.",
            "",
            "| comparison (A vs B) | figure of merit | A | B | mean A / mean B | per-seed A/B "
            "| seeds agreeing | holds |",
            "|---|---|---:|---:|---:|---:|---:|---|",
        ]
        lines += [_comparison_row(x) for x in c.comparisons]
        rels = sorted({_relation_text(x) for x in c.comparisons})
        lines += ["", f"Relation tested: {'; '.join(rels)}."]
        lines += [f"- {n}" for n in c.notes]
        lines.append("")
    if report.plant_rows:
        lines += [
            "## Other plants: figures of merit per group",
            "",
            "Mean, sample std and number of seeds per plant, experiment name, estimator and "
            "cost, in SI units ([groups.csv](groups.csv)).",
            "",
            _groups_markdown(report.plant_rows),
        ]
    lines += ["## Figures", ""]
    captions = {
        "fig2-wireframe": "Fig. 2 — robot wireframe and the testing trajectory",
        "fig3-inputs": "Fig. 3 — Exp. I, zoomed u₂ and u₄ of the four combinations",
        "fig4-outputs": "Fig. 4 — Exp. II, zoomed y₁ and y₂ over the hold, reference magenta",
        "estimation-bands": "Estimation bands — box width per state, each estimator, Exp. I",
    }
    for stem, caption in captions.items():
        if stem in report.figures:
            png, pdf = report.figures[stem]
            lines += [f"**{caption}** ([PDF]({pdf.name}))", "", f"![{caption}]({png.name})", ""]
        else:
            lines += [f"**{caption}**: skipped (see notes).", ""]
    if report.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in report.notes] + [""]
    lines += [
        "## Runs used",
        "",
        "| run_id | config | experiment | combination | seed | steps | git commit |",
        "|---|---|---|---|---:|---:|---|",
    ]
    lines += [
        f"| `{e.run_id}` | {e.name} | {_exp(e)} | {run_label(e)} | {e.seed} | {e.steps} | "
        f"`{e.provenance.git_commit[:12]}`{'+dirty' if e.provenance.git_dirty else ''} |"
        for e in report.runs
    ]
    lines += ["", "## Failed runs (excluded from the statistics)", ""]
    if report.failed:
        lines += [
            "| run_id | config | experiment | combination | seed | status | error |",
            "|---|---|---|---|---:|---|---|",
        ]
        lines += [
            f"| `{e.run_id}` | {e.name} | {_exp(e)} | {run_label(e)} | {e.seed} | {e.status} | "
            f"{e.error.replace('|', '/').splitlines()[0] if e.error else ''} |"
            for e in report.failed
        ]
    else:
        lines.append("None.")
    return "\n".join(lines) + "\n"
