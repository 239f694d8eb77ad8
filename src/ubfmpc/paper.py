"""The published results of Kuklišová Pavelková & Belda (CoDIT 2020) that ubfmpc checks against.

The paper publishes neither the robot's dimensions nor the sampling period, the turning points or
the trajectory timing; ours (docs/robot.md §1, §8, §9) were chosen so that the RMSE lands in the
magnitude of Table I, so numbers agree in magnitude, not digit by digit. Only runs of the paper's
robot (:data:`PAPER_PLANT`) are compared with the paper.
"""

from __future__ import annotations

#: The ``plant.model`` of our 4-RRR PKM, the stand-in for the paper's robot (docs/robot.md §1).
PAPER_PLANT = "pkm4rrr"


def is_paper_plant(plant: str) -> bool:
    """True for runs of the paper's robot, the only ones the paper's results apply to."""
    return plant == PAPER_PLANT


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
