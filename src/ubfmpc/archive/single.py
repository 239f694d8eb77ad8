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

from .layout import PathLike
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


def write_single_run(
    path: PathLike,
    result: RunResult,
    *,
    config: Mapping[str, Any],
    metrics: Mapping[str, Any],
) -> str:
    """Write a one-run archive atomically (``ubfmpc run``); replaces ``path``; returns the run_id.

    The archive is written to ``.<name>.tmp-<pid>`` beside ``path``, fsync'ed and renamed over
    ``path`` with ``os.replace``, so readers see the old file or the whole new one, never half.
    On any error the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with Archive(tmp, "w") as archive:
            rid = archive.add_run(result, config=config, metrics=metrics)
        with tmp.open("rb") as fh:
            os.fsync(fh.fileno())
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
