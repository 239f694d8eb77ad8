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
"""

from __future__ import annotations

import errno
import itertools
import os
import signal
import threading
import traceback
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .archive import Archive, ArchiveError, canonical_json, run_id
from .config import (
    ConfigError,
    apply_overrides,
    read_yaml,
    reference_of,
    resolved_dict,
    validate_config,
)
from .experiment import run_experiment
from .loop import TIMING_PARTS, RunResult
from .metrics import compute_metrics

#: The paper's grid (Sec. IV-B): both estimators × both cost functions.
PAPER_ESTIMATORS = ("ubf", "win")
PAPER_COSTS = ("stcf", "incf")
DEFAULT_SEEDS = "0:5"


class SweepError(ValueError):
    """A sweep cannot start or go on: bad grid, bad sweep file, the archive is in use or cannot
    be written (its message says what to do)."""


class SweepInterrupted(KeyboardInterrupt):
    """A KeyboardInterrupt (Ctrl-C, or SIGTERM turned into one by the CLI) stopped the sweep;
    the runs archived before it are kept.

    Raised by :func:`run_sweep` after the archive is closed and its lock released; ``summary``
    says what was done of the ``todo`` runs, ``cause`` is the original interrupt.
    """

    def __init__(self, summary: SweepSummary, todo: int, cause: KeyboardInterrupt) -> None:
        self.summary, self.todo, self.cause = summary, todo, cause
        super().__init__(f"interrupted after {self.done} of {todo} runs")

    @property
    def done(self) -> int:
        """Runs computed and archived before the interrupt."""
        return len(self.summary.completed) + len(self.summary.failed)


#: Free space a run needs before it is written: twice its raw bytes (HDF5's chunk indices
#: and attributes add ≈ 15 % to short runs; compression saves more on long ones) plus this
#: margin for the file's own metadata flushes. libhdf5 does not fail cleanly when the disk
#: fills (it reports some write errors only when objects are freed, and can crash), so the
#: sweep never lets it get there.
FREE_SPACE_MARGIN = 512 * 1024


@dataclass(frozen=True)
class Task:
    """One run of a sweep: its resolved config (plain data), id and a short label.

    ``search_path``: the directory of the config file, where a ``module:attr`` plant is looked
    for (every worker puts it on ``sys.path`` before it builds the plant)."""

    run_id: str
    config: dict[str, Any]
    label: str
    search_path: tuple[str, ...] = ()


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


def _str_list(path: Path, key: str, value: Any) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SweepError(f"{path}: {key}: expected a non-empty list of names, got {value!r}")
    return list(value)


def load_sweep_file(path: Path) -> SweepSpec:
    """A sweep file: ``configs`` (paths relative to the file), ``estimators``, ``costs``,
    ``seeds``, ``grid`` (key → list), ``set`` (list of key=value) and ``out``.

    Every malformed key is a :class:`SweepError` naming the file and the key.
    """
    data = read_yaml(path)
    known = {"configs", "estimators", "costs", "seeds", "grid", "set", "out"}
    unknown = sorted(str(k) for k in set(data) - known)
    if unknown:
        raise SweepError(
            f"{path}: unknown sweep key(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    configs = data.get("configs")
    if not isinstance(configs, list) or not configs or not all(isinstance(c, str) for c in configs):
        raise SweepError(f"{path}: configs: expected a list of config files")
    grid = data.get("grid") or {}
    if not isinstance(grid, dict) or not all(
        isinstance(k, str) and isinstance(v, list) and v for k, v in grid.items()
    ):
        raise SweepError(f"{path}: grid: expected a mapping of config keys to lists of values")
    spec = SweepSpec(configs=[path.parent / c for c in configs], grid=grid)
    if "estimators" in data:
        spec.estimators = _str_list(path, "estimators", data["estimators"])
    if "costs" in data:
        spec.costs = _str_list(path, "costs", data["costs"])
    if "seeds" in data:
        seeds = data["seeds"]
        if isinstance(seeds, list) and not all(
            isinstance(v, int) and not isinstance(v, bool) for v in seeds
        ):
            raise SweepError(f"{path}: seeds: expected integers ≥ 0, got {seeds!r}")
        if not isinstance(seeds, list | str | int) or isinstance(seeds, bool):
            raise SweepError(f"{path}: seeds: expected a:b, a,b,c, one seed or a list")
        spec.seeds = parse_seeds(seeds if isinstance(seeds, list) else str(seeds))
    overrides = data.get("set") or []
    if not isinstance(overrides, list) or not all(isinstance(o, str) for o in overrides):
        raise SweepError(f"{path}: set: expected a list of key.path=value strings")
    spec.overrides = list(overrides)
    if "out" in data:
        if not isinstance(data["out"], str) or not data["out"]:
            raise SweepError(f"{path}: out: expected the path of the archive, got {data['out']!r}")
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

    Every problem of every grid point is collected into one :class:`ConfigError`. The keys the
    grid itself sets (estimator, cost, seed) cannot also be set by ``--set``/``--grid``, where
    they would be silently overridden.
    """
    owned = {"estimator.kind": "--estimators", "controller.cost": "--costs", "seed": "--seeds"}
    for key in [item.partition("=")[0].strip() for item in spec.overrides] + list(spec.grid):
        if key in owned:
            raise SweepError(f"{key} is a sweep axis: set it with {owned[key]}, not --set/--grid")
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
                    cfg = validate_config(
                        apply_overrides(base, overrides), f"{path} (sweep)", [path.parent]
                    )
                except ConfigError as exc:
                    problems.extend(p for p in exc.problems if p not in problems)
                    continue
                resolved = resolved_dict(cfg)
                rid = run_id(canonical_json(resolved))
                extra = " ".join(grid_items)
                label = f"{cfg.name} {est}&{cost}{' ' + extra if extra else ''} seed {seed}"
                tasks.setdefault(rid, Task(rid, resolved, label, (str(path.parent.resolve()),)))
    if problems:
        raise ConfigError(problems)
    return list(tasks.values())


# ----------------------------------------------------------------------------- workers
def failed_result(task: Task, error: str) -> RunResult:
    """A failed run that produced no trajectory (the worker itself failed): zero-length arrays
    with the plant's sizes (none when even the plant could not be built)."""
    import yaml

    from .plants import PlantInfo, make_plant

    cfg = task.config
    try:
        info = make_plant(cfg["plant"]["model"], cfg["plant"]["params"])[1]
    except Exception:  # the worker could not even build the plant: record no sizes
        info = PlantInfo(str(cfg["plant"]["model"]), (), (), (), (), (), (), np.zeros((0, 0)))
    n, nu, ny = info.n, info.nu, info.ny
    e = np.zeros((0,))
    return RunResult(
        name=cfg["name"], estimator=cfg["estimator"]["kind"], cost=cfg["controller"]["cost"],
        seed=cfg["seed"], config_yaml=yaml.safe_dump(cfg, sort_keys=False), plant=info, t=e,
        w=np.zeros((0, ny)), x=np.zeros((0, n)), y=np.zeros((0, ny)), x_hat=np.zeros((0, n)),
        x_lo=np.zeros((0, n)), x_hi=np.zeros((0, n)), u=np.zeros((0, nu)),
        A=np.zeros((0, n, n)), B=np.zeros((0, n, nu)), cost_J=e,
        timing={p: e for p in TIMING_PARTS}, events_empty=np.zeros(0, dtype=np.int64),
        status="failed", error=error, steps=0,
    )  # fmt: skip


def run_task(task: Task) -> RunOutcome:
    """Simulate one task (in any process): never raises; a crash becomes a failed outcome."""
    try:
        cfg = validate_config(task.config, task.label, task.search_path)
        result = run_experiment(cfg)
        metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    except Exception as exc:  # a bug or a resource problem: archive it as a failed run
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        return RunOutcome(task, failed_result(task, f"worker error: {detail}"), {})
    return RunOutcome(task, result, metrics)


def _serial(tasks: Sequence[Task]) -> Iterator[RunOutcome]:
    for task in tasks:
        yield run_task(task)


def _ignore_interrupts() -> None:
    """Pool initializer: Ctrl-C is the driver's business (it stops the workers itself), so a
    worker never prints a KeyboardInterrupt traceback of its own."""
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
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_ignore_interrupts)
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
                except Exception as exc:  # the worker process died
                    outcome = RunOutcome(task, failed_result(task, f"worker died: {exc}"), {})
                yield outcome
    finally:
        if pending or queue:  # stopped early: interrupted, --fail-fast or an archive error
            _stop_workers(pool)
        else:
            pool.shutdown(wait=True)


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

    The lock is an ``flock`` on the file, held while the sweep runs; the kernel drops it when
    its process ends, however it ends, so a lock file left by a killed sweep is stale and
    taken over (no guessing from pid numbers, which the system reuses). The file holds the
    owner's pid, for the message. It is removed when the sweep ends.
    """
    import fcntl

    lock = path.with_name(path.name + ".lock")
    while True:
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise SweepError(
                f"cannot create the lock file {lock} ({exc.strerror}); is {lock.parent} "
                "writable? pass another --out"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                pid = os.read(fd, 32).decode(errors="replace").strip() or "?"
            finally:
                os.close(fd)
            raise SweepError(
                f"{path} is being written by another ubfmpc sweep (pid {pid}); wait for it to "
                "finish, or use another --out"
            ) from None
        try:  # the file we locked may have been removed by its last owner meanwhile
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        yield
    finally:
        lock.unlink(missing_ok=True)
        os.close(fd)


@contextmanager
def _signals_held(deliver: bool = True) -> Iterator[None]:
    """Hold SIGINT and SIGTERM while the block runs (one run being written into the archive,
    or the cleanup after an interrupt), then deliver them (``deliver=False``: drop them).

    A no-op outside the main thread, where Python cannot change signal handlers.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous: dict[int, Any] = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        handler = signal.getsignal(sig)
        if handler is None or handler == signal.SIG_IGN:  # set outside Python, or ignored
            continue
        previous[sig] = signal.signal(sig, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        for held, handler in previous.items():
            signal.signal(held, handler)
        if deliver:
            for signum in dict.fromkeys(caught):
                signal.raise_signal(signum)


def _raw_bytes(result: RunResult) -> int:
    arrays = [result.t, result.w, result.x, result.y, result.x_hat, result.x_lo, result.x_hi,
              result.u, result.A, result.B, result.cost_J, result.events_empty,
              *result.timing.values(), *result.extras.values()]  # fmt: skip
    return sum(np.asarray(a).nbytes for a in arrays) + len(result.config_yaml.encode())


def require_free_space(directory: Path, result: RunResult) -> None:
    """Raise ``OSError(ENOSPC)`` unless ``directory`` has room to archive ``result``.

    Needs ``2 × raw bytes + FREE_SPACE_MARGIN`` free (see :data:`FREE_SPACE_MARGIN`).
    """
    needed = 2 * _raw_bytes(result) + FREE_SPACE_MARGIN
    try:
        st = os.statvfs(directory)
    except (OSError, AttributeError):  # no statvfs: let the write itself fail
        return
    free = st.f_bavail * st.f_frsize
    if free < needed:
        raise OSError(
            errno.ENOSPC,
            f"No space left on device: {free / 1024:.0f} KiB free in {directory}, writing a run "
            f"needs {needed / 1024:.0f} KiB",
        )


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

    Nothing stops it without leaving the archive closed, readable, holding every run finished
    before, and the lock released: a run is written with SIGINT and SIGTERM held; an interrupt
    (``KeyboardInterrupt``, or SIGTERM turned into one) discards the runs in flight, stops the
    workers and raises :class:`SweepInterrupted`; an archive that cannot be written (disk full,
    I/O error; checked with :func:`require_free_space` before each run) stops the sweep with a
    :class:`SweepError`. A rerun computes only what is missing.
    """
    if not out.parent.is_dir():
        raise SweepError(f"output directory {out.parent} does not exist; create it or pass --out")
    if out.is_dir():
        raise SweepError(f"{out} is a directory; --out expects the path of an .h5 archive")
    interrupted: KeyboardInterrupt | None = None
    write_error: str | None = None
    with archive_lock(out):
        try:
            archive = Archive(out, "a")
        except ArchiveError as exc:
            raise SweepError(str(exc)) from None
        with archive:
            finished = archive.completed_ids(include_failed=not retry_failed)
            todo = [t for t in tasks if t.run_id not in finished]
            summary = SweepSummary(total=len(tasks), skipped=len(tasks) - len(todo))
            if on_start is not None:
                on_start(len(tasks), len(todo))
            outcomes = execute(todo, jobs=jobs, dask=dask)
            try:
                for outcome in outcomes:
                    with _signals_held():
                        try:
                            require_free_space(out.parent, outcome.result)
                            archive.add_run(outcome.result, config=outcome.task.config,
                                            metrics=outcome.metrics, replace=True)  # fmt: skip
                        except (OSError, RuntimeError, ArchiveError) as exc:
                            write_error = f"{outcome.task.label}: {exc}"
                            break
                        if outcome.result.status == "complete":
                            summary.completed.append(outcome.task.run_id)
                        else:
                            summary.failed.append((outcome.task, outcome.result.error))
                        if on_done is not None:
                            on_done(outcome)
                    if fail_fast and summary.failed:
                        summary.stopped_early = True
                        break
            except KeyboardInterrupt as exc:
                interrupted = exc
            finally:
                with _signals_held(deliver=interrupted is None):
                    close = getattr(outcomes, "close", None)
                    if close is not None:
                        close()
    if interrupted is not None:
        raise SweepInterrupted(summary, len(todo), interrupted) from None
    if write_error is not None:
        done = len(summary.completed) + len(summary.failed)
        raise SweepError(
            f"could not write to {out}: {write_error}; the sweep stopped after {done} of "
            f"{len(todo)} runs, and the archive keeps every run finished before — free space "
            "(or fix the disk) and rerun the same command to resume"
        )
    return summary
