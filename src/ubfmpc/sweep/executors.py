"""Where runs are computed: serially, on worker processes or on a Dask cluster; a worker never
raises, a crash becomes a failed run.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import threading
import traceback
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..config import (
    to_yaml,
    validate_config,
)
from ..loop import TIMING_PARTS, RunResult, raise_interrupt
from .spec import SweepError, Task


@dataclass
class RunOutcome:
    """What a worker returns: the run and its figures of merit (or the failure)."""

    task: Task
    result: RunResult
    metrics: dict[str, Any]


# ----------------------------------------------------------------------------- workers
def failed_result(task: Task, error: str) -> RunResult:
    """A failed run that produced no trajectory (the worker itself failed): zero-length arrays
    with the plant's sizes (none when even the plant could not be built)."""
    from ..plants import PlantInfo, make_plant

    cfg = task.config
    try:
        info = make_plant(cfg["plant"]["model"], cfg["plant"]["params"])[1]
    except Exception:  # the worker could not even build the plant: record no sizes
        info = PlantInfo.unknown(str(cfg["plant"]["model"]))
    n, nu, ny = info.n, info.nu, info.ny
    e = np.zeros((0,))
    return RunResult(
        name=cfg["name"], estimator=cfg["estimator"]["kind"], cost=cfg["controller"]["cost"],
        seed=cfg["seed"], config_yaml=to_yaml(cfg), plant=info, t=e,
        w=np.zeros((0, ny)), x=np.zeros((0, n)), y=np.zeros((0, ny)), x_hat=np.zeros((0, n)),
        x_lo=np.zeros((0, n)), x_hi=np.zeros((0, n)), u=np.zeros((0, nu)),
        A=np.zeros((0, n, n)), B=np.zeros((0, n, nu)), cost_J=e,
        timing={p: e for p in TIMING_PARTS}, events_empty=np.zeros(0, dtype=np.int64),
        status="failed", error=error, steps=0, config=cfg,
    )  # fmt: skip


def run_task(task: Task) -> RunOutcome:
    """Simulate one task (in any process): never raises; a crash becomes a failed outcome."""
    from ..experiment import measured_run

    try:
        result, metrics = measured_run(validate_config(task.config, task.label, task.search_path))
    except (Exception, SystemExit) as exc:  # a bug, a resource problem, a plant's sys.exit:
        # archive it as a failed run (Ctrl-C is the driver's, never a run's failure, also when
        # it arrives inside a compiled kernel while the config is checked)
        raise_interrupt(exc)
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return RunOutcome(task, failed_result(task, f"worker error: {detail}"), {})
    return RunOutcome(task, result, metrics)


def _serial(tasks: Sequence[Task]) -> Iterator[RunOutcome]:
    for task in tasks:
        yield run_task(task)


#: ``prctl(PR_SET_PDEATHSIG, …)``: Linux's request for a signal when the parent dies.
_PR_SET_PDEATHSIG = 1


def _die_with_parent(parent: int) -> None:
    """Ask the kernel to kill this worker when the driver dies, however it dies (SIGKILL
    included: otherwise an orphaned worker waits on its pipe forever, holding memory and the
    caller's stdout). Linux only (prctl); elsewhere the worker notices the broken pipe when it
    next reports. If the driver is already gone, exit now."""
    import ctypes
    import ctypes.util

    name = ctypes.util.find_library("c")
    if name is not None and sys.platform.startswith("linux"):
        libc = ctypes.CDLL(name, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
    if os.getppid() != parent:  # the driver died before the request took effect
        os._exit(1)


def _init_worker(parent: int) -> None:
    """Pool initializer: die with the driver (:func:`_die_with_parent`), and leave Ctrl-C to
    the driver (it stops the workers itself), so a worker never prints a KeyboardInterrupt
    traceback of its own."""
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def _spawning_without_sigint() -> Iterator[None]:
    """Ignore SIGINT while worker processes are started: a spawned interpreter inherits the
    ignored disposition (CPython installs its KeyboardInterrupt handler only where SIGINT is
    at its default), which covers a worker's start-up before its initializer runs. Only the
    few milliseconds of ``fork``/``exec`` are covered, so no Ctrl-C of the user is lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what has not started and kill the workers now (the runs in flight are discarded:
    a rerun redoes them), so that Ctrl-C or --fail-fast does not wait for long runs."""
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    for proc in processes:
        proc.join(timeout=5)


def _processes(tasks: Sequence[Task], jobs: int) -> Iterator[RunOutcome]:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # no fork of the driver's threads and locks
    jobs = max(1, min(jobs, len(tasks)))  # a worker without a task only costs start-up
    pool = ProcessPoolExecutor(
        max_workers=jobs, mp_context=ctx, initializer=_init_worker, initargs=(os.getpid(),)
    )
    pending: dict[Future[RunOutcome], Task] = {}
    queue = list(tasks)
    try:
        while queue or pending:
            while queue and len(pending) < 2 * jobs:
                task = queue.pop(0)
                with _spawning_without_sigint():  # submit() starts the workers on demand
                    pending[pool.submit(run_task, task)] = task
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                task = pending.pop(fut)
                try:
                    outcome = fut.result()
                except (Exception, SystemExit) as exc:  # the worker process died
                    outcome = RunOutcome(task, failed_result(task, f"worker died: {exc}"), {})
                yield outcome
    finally:
        if pending or queue:  # stopped early: interrupted, --fail-fast or an archive error
            _stop_workers(pool)
        else:
            pool.shutdown(wait=True)


def check_dask_address(address: str) -> None:
    """``local`` or ``scheme://host:port`` (tcp, tls, ucx, ws, wss); SweepError naming the
    problem otherwise — before anything is written."""
    if address == "local":
        return
    m = re.fullmatch(r"(tcp|tls|ucx|ws|wss)://([^:/\s]+|\[[0-9a-fA-F:]+\]):(\d{1,5})", address)
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise SweepError(
            f"--dask {address!r:.60}: expected `local` or a scheduler address like tcp://host:8786"
        )


@contextmanager
def _dask_client(address: str, jobs: int) -> Iterator[Any]:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise SweepError(
            "--dask needs the optional Dask extra: pip install 'ubfmpc[dask]'"
        ) from None
    if address == "local":
        cluster = LocalCluster(
            n_workers=jobs, threads_per_worker=1, processes=True, host="127.0.0.1",
            dashboard_address=None,
        )  # fmt: skip
        with cluster, Client(cluster) as client:
            yield client
    else:
        check_dask_address(address)
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError, ValueError) as exc:
            raise SweepError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
        with client:
            yield client


def _dask(tasks: Sequence[Task], address: str, jobs: int) -> Iterator[RunOutcome]:
    from dask.distributed import as_completed

    with _dask_client(address, jobs) as client:
        futures = {
            client.submit(run_task, t, key=f"ubfmpc-{t.run_id}", pure=False): t for t in tasks
        }
        try:
            for fut in as_completed(futures):
                task = futures[fut]
                try:
                    yield fut.result()
                except (Exception, SystemExit) as exc:
                    yield RunOutcome(task, failed_result(task, f"dask worker failed: {exc}"), {})
        finally:
            for fut in futures:
                fut.cancel()


def execute(tasks: Sequence[Task], jobs: int = 1, dask: str | None = None) -> Iterator[RunOutcome]:
    """Run ``tasks`` and yield each outcome as it completes (order depends on the executor)."""
    if dask is not None:
        return _dask(tasks, dask, jobs)
    if jobs > 1 and len(tasks) > 1:
        return _processes(tasks, jobs)
    return _serial(tasks)
