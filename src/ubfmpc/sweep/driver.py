"""The sweep driver: the archive lock, the free-space check, and :func:`run_sweep`, which resumes,
computes what is missing and archives each run as it finishes.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..archive import Archive, ArchiveError, completed_ids, require_free_space
from ..atomic import OutputDirError, make_output_dir
from ..budget import Budget
from .executors import RunOutcome, check_dask_address, execute
from .spec import SweepError, SweepSpec, Task, expand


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


# ----------------------------------------------------------------------------- the driver
class ArchiveLockedError(SweepError):
    """The archive's lock is held by another process: ``pid`` and ``holder`` (``"sweep"`` or
    ``"report"``) say whose, as its lock file records them."""

    def __init__(self, message: str, pid: str, holder: str) -> None:
        super().__init__(message)
        self.pid, self.holder = pid, holder


def _lock_file(path: Path) -> Path:
    real = Path(os.path.realpath(path))
    return real.with_name(real.name + ".lock")


def _locked(path: Path, fd: int, holder: str, way_out: str) -> ArchiveLockedError:
    """The refusal, from the pid and holder written in the lock file open as ``fd``."""
    pid, _, owner = os.read(fd, 64).decode(errors="replace").strip().partition(" ")
    pid, owner = pid or "?", owner or "sweep"  # a lock file of ubfmpc ≤ 0.2 holds the pid alone
    by = f"another ubfmpc {owner}" if owner == holder else f"a running `ubfmpc {owner}`"
    return ArchiveLockedError(
        f"{path} is being written by {by} (pid {pid}); wait for it to finish, or {way_out}",
        pid,
        owner,
    )


def lock_holder(path: Path) -> ArchiveLockedError | None:
    """Whether a process holds the lock of the archive at ``path`` (:func:`archive_lock`),
    without taking it: the refusal to raise, naming that process, or ``None``.

    It tries a shared ``flock`` for an instant; a sweep that starts in that very instant is
    refused as if the lock were held (rerunning it works), never let in beside a writer."""
    import fcntl

    try:
        fd = os.open(_lock_file(path), os.O_RDONLY)
    except OSError:  # no lock file (or none readable): nobody holds it
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return _locked(path, fd, "", "read a copy of it")
    finally:
        os.close(fd)  # closing drops the shared lock at once
    return None


@contextmanager
def archive_lock(
    path: Path, holder: str = "sweep", way_out: str = "pass another --out"
) -> Iterator[None]:
    """An exclusive lock file ``<archive>.lock`` so two sweeps never write one archive (nor a
    sweep and ``ubfmpc report``, which holds it while it writes the archive's tables:
    ``holder="report"``).

    The lock file is named from the archive's *resolved* path (symlinks followed, in the file
    name and its directories), so two sweeps that reach one archive by different names — a
    symlink, a relative and an absolute path — take the same lock. It is a sidecar file, not
    libhdf5's own lock on the archive, which cluster file systems often switch off
    (``HDF5_USE_FILE_LOCKING=FALSE``). The lock is an ``flock`` on the file, held while the
    sweep runs; the kernel drops it when
    its process ends, however it ends, so a lock file left by a killed sweep is stale and
    taken over (no guessing from pid numbers, which the system reuses). The file holds the
    owner's pid and ``holder``, for the message (:class:`ArchiveLockedError`; ``way_out`` ends it,
    and the message of a lock file that cannot be created). It is removed when the sweep ends.
    """
    import fcntl

    lock = _lock_file(path)
    while True:
        try:
            fd = os.open(lock, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise SweepError(
                f"cannot create the lock file {lock} ({exc.strerror}); is {lock.parent} "
                f"writable? {way_out}"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                refusal = _locked(path, fd, holder, way_out)
            finally:
                os.close(fd)
            raise refusal from None
        try:  # the file we locked may have been removed by its last owner meanwhile
            same = os.fstat(fd).st_ino == os.stat(lock).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        os.close(fd)
    try:
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()} {holder}".encode())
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


@dataclass
class SweepSummary:
    """What a sweep did: totals, the skipped (already finished), the failed runs, the runs
    computed with warnings (:mod:`ubfmpc.health`) and the runs found damaged in the archive
    (run id → the reason; recomputed, not skipped)."""

    total: int
    skipped: int
    completed: list[str] = field(default_factory=list)
    failed: list[tuple[Task, str]] = field(default_factory=list)
    warned: list[tuple[Task, tuple[str, ...]]] = field(default_factory=list)
    stopped_early: bool = False
    damaged: dict[str, str] = field(default_factory=dict)

    def counts(self) -> str:
        """``"12 runs — 2 already done, 9 computed, 1 failed"``."""
        return (f"{self.total} runs — {self.skipped} already done, {len(self.completed)} "
                f"computed, {len(self.failed)} failed")  # fmt: skip


def plan_tasks(
    spec: SweepSpec,
    *,
    jobs: int = 1,
    dask: str | None = None,
    max_samples: int | None = None,
    max_memory: float = 0.0,
) -> list[Task]:
    """The tasks of ``spec`` (:func:`expand`), each within the budget of one run:
    ``max_samples`` (None: the default), ``max_memory`` GiB (0: half the RAM), shared by
    ``jobs`` workers (one process here for a Dask cluster, whose address is checked). What
    `ubfmpc sweep` and :func:`ubfmpc.sweep` check before anything runs; raises
    :class:`SweepError` or ``ConfigError``."""
    if dask is not None:
        check_dask_address(dask)
    limits = {} if max_samples is None else {"max_samples": max_samples}
    budget = Budget(max_memory=int(max_memory * 2**30), workers=1 if dask is not None else jobs,
                    **limits)  # fmt: skip
    return expand(spec, budget)


def oversubscribed(jobs: int, dask: str | None) -> list[str]:
    """The warning for more local workers than cores (none for a Dask cluster)."""
    cores = os.cpu_count() or 1
    if jobs <= cores or dask is not None:
        return []
    return [f"--jobs {jobs} is more than the {cores} cores of this machine: the workers will "
            "share them, so the sweep will not finish sooner"]  # fmt: skip


def archive_runs(path: Path) -> int:
    """How many finished runs the archive at ``path`` holds (0 if it cannot be read)."""
    try:
        return len(completed_ids(path))
    except ArchiveError:
        return 0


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
    goes on unless ``fail_fast``. ``retry_failed`` recomputes runs archived as failed. A run of
    ``tasks`` that the archive holds with damaged data (a missing dataset, a chunk whose checksum
    fails: :meth:`~ubfmpc.archive.Archive.damaged`) is recomputed and replaces the damaged group.

    Nothing stops it without leaving the archive closed, readable, holding every run finished
    before, and the lock released: a run is written with SIGINT and SIGTERM held; an interrupt
    (``KeyboardInterrupt``, or SIGTERM turned into one) discards the runs in flight, stops the
    workers and raises :class:`SweepInterrupted`; an archive that cannot be written (disk full,
    I/O error; checked with :func:`require_free_space` before each run) stops the sweep with a
    :class:`SweepError`. A rerun computes only what is missing.
    """
    if out.is_dir():
        raise SweepError(f"{out} is a directory; --out expects the path of an .h5 archive")
    try:
        make_output_dir(out.parent)
    except OutputDirError as exc:
        raise SweepError(str(exc)) from None
    interrupted: KeyboardInterrupt | None = None
    write_error: str | None = None
    with archive_lock(out):
        created = not out.exists()
        try:
            archive = Archive(out, "a")
        except ArchiveError as exc:
            raise SweepError(str(exc)) from None

        try:
            with archive:
                finished = archive.completed_ids(include_failed=not retry_failed)
                # a run whose data are damaged is not done: it is recomputed and replaced
                damaged = archive.damaged(sorted(finished & {t.run_id for t in tasks}))
                todo = [t for t in tasks if t.run_id not in finished.difference(damaged)]
                summary = SweepSummary(total=len(tasks), skipped=len(tasks) - len(todo),
                                       damaged=damaged)  # fmt: skip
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
                            if outcome.result.warnings:
                                summary.warned.append((outcome.task, outcome.result.warnings))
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
        except BaseException:
            if created and not archive_runs(out):  # e.g. no Dask scheduler: leave no empty file
                out.unlink(missing_ok=True)
            raise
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
