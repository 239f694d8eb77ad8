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

import numpy as np

from .config import Config, loop_setup
from .loop import RunResult, simulate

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
    rng = np.random.default_rng(cfg.seed)
    setup = loop_setup(cfg)
    with single_threaded_blas():
        return simulate(setup, rng, progress, state_feedback=state_feedback)
