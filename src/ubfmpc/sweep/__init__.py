"""Sweeps: the grid of configs × estimators × costs × any config key × seeds, run and archived.

A sweep is a list of :class:`Task` — one fully resolved, validated config each, identified by
``run_id`` (the first 16 hex digits of sha256 of its canonical JSON, docs/archive.md). The
archive is
the memory of a sweep: tasks whose run is already finished in it are skipped, so rerunning an
interrupted sweep computes only what is missing, and a changed config is a new run id, never a
silent overwrite.

Executors (:func:`execute`): serial in this process, local worker processes, or a Dask cluster.
Workers only compute and return values (``RunOutcome``); the driving process is the only HDF5
writer and flushes after each run, so a crash or a kill loses at most the runs in flight.
Results do not depend on the executor: each run is a pure function of its config and seed.

Modules: ``spec`` (the sweep as described, its expansion into tasks), ``executors`` (serial,
processes, Dask) and ``driver`` (the lock, the free-space check, :func:`run_sweep`).
"""

from ..archive.store import FREE_SPACE_MARGIN
from .driver import (
    SweepInterrupted,
    SweepSummary,
    archive_lock,
    oversubscribed,
    plan_tasks,
    run_sweep,
)
from .executors import RunOutcome, execute, failed_result, run_task
from .spec import (
    DEFAULT_SEEDS,
    PAPER_COSTS,
    PAPER_ESTIMATORS,
    SweepError,
    SweepSpec,
    Task,
    build_spec,
    expand,
    is_sweep_file,
    load_sweep_file,
    parse_grid,
    parse_seeds,
)

__all__ = [
    "DEFAULT_SEEDS",
    "FREE_SPACE_MARGIN",
    "PAPER_COSTS",
    "PAPER_ESTIMATORS",
    "RunOutcome",
    "SweepError",
    "SweepInterrupted",
    "SweepSpec",
    "SweepSummary",
    "Task",
    "archive_lock",
    "build_spec",
    "execute",
    "expand",
    "failed_result",
    "is_sweep_file",
    "load_sweep_file",
    "oversubscribed",
    "parse_grid",
    "parse_seeds",
    "plan_tasks",
    "run_sweep",
    "run_task",
]
