"""The paper's claims (a)–(d) with their decision rules.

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

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..paper import COST_NAMES, combo_label
from .groups import GroupedMetrics, GroupKey
from .stats import TOLERANCE, Comparison, Relation, Verdict, _metric, _per_seed, compare

_OUTPUT_NAMES = ("x_TCP", "y_TCP", "ψ")


_OUTPUT_UNITS = ("m", "m", "rad")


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
