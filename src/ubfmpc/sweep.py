"""Sweeps: the grid of configs × estimators × costs × any config key × seeds, run and archived.

A sweep is a list of :class:`Task` — one fully resolved, validated config each, identified by
``run_id`` (the first 16 hex digits of sha256 of its canonical JSON, DESIGN §5). The archive is
the memory of a sweep: tasks whose run is already finished in it are skipped, so rerunning an
interrupted sweep computes only what is missing, and a changed config is a new run id, never a
silent overwrite.

Executors (:func:`execute`): serial in this process, local worker processes, or a Dask cluster.
Workers only compute and return values (``RunOutcome``); the driving process is the only HDF5
writer and flushes after each run, so a crash or a kill loses at most the runs in flight.
Results do not depend on the executor: each run is a pure function of its config and seed.
"""

from __future__ import annotations

import itertools
import os
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .archive import Archive, canonical_json, run_id
from .config import (
    ConfigError,
    apply_overrides,
    read_yaml,
    reference_of,
    resolved_dict,
    validate_config,
)
from .experiment import TIMING_PARTS, RunResult, run_experiment
from .metrics import compute_metrics

#: The paper's grid (Sec. IV-B): both estimators × both cost functions.
PAPER_ESTIMATORS = ("ubf", "win")
PAPER_COSTS = ("stcf", "incf")
DEFAULT_SEEDS = "0:5"


class SweepError(ValueError):
    """A sweep cannot start: bad grid, bad sweep file, or the archive is in use."""


@dataclass(frozen=True)
class Task:
    """One run of a sweep: its resolved config (plain data), id and a short label."""

    run_id: str
    config: dict[str, Any]
    label: str


@dataclass
class RunOutcome:
    """What a worker returns: the run and its figures of merit (or the failure)."""

    task: Task
    result: RunResult
    metrics: dict[str, Any]


@dataclass
class SweepSpec:
    """A sweep as the user describes it (command line or a sweep file such as configs/paper.yaml).

    configs : experiment config files; estimators, costs : grid axes;
    seeds : ``"a:b"`` (b exclusive), ``"a,b,c"`` or a list; grid : config key → values (extra
    axes); overrides : ``key=value`` applied to every run; out : the archive.
    """

    configs: list[Path]
    estimators: list[str] = field(default_factory=lambda: list(PAPER_ESTIMATORS))
    costs: list[str] = field(default_factory=lambda: list(PAPER_COSTS))
    seeds: list[int] = field(default_factory=lambda: parse_seeds(DEFAULT_SEEDS))
    grid: dict[str, list[Any]] = field(default_factory=dict)
    overrides: list[str] = field(default_factory=list)
    out: Path = Path("results/sweep.h5")


def parse_seeds(text: str | Sequence[int]) -> list[int]:
    """``"0:10"`` → 0 … 9, ``"1,4,7"`` → [1, 4, 7], ``"3"`` → [3]; lists pass through."""
    if not isinstance(text, str):
        return [int(s) for s in text]
    try:
        if ":" in text:
            a, b = text.split(":", 1)
            seeds = list(range(int(a), int(b)))
        else:
            seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SweepError(
            f"--seeds {text!r}: expected a:b (b exclusive), a,b,c or one seed"
        ) from None
    if not seeds or min(seeds) < 0:
        raise SweepError(f"--seeds {text!r}: expected at least one seed ≥ 0")
    return seeds


def parse_grid(items: Sequence[str]) -> dict[str, list[Any]]:
    """``["controller.horizon=5,10,20"]`` → {"controller.horizon": [5, 10, 20]} (YAML values)."""
    import yaml

    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise SweepError(f"--grid {item!r}: expected key.path=v1,v2,…")
        try:
            parsed = yaml.safe_load(f"[{values}]")
        except yaml.YAMLError:
            raise SweepError(f"--grid {item!r}: the values are not valid YAML") from None
        grid[key.strip()] = list(parsed)
    return grid


def _yaml_value(value: Any) -> str:
    return canonical_json(value)  # JSON is YAML: an unambiguous override value


def load_sweep_file(path: Path) -> SweepSpec:
    """A sweep file: ``configs`` (paths relative to the file), ``estimators``, ``costs``,
    ``seeds``, ``grid`` (key → list), ``set`` (list of key=value) and ``out``."""
    data = read_yaml(path)
    known = {"configs", "estimators", "costs", "seeds", "grid", "set", "out"}
    unknown = sorted(set(data) - known)
    if unknown:
        raise SweepError(
            f"{path}: unknown sweep key(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    configs = data.get("configs")
    if not isinstance(configs, list) or not configs:
        raise SweepError(f"{path}: configs: expected a list of config files")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict) or not all(isinstance(v, list) for v in grid.values()):
        raise SweepError(f"{path}: grid: expected a mapping of config keys to lists of values")
    spec = SweepSpec(configs=[path.parent / c for c in configs], grid=grid)
    if "estimators" in data:
        spec.estimators = list(data["estimators"])
    if "costs" in data:
        spec.costs = list(data["costs"])
    if "seeds" in data:
        spec.seeds = parse_seeds(
            data["seeds"] if isinstance(data["seeds"], list) else str(data["seeds"])
        )
    spec.overrides = [str(s) for s in data.get("set") or []]
    if "out" in data:
        spec.out = Path(data["out"])
    return spec


def is_sweep_file(path: Path) -> bool:
    """True for a YAML mapping with a ``configs`` key (a sweep file, not an experiment)."""
    try:
        return "configs" in read_yaml(path)
    except ConfigError:
        return False


def expand(spec: SweepSpec) -> list[Task]:
    """The Cartesian product of the spec, validated up front; duplicates collapse by run id.

    Every problem of every grid point is collected into one :class:`ConfigError`.
    """
    tasks: dict[str, Task] = {}
    problems: list[str] = []
    axes = list(spec.grid.items())
    for path in spec.configs:
        try:
            base = read_yaml(path)
        except ConfigError as exc:
            problems.extend(exc.problems)
            continue
        for est, cost, values in itertools.product(
            spec.estimators, spec.costs, itertools.product(*(v for _, v in axes))
        ):
            grid_items = [f"{k}={_yaml_value(v)}" for (k, _), v in zip(axes, values, strict=True)]
            for seed in spec.seeds:
                overrides = [*spec.overrides, f"estimator.kind={est}", f"controller.cost={cost}",
                             *grid_items, f"seed={seed}"]  # fmt: skip
                try:
                    cfg = validate_config(apply_overrides(base, overrides), f"{path} (sweep)")
                except ConfigError as exc:
                    problems.extend(p for p in exc.problems if p not in problems)
                    continue
                resolved = resolved_dict(cfg)
                rid = run_id(canonical_json(resolved))
                extra = " ".join(grid_items)
                label = f"{cfg.name} {est}&{cost}{' ' + extra if extra else ''} seed {seed}"
                tasks.setdefault(rid, Task(rid, resolved, label))
    if problems:
        raise ConfigError(problems)
    return list(tasks.values())


# ----------------------------------------------------------------------------- workers
def failed_result(task: Task, error: str) -> RunResult:
    """A failed run that produced no trajectory (the worker itself failed): zero-length arrays."""
    import yaml

    cfg = task.config
    e = np.zeros((0,))
    return RunResult(
        name=cfg["name"], estimator=cfg["estimator"]["kind"], cost=cfg["controller"]["cost"],
        seed=cfg["seed"], config_yaml=yaml.safe_dump(cfg, sort_keys=False), t=e,
        w=np.zeros((0, 3)), x=np.zeros((0, 6)), y=np.zeros((0, 3)), x_hat=np.zeros((0, 6)),
        x_lo=np.zeros((0, 6)), x_hi=np.zeros((0, 6)), u=np.zeros((0, 4)),
        A=np.zeros((0, 6, 6)), B=np.zeros((0, 6, 4)), cost_J=e,
        timing={p: e for p in TIMING_PARTS}, events_empty=np.zeros(0, dtype=np.int64),
        status="failed", error=error, steps=0,
    )  # fmt: skip


def run_task(task: Task) -> RunOutcome:
    """Simulate one task (in any process): never raises; a crash becomes a failed outcome."""
    try:
        cfg = validate_config(task.config, task.label)
        result = run_experiment(cfg)
        metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    except Exception as exc:  # a bug or a resource problem: archive it as a failed run
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return RunOutcome(task, failed_result(task, f"worker error: {detail}"), {})
    return RunOutcome(task, result, metrics)


def _serial(tasks: Sequence[Task]) -> Iterator[RunOutcome]:
    for task in tasks:
        yield run_task(task)


def _processes(tasks: Sequence[Task], jobs: int) -> Iterator[RunOutcome]:
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # no fork of the driver's threads and locks
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        pending: dict[Future[RunOutcome], Task] = {}
        queue = list(tasks)
        try:
            while queue or pending:
                while queue and len(pending) < 2 * jobs:
                    task = queue.pop(0)
                    pending[pool.submit(run_task, task)] = task
                done, _ = wait(pending, return_when=FIRST_COMPLETED)
                for fut in done:
                    task = pending.pop(fut)
                    try:
                        yield fut.result()
                    except Exception as exc:  # the worker process died
                        yield RunOutcome(task, failed_result(task, f"worker died: {exc}"), {})
        finally:
            for fut in pending:
                fut.cancel()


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
        try:
            client = Client(address, timeout="10s")
        except (OSError, TimeoutError) as exc:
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
                except Exception as exc:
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


# ----------------------------------------------------------------------------- the driver
@contextmanager
def archive_lock(path: Path) -> Iterator[None]:
    """An exclusive lock file ``<archive>.lock`` so two sweeps never write one archive.

    A lock left by a process that no longer runs (killed) is taken over.
    """
    lock = path.with_name(path.name + ".lock")
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or "0")
            except (OSError, ValueError):
                pid = 0
            if pid and _alive(pid):
                raise SweepError(
                    f"{path} is being written by another ubfmpc sweep (pid {pid}); wait for it "
                    f"to finish, or use another --out (remove {lock} only if no sweep runs)"
                ) from None
            lock.unlink(missing_ok=True)  # stale: its writer is gone
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@dataclass
class SweepSummary:
    """What a sweep did: totals, the skipped (already finished) and the failed runs."""

    total: int
    skipped: int
    completed: list[str] = field(default_factory=list)
    failed: list[tuple[Task, str]] = field(default_factory=list)
    stopped_early: bool = False


def run_sweep(
    tasks: Sequence[Task],
    out: Path,
    *,
    jobs: int = 1,
    dask: str | None = None,
    fail_fast: bool = False,
    retry_failed: bool = False,
    on_start: Callable[[int, int], None] | None = None,
    on_done: Callable[[RunOutcome], None] | None = None,
) -> SweepSummary:
    """Run the tasks missing from archive ``out`` and append each run as it completes.

    ``on_start(total, to_run)`` is called once before computing, ``on_done(outcome)`` after each
    run is archived. Failed runs are archived with status "failed" and their error; the sweep
    goes on unless ``fail_fast``. ``retry_failed`` recomputes runs archived as failed.
    """
    if not out.parent.is_dir():
        raise SweepError(f"output directory {out.parent} does not exist; create it or pass --out")
    with archive_lock(out), Archive(out, "a") as archive:
        finished = archive.completed_ids(include_failed=not retry_failed)
        todo = [t for t in tasks if t.run_id not in finished]
        summary = SweepSummary(total=len(tasks), skipped=len(tasks) - len(todo))
        if on_start is not None:
            on_start(len(tasks), len(todo))
        outcomes = execute(todo, jobs=jobs, dask=dask)
        try:
            for outcome in outcomes:
                archive.add_run(outcome.result, config=outcome.task.config,
                                metrics=outcome.metrics, replace=True)  # fmt: skip
                if outcome.result.status == "complete":
                    summary.completed.append(outcome.task.run_id)
                else:
                    summary.failed.append((outcome.task, outcome.result.error))
                if on_done is not None:
                    on_done(outcome)
                if fail_fast and summary.failed:
                    summary.stopped_early = True
                    break
        finally:
            close = getattr(outcomes, "close", None)
            if close is not None:
                close()
    return summary
