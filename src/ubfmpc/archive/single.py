"""Single-run archives (``ubfmpc run``): written to a temporary file and renamed into place, so a
reader sees all or nothing.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from ubfmpc.loop import RunResult

from .layout import ArchiveExistsError, PathLike
from .store import Archive


def save_run(
    target: PathLike | Archive,
    result: RunResult,
    *,
    config: Mapping[str, Any],
    metrics: Mapping[str, Any],
    replace: bool = False,
) -> str:
    """Append one run to an archive (an open :class:`Archive` or a path, created if missing)."""
    if isinstance(target, Archive):
        return target.add_run(result, config=config, metrics=metrics, replace=replace)
    with Archive(target, "a") as archive:
        return archive.add_run(result, config=config, metrics=metrics, replace=replace)


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove ``.<name>.tmp-<pid>`` files beside ``path`` whose writer process is gone (a run
    killed while it wrote its archive); returns what was removed."""
    removed = []
    for tmp in path.parent.glob(f".{path.name}.tmp-*"):
        pid = tmp.name.rpartition("-")[2]
        if not pid.isdigit():
            continue
        try:
            os.kill(int(pid), 0)  # the writer is alive: its file is not ours to remove
        except ProcessLookupError:
            tmp.unlink(missing_ok=True)
            removed.append(tmp)
        except PermissionError:  # alive, another user's
            continue
    return removed


def occupant(path: PathLike, run_id: str) -> str | None:
    """What the file at ``path`` holds that an archive of run ``run_id`` must not silently
    replace, as the end of a sentence that starts with the path; ``None`` when there is no file
    or it is a single-run archive of that very run (recomputing the same run replaces it)."""
    from .layout import ArchiveError
    from .store import _has_hdf5_signature, list_runs

    path = Path(path)
    if not path.exists():
        return None
    if path.is_dir():
        return "is a directory, not an archive"
    if not _has_hdf5_signature(path):
        return "is not an HDF5 file, so not a ubfmpc archive (a text or other file)"
    try:
        ids = {r.run_id for r in list_runs(path)}
    except ArchiveError as exc:  # its message starts with the path and ends with a way out
        return "is not this run's archive: " + str(exc).removeprefix(f"{path}: ").split(";")[0]
    if ids == {run_id}:
        return None
    if len(ids) > 1:
        return f"is a ubfmpc archive of {len(ids)} runs (a sweep's?), not this run's"
    if not ids:
        return "is a ubfmpc archive that holds no finished run"
    return "already holds another run (a different config)"


def check_replace(path: PathLike, run_id: str) -> None:
    """Refuse (:class:`ArchiveExistsError`) to replace ``path`` unless it is missing or holds
    exactly the run ``run_id`` (recomputing the same run replaces it)."""
    what = occupant(path, run_id)
    if what is not None:
        raise ArchiveExistsError(
            f"{path} {what}; pass --force (in Python: force=True) to replace it, or keep both: "
            "--out DIR or another `name` (in Python: another path)"
        )


def write_single_run(
    path: PathLike,
    result: RunResult,
    *,
    config: Mapping[str, Any],
    metrics: Mapping[str, Any],
    force: bool = True,
) -> str:
    """Write a one-run archive atomically (``ubfmpc run``); returns the run_id.

    The archive is written to ``.<name>.tmp-<pid>`` beside ``path`` and fsync'ed, then published:
    with ``force``, renamed over ``path`` (``os.replace``); without, linked to ``path``
    exclusively (``os.link`` fails if the name exists), and only if ``path`` then holds the same
    run is it replaced — so two writers that both passed an earlier check cannot silently replace
    each other's different runs: the second gets :class:`ArchiveExistsError`, as does a file at
    ``path`` that is no archive of this run (a sweep's archive, a text file). Readers see the old
    file or the whole new one, never half. On any error the temporary file is removed and
    ``path`` is left untouched.
    """
    path = Path(path)
    remove_stale_temporaries(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with Archive(tmp, "w") as archive:
            rid = archive.add_run(result, config=config, metrics=metrics)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
        if force:
            os.replace(tmp, path)
        else:
            try:
                os.link(tmp, path)  # exclusive: fails if another writer published first
                tmp.unlink()
            except FileExistsError:
                check_replace(path, rid)
                os.replace(tmp, path)  # the same run, recomputed
            except OSError:  # a file system without hard links: check, then rename
                check_replace(path, rid)
                os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    with contextlib.suppress(OSError):  # make the rename durable; not all systems allow it
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    return rid
