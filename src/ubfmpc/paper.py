"""The published results of Kuklišová Pavelková & Belda (CoDIT 2020) that ubfmpc checks against.

Our robot's parameters are our own (``reference/pkm_model.md`` §8), so numbers agree in magnitude,
not digit by digit (DESIGN §7).
"""

from __future__ import annotations

#: Table I, Experiment I: RMSE_i (eq. 31) of (x_TCP [m], y_TCP [m], ψ [rad]) per (estimator, cost).
TABLE1: dict[tuple[str, str], tuple[float, float, float]] = {
    ("ubf", "incf"): (1.01e-3, 0.94e-3, 0.71e-3),
    ("ubf", "stcf"): (0.69e-3, 0.71e-3, 0.71e-3),
    ("win", "incf"): (1.05e-3, 0.96e-3, 0.64e-3),
    ("win", "stcf"): (0.73e-3, 0.72e-3, 0.66e-3),
}

#: Column labels of Table I, in the paper's order.
TABLE1_ORDER: tuple[tuple[str, str], ...] = (
    ("ubf", "incf"),
    ("ubf", "stcf"),
    ("win", "incf"),
    ("win", "stcf"),
)


#: The paper's names of the cost functions.
COST_NAMES = {"incf": "InCF", "stcf": "StCF"}


def combo_label(estimator: str, cost: str) -> str:
    """The paper's name of an estimator × cost combination, e.g. ``"UBF & InCF"``; a variant
    after a dash is kept (``"ubf-joint"`` → ``"UBF joint & InCF"``)."""
    kind, _, variant = estimator.partition("-")
    head = kind.upper() + (f" {variant}" if variant else "")
    return f"{head} & {COST_NAMES.get(cost, cost)}"
