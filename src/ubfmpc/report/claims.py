"""The paper's claims (a)–(f) with their decision rules.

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
(b) comparable RMSE: for each cost and each output i, ``rmse_y[i]`` UBF ≈ WIN and
    ``rmse_y_true[i]`` UBF ≈ WIN (Exp. I; eq. 31 is on the measured y, the second on C x).
(c) InCF larger RMSE: for each estimator (UBF, WIN) and outputs 1–2, ``rmse_y[i]`` InCF > StCF
    (Exp. I).
(d) better stabilisation: for each cost and outputs 1–2, ``hold_std[i]`` UBF < WIN (Exp. II);
    ``hold_p2p[i]`` is reported beside it as supporting evidence, not deciding.
(e) the output-increment penalty does not influence the control significantly: for each
    estimator, InCF ≈ StCF on the mean ``du_rms`` and on ``rmse_y[i]`` of each output (Exp. I).
(f) WIN is useful when the bounds are unknown: on the misspecified-bound study (r and ρ at
    multiples of the truth and of the paper's ρ), WIN's noise-bound estimate r̂ ≈ the true bound
    in every cell, and its mean RMSE and enclosure of the measured states at every wrong (r, ρ)
    ≈ its own at the true ones (:func:`claim_unknown_bounds`).

A claim whose comparisons could be made only in part reads "holds (partial: …)", never a bare
"holds".
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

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
        missing = len(deciding) - len(made)
        verdict = (
            "holds"
            if not missing
            else (f"holds (partial: {len(made)} of {len(deciding)} comparisons could be made)")
        )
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
    """(b) UBF and WIN give comparable RMSE: for each cost and output, the ratio UBF/WIN within
    :data:`TOLERANCE`, on the measured output (``rmse_y``, eq. 31 as the paper's Table I) and on
    the noise-free output C x (``rmse_y_true``), Experiment I. Both decide: the measured RMSE
    carries the noise floor r/√3 in every cell, which pulls every ratio towards 1."""
    comparisons = [
        _per_output(
            groups,
            (f"{COST_NAMES[c]}, {what}", "UBF vs WIN"),
            metric,
            i,
            "≈",
            GroupKey("I", "ubf", c),
            GroupKey("I", "win", c),
        )
        for metric, what in (("rmse_y", "measured"), ("rmse_y_true", "noise-free"))
        for c in ("incf", "stcf")
        for i in range(3)
    ]
    lo, hi = TOLERANCE
    return decide(
        "b",
        "UBF and WIN give comparable RMSE (paper Table I)",
        f"for each cost and each output i = 1, 2, 3 on Exp. I: the ratio of the mean RMSE_i "
        f"UBF / WIN lies within [{lo:g}, {hi:g}], both on the measured output y (eq. 31, what "
        f"the paper's Table I reports) and on the noise-free output C x (the measured one "
        f"carries the noise floor r/√3 in every cell, which pulls every ratio towards 1)",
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


def _mean_of(
    metric: str, which: Sequence[int] | None = None
) -> Callable[[Mapping[str, Any]], float]:
    """The mean of a vector metric's components (``which``: a subset) — one number a run."""

    def f(m: Mapping[str, Any]) -> float:
        v = np.ravel(np.asarray(m.get(metric, np.nan), dtype=float))
        return float(np.mean(v if which is None else v[list(which)]))

    return f


def claim_incf_no_influence(groups: GroupedMetrics) -> Claim:
    """(e) Adding the output-increment penalty does not influence the control process
    significantly: for each estimator, InCF/StCF within :data:`TOLERANCE` on du_rms (mean
    over the inputs) and on rmse_y[i] for each output, Experiment I."""
    comparisons = []
    for est in ("ubf", "win"):
        a, b = GroupKey("I", est, "incf"), GroupKey("I", est, "stcf")
        f = _mean_of("du_rms")
        comparisons.append(compare(
            f"{est.upper()}, control smoothness: InCF vs StCF", "mean du_rms", "≈",
            _side(groups, a, f), _side(groups, b, f), unit="10⁻³ N·m", scale=1e3,
        ))  # fmt: skip
        comparisons += [
            _per_output(groups, (est.upper(), "InCF vs StCF"), "rmse_y", i, "≈", a, b)
            for i in range(3)
        ]
    lo, hi = TOLERANCE
    claim = decide(
        "e",
        "Adding the penalty of the output increments does not influence the control process "
        "significantly (paper, Conclusion)",
        f"for each estimator (UBF, WIN) on Exp. I: the ratio InCF / StCF of the mean du_rms (mean "
        f"over the inputs) and of the mean RMSE_i (eq. 31) of each output lies within "
        f"[{lo:g}, {hi:g}] (the ≈ band of claim (b))",
        comparisons,
    )
    note = ("the paper's own Table I has InCF 46 % (UBF) and 44 % (WIN) above StCF on x and 32 % "
            "and 33 % on y, outside this band: the sentence and the table disagree")  # fmt: skip
    return dataclasses.replace(claim, notes=(*claim.notes, note))


CLAIMS: tuple[Callable[[GroupedMetrics], Claim], ...] = (
    claim_smoother_control,
    claim_comparable_rmse,
    claim_incf_larger_rmse,
    claim_better_stabilisation,
    claim_incf_no_influence,
)


def check_claims(groups: GroupedMetrics) -> list[Claim]:
    """The claims (a)–(e) of docs/model.md on grouped metrics (claim (f) needs the
    misspecified-bound study: :func:`claim_unknown_bounds`)."""
    return [rule(groups) for rule in CLAIMS]


RunsByBounds = Mapping[tuple[str, float, float], Sequence[tuple[int, Mapping[str, Any]]]]


def _bounds_label(r: float, rho: float) -> str:
    """``r = 0.5×, ρ = 10×``: the declared bounds of a cell of the misspecified-bound study."""
    return f"r = {r:g}×, ρ = {rho:g}×"


def claim_unknown_bounds(by_bounds: RunsByBounds, measured: Sequence[int]) -> Claim:
    """(f) WIN would be useful when the disturbance bounds are unknown — tested on the
    misspecified-bound study (configs/studies/misspecified.yaml): Exp. I, InCF, UBF and WIN, the
    estimators' r at multiples of the simulated noise bound and their ρ at multiples of the
    paper's ρ.

    ``by_bounds``: (estimator, r / true bound, ρ / paper's ρ) → (seed, metrics) of the runs;
    ``measured``: the states ``C`` reads. Deciding, the paper's own reason first (WIN estimates
    the bounds):

    - in every cell, WIN's noise-bound estimate r̂ (``r_hat_ratio``, mean over the outputs) ≈ the
      true bound, within :data:`TOLERANCE`;
    - in every cell but (1×, 1×), WIN's mean RMSE (over the outputs) and its enclosure of the
      measured states ≈ its own at (1×, 1×).

    Shown beside, not deciding: UBF against itself (is it as insensitive?), and where r is below
    the truth, WIN's enclosure against UBF's (it shows UBF's assumption broken, not a merit of
    WIN). The notes say what the rule cannot show.
    """
    rmse, enc = _mean_of("rmse_y"), _mean_of("enclosure_rate", measured)
    r_hat = _mean_of("r_hat_ratio")
    truth = (1.0, 1.0)
    cells = sorted({(r, rho) for _, r, rho in by_bounds})
    if cells == [truth]:  # the paper's runs alone: no bound was declared wrong
        cells = []

    def side(
        est: str, cell: tuple[float, float], f: Callable[[Mapping[str, Any]], float]
    ) -> tuple[str, dict[int, float]]:
        label = f"{est.upper()} at {_bounds_label(*cell)}"
        return label, _per_seed(by_bounds.get((est, *cell), ()), f)

    comparisons = []
    for cell in cells:
        est_side = side("win", cell, r_hat)
        comparisons.append(compare(
            f"WIN's r̂ / true bound at {_bounds_label(*cell)}", "r_hat_ratio", "≈", est_side,
            ("the true bound", dict.fromkeys(est_side[1], 1.0)),
        ))  # fmt: skip
        if cell == truth:
            continue
        for est, decides in (("win", True), ("ubf", False)):
            measures = (
                ("mean rmse_y", rmse, "10⁻³", 1e3),
                ("enclosure of the measured states", enc, "%", 100.0),
            )
            for name, f, unit, scale in measures:
                comparisons.append(compare(
                    f"{est.upper()}, {name}: {_bounds_label(*cell)} vs the paper's bounds", name,
                    "≈", side(est, cell, f), side(est, truth, f), unit=unit, scale=scale,
                    decides=decides,
                ))  # fmt: skip
        if cell[0] < 1:
            comparisons.append(compare(
                f"enclosure at {_bounds_label(*cell)}: WIN vs UBF",
                "enclosure of the measured states", ">", side("win", cell, enc),
                side("ubf", cell, enc), unit="%", scale=100.0, decides=False,
            ))  # fmt: skip
    lo, hi = TOLERANCE
    claim = decide(
        "f",
        "The WIN estimator would be useful when the disturbance bounds are unknown (paper, "
        "Conclusion)",
        f"on the misspecified-bound study (Exp. I, InCF, r at multiples of the true noise "
        f"bound, ρ at multiples of the paper's): in every cell WIN's noise-bound estimate r̂ is "
        f"within [{lo:g}, {hi:g}] of the true bound, and at every declared (r, ρ) other than "
        "the true r and the paper's ρ, WIN's mean RMSE and its enclosure of the measured states "
        f"are within [{lo:g}, {hi:g}] of its own at those",
        comparisons,
    )
    if not cells:
        return dataclasses.replace(claim, notes=(
            "needs the misspecified-bound study: `ubfmpc sweep configs/studies/misspecified.yaml "
            "--out <this archive>` (make paper runs it)",
        ))  # fmt: skip
    notes = list(claim.notes)
    ubf_robust = [
        c.holds
        for c in comparisons
        if not c.decides and c.metric == "mean rmse_y" and c.holds is not None
    ]
    if claim.verdict == "holds" and ubf_robust and all(ubf_robust):
        claim = dataclasses.replace(claim, verdict="holds (partial: for the estimate, not for "
                                    "tracking)")  # fmt: skip
        notes.append(
            "UBF's tracking RMSE is as insensitive to the declared bounds: they decide whether "
            "the estimator's box encloses the true state, not the tracking, so WIN's robustness "
            "is no gain for the control here"
        )
    notes.append(
        "what the rule cannot show: that WIN estimates ρ. It fits one scale θ of the declared "
        "shape (ρ̄, r̄), ρ̂ = θ ρ̄ and r̂ = θ r̄; θ is set by the measurement residuals, so r̂ "
        "follows the true noise bound while ρ̂ only follows the declared ρ̄. Nor is there a true "
        "ρ to recover: the plant has no process noise, its disturbance is the model's error "
        "(model_error_max)" + _model_error_note(by_bounds)
    )
    predating = [m for (est, *_), runs in by_bounds.items() if est == "win" for _, m in runs
                 if "r_hat_ratio" not in m]  # fmt: skip
    if predating:
        notes.append(
            f"{len(predating)} WIN run(s) predate the figure of merit r_hat_ratio, so their r̂ "
            "comparisons read as missing: sweep the study again into a new archive "
            "(`ubfmpc sweep configs/studies/misspecified.yaml --out <new archive>`)"
        )
    notes.append(
        "WIN encloses more than UBF where r is below the truth because UBF is told a false "
        "bound there, not because WIN is better where UBF's assumption holds; the comparison is "
        "shown, not deciding"
    )
    return dataclasses.replace(claim, notes=tuple(notes))


def _model_error_note(by_bounds: RunsByBounds) -> str:
    """``, per step up to […] per state``: the largest ``model_error_max`` of the runs."""
    errors = [np.asarray(m["model_error_max"], dtype=float) for runs in by_bounds.values()
              for _, m in runs if "model_error_max" in m]  # fmt: skip
    if not errors:
        return ""
    worst = np.max(np.vstack(errors), axis=0)
    return f", per step up to [{', '.join(f'{v:.2g}' for v in worst)}] per state"
