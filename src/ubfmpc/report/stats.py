"""Statistics over seeds and the comparisons the claims decide by (module docstring of
:mod:`ubfmpc.report.claims`).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

#: The interval of the ratio UBF/WIN within which claim (b) calls two RMSEs comparable.
TOLERANCE: tuple[float, float] = (0.8, 1.25)


#: "holds", "holds (partial: …)" (every comparison made holds, some could not be made),
#: "does not hold" or "cannot be checked".
Verdict = str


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
