"""Which runs belong together: the group of a run (experiment, estimator variant, cost), its label,
and grouped metrics.
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Literal, NamedTuple

from ..archive import StoredRun
from ..paper import combo_label, is_paper_plant

Experiment = Literal["I", "II"]


#: The order of the estimator variants and of the costs in tables and figures.
ESTIMATOR_ORDER = {"ubf": 0, "ubf-joint": 1, "win": 2, "kf": 3, "zono": 4}


COST_ORDER = {"incf": 0, "stcf": 1}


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
    return (ESTIMATOR_ORDER.get(est, 9), est, COST_ORDER.get(cost, 9), cost)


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


#: Keys in which a run may differ from the paper's settings and still be one of the paper's runs:
#: the replicate and its label, the estimator and the cost (Table I's columns), and the
#: numerical method of a solver that computes the same minimiser (the MPC's QR or Riccati,
#: WIN's LP solver).
PAPER_FREE_KEYS = (
    "seed",
    "name",
    "estimator.kind",
    "estimator.ubf.update",
    "controller.cost",
    "controller.solver",
    "estimator.win.solver",
)


@functools.cache
def paper_settings() -> tuple[dict[str, Any], ...]:
    """The resolved configs of the paper's two experiments: the schema's defaults (what
    configs/exp1.yaml spells out) and, for Experiment II, ``reference.stop_at = 1``
    (configs/exp2.yaml)."""
    from ..config import Config, resolved_dict

    exp1 = resolved_dict(Config())
    exp2 = {**exp1, "reference": {**exp1["reference"], "stop_at": 1}}
    return exp1, exp2


def _free(config: Mapping[str, Any], also: Sequence[str] = ()) -> dict[str, Any]:
    from ..config import flatten

    free = (*PAPER_FREE_KEYS, *also)
    return {k: v for k, v in flatten(config).items() if k not in free}


def is_paper_setting(run: StoredRun, settings: Sequence[Mapping[str, Any]] | None = None) -> bool:
    """A run at the paper's settings: its resolved config equals one of ``settings`` (default
    :func:`paper_settings`: configs/exp1.yaml or configs/exp2.yaml) apart from
    :data:`PAPER_FREE_KEYS` — so it is the paper's robot too."""
    flat = _free(run.config)
    return any(flat == _free(ref) for ref in (settings or paper_settings()))


#: (estimator, r / the simulated noise bound, ρ / the paper's ρ) of a misspecified-bound run.
BoundKey = tuple[str, float, float]


def _common_ratio(values: Sequence[Any], reference: Sequence[Any]) -> float | None:
    """The one ratio values/reference share (rounded to 9 digits), or None."""
    ratios = {round(float(a) / float(b), 9) for a, b in zip(values, reference, strict=True)
              if float(b) > 0}  # fmt: skip
    return ratios.pop() if len(ratios) == 1 else None


def misspecified_runs(
    runs: Sequence[StoredRun], settings: Sequence[Mapping[str, Any]] | None = None
) -> dict[BoundKey, list[tuple[int, Mapping[str, Any]]]]:
    """The runs of the misspecified-bound study: Experiment I at the paper's settings apart from
    ``estimator.r`` and ``estimator.rho``, InCF, with r a common multiple of
    ``sensor.noise_bound`` and ρ a common multiple of the paper's ρ; keyed by (estimator,
    r / bound, ρ / paper's ρ), each a list of (seed, metrics)."""
    exp1 = (settings or paper_settings())[0]
    free = ("estimator.r", "estimator.rho")
    fixed = _free(exp1, free)
    out: dict[BoundKey, list[tuple[int, Mapping[str, Any]]]] = {}
    for run in runs:
        if run.config.get("controller", {}).get("cost") != "incf":
            continue
        if _free(run.config, free) != fixed:
            continue
        est = run.config["estimator"]
        r_ratio = _common_ratio(est["r"], run.config["sensor"]["noise_bound"])
        rho_ratio = _common_ratio(est["rho"], exp1["estimator"]["rho"])
        if r_ratio is not None and rho_ratio is not None:
            key = (group_key(run).estimator, r_ratio, rho_ratio)
            out.setdefault(key, []).append((run.seed, run.metrics))
    return out
