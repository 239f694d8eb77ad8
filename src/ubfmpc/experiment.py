"""One experiment from its config: the config's numeric objects, the run's seeded generator and
the closed loop (:func:`ubfmpc.loop.simulate`)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from .config import Config, loop_setup
from .loop import RunResult, simulate


def run_experiment(
    cfg: Config,
    progress: Callable[[int], None] | None = None,
    *,
    state_feedback: bool = False,
) -> RunResult:
    """Simulate the closed loop of ``cfg`` with ``numpy.random.default_rng(cfg.seed)``.

    ``progress(k)`` is called after each step; ``state_feedback`` hands the controller the
    true state (see :func:`ubfmpc.loop.simulate`).
    """
    rng = np.random.default_rng(cfg.seed)
    return simulate(loop_setup(cfg), rng, progress, state_feedback=state_feedback)
