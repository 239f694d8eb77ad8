"""One experiment from its config: the config's numeric objects, the run's seeded generator and
the closed loop (:func:`ubfmpc.loop.simulate`), with single-threaded linear algebra.

Threads. The matrices of a run are tiny (the robot: 6 states, an MPC of 40 unknowns at N = 10);
BLAS threads only cost synchronisation there, and under a parallel sweep they fight the other
workers for the cores. So a run limits the BLAS thread pools (OpenBLAS, MKL, BLIS, through
threadpoolctl) to one thread while it simulates; parallelism comes from ``--jobs`` and Dask. A
user who sets ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS`` or ``OMP_NUM_THREADS`` gets what
they set: then the pools are left alone.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from .config import Config, loop_setup, resolved_dict
from .health import with_warnings
from .loop import LoopSetup, RunResult, simulate
from .metrics import compute_metrics

#: Environment variables by which a user sets the BLAS threads themselves.
THREAD_VARIABLES = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """BLAS pools limited to one thread inside, unless the user set :data:`THREAD_VARIABLES`."""
    if any(os.environ.get(v) for v in THREAD_VARIABLES):
        yield
        return
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def run_experiment(
    cfg: Config,
    progress: Callable[[int], None] | None = None,
    *,
    state_feedback: bool = False,
) -> RunResult:
    """Simulate the closed loop of ``cfg`` with ``numpy.random.default_rng(cfg.seed)``, BLAS on
    one thread (module docstring).

    ``progress(k)`` is called after each step; ``state_feedback`` hands the controller the
    true state (see :func:`ubfmpc.loop.simulate`).
    """
    return _simulated(cfg, loop_setup(cfg), progress, state_feedback)


def measured_run(
    cfg: Config, progress: Callable[[int], None] | None = None
) -> tuple[RunResult, dict[str, Any]]:
    """What ``ubfmpc run`` and every sweep worker compute of a config: the run of
    :func:`run_experiment` with the warnings its data give (:func:`ubfmpc.health.with_warnings`)
    and its figures of merit (:func:`ubfmpc.metrics.compute_metrics`). The plant and the
    reference are built once."""
    setup = loop_setup(cfg)
    result = with_warnings(_simulated(cfg, setup, progress, False), resolved_dict(cfg))
    metrics = compute_metrics(result, cfg.sampling_period, setup.reference.hold_start)
    return result, metrics


def _simulated(
    cfg: Config, setup: LoopSetup, progress: Callable[[int], None] | None, state_feedback: bool
) -> RunResult:
    rng = np.random.default_rng(cfg.seed)
    with single_threaded_blas():
        return simulate(setup, rng, progress, state_feedback=state_feedback)
