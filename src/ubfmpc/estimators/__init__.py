"""State estimators by name: ``ubf`` (uniform Bayesian filter), ``win`` (moving window), ``kf``,
``zono`` (zonotopic set-membership filter).

``make_estimator(kind, settings, options)`` builds one; every estimator keeps the ``Estimator``
protocol of ``estimators.base`` (timing convention: ``initial()`` is the prior at k = 0, ``y_0``
is not assimilated) and declares its own options as its ``Options`` class.

Adding an estimator: its module (the class, its ``Options``) and one line in
:data:`ESTIMATORS`; the config's ``estimator.kind`` and ``estimator.<kind>`` follow from here.
"""

from __future__ import annotations

from typing import Any

from ubfmpc.estimators.base import (
    EmptyIntersectionError,
    Estimate,
    Estimator,
    EstimatorSettings,
)
from ubfmpc.estimators.kf import KF, KFOptions
from ubfmpc.estimators.ubf import UBF, UBFOptions
from ubfmpc.estimators.win import WIN, WINOptions
from ubfmpc.estimators.zono import ZONO, ZonoOptions

#: Estimator classes by name; each has an ``Options`` class (its own options).
ESTIMATORS: dict[str, Any] = {
    "ubf": UBF,
    "win": WIN,
    "kf": KF,
    "zono": ZONO,
}


def make_estimator(kind: str, settings: EstimatorSettings, options: Any = None) -> Estimator:
    """The estimator registered as ``kind`` (a key of ``ESTIMATORS``), built from the common
    ``settings`` and its own ``options`` (an instance of its ``Options``; None: the defaults)."""
    try:
        cls = ESTIMATORS[kind]
    except KeyError:
        raise ValueError(
            f"unknown estimator {kind!r}; known kinds: {', '.join(sorted(ESTIMATORS))}"
        ) from None
    if options is not None and not isinstance(options, cls.Options):
        raise TypeError(f"{kind}: options must be {cls.Options.__name__}, got {options!r}")
    estimator: Estimator = cls(settings, options)
    return estimator


__all__ = [
    "ESTIMATORS",
    "KF",
    "UBF",
    "WIN",
    "ZONO",
    "EmptyIntersectionError",
    "Estimate",
    "Estimator",
    "EstimatorSettings",
    "KFOptions",
    "UBFOptions",
    "WINOptions",
    "ZonoOptions",
    "make_estimator",
]
