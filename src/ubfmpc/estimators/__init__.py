"""State estimators by name: ``ubf`` (uniform Bayesian filter), ``win`` (moving window), ``kf``.

``make_estimator(kind, settings)`` builds one; every estimator keeps the ``Estimator`` protocol of
``estimators.base`` (timing convention: ``initial()`` is the prior at k = 0, ``y_0`` is not
assimilated).
"""

from __future__ import annotations

from collections.abc import Callable

from ubfmpc.estimators.base import (
    EmptyIntersectionError,
    Estimate,
    Estimator,
    EstimatorSettings,
)
from ubfmpc.estimators.kf import KF
from ubfmpc.estimators.ubf import UBF
from ubfmpc.estimators.win import WIN

ESTIMATORS: dict[str, Callable[[EstimatorSettings], Estimator]] = {
    "ubf": UBF,
    "win": WIN,
    "kf": KF,
}


def make_estimator(kind: str, settings: EstimatorSettings) -> Estimator:
    """The estimator registered as ``kind`` (a key of ``ESTIMATORS``), built from ``settings``."""
    try:
        factory = ESTIMATORS[kind]
    except KeyError:
        raise ValueError(
            f"unknown estimator {kind!r}; known kinds: {', '.join(sorted(ESTIMATORS))}"
        ) from None
    return factory(settings)


__all__ = [
    "ESTIMATORS",
    "KF",
    "UBF",
    "WIN",
    "EmptyIntersectionError",
    "Estimate",
    "Estimator",
    "EstimatorSettings",
    "make_estimator",
]
