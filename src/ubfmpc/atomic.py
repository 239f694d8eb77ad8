"""Every file ubfmpc writes appears whole or not at all: written beside its path under a temporary
name, then renamed over it.

The temporary is ``.<name>.tmp-<pid>`` in the same directory (a rename within one file system
is atomic), so a reader sees the old file or the whole new one, never half of it, and a writer
that is killed leaves a file whose pid names it: :func:`remove_stale_temporaries` removes those
whose process is gone. On any error — Ctrl-C included — the temporary is removed and the path
is left as it was.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO


def temporary_for(path: Path) -> Path:
    """The temporary name beside ``path`` that this process writes it under."""
    return path.with_name(f".{path.name}.tmp-{os.getpid()}")


@contextlib.contextmanager
def atomic_path(path: Path, publish: Callable[[Path, Path], None] | None = None) -> Iterator[Path]:
    """The temporary path to write ``path``'s content to; when the block ends it is published
    (``publish(tmp, path)``, by default ``os.replace``, looked up then: a rename over ``path``);
    on any error it is removed."""
    tmp = temporary_for(path)
    tmp.unlink(missing_ok=True)  # a leftover of this very pid (a reused pid after a kill)
    try:
        yield tmp
        (os.replace if publish is None else publish)(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A new binary file for ``path``, published whole when the block ends (:func:`atomic_path`);
    created with the umask's file mode (unlike ``mkstemp``'s 0600)."""
    with atomic_path(path) as tmp, open(tmp, "xb") as fh:
        yield fh


def write_text(path: Path, text: str) -> Path:
    """``text`` (UTF-8) to ``path`` atomically; returns ``path``."""
    with atomic_file(path) as fh:
        fh.write(text.encode("utf-8"))
    return path


class OutputDirError(ValueError):
    """Results cannot be written where asked: the path is a file, or the directory cannot be
    created or written."""


def make_output_dir(path: str | os.PathLike[str]) -> Path:
    """The one rule of every command that writes results (``run``, ``sweep``, ``report``):
    ``path`` is created if missing, with its parents, and proved writable by creating and
    removing a probe file in it (permissions, ACLs or a read-only mount: whatever the system
    says); else :class:`OutputDirError`, one line naming what is wrong and the way out."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise OutputDirError(
            f"output directory {out} is a file, not a directory; choose another (--out)"
        )
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = temporary_for(out / ".ubfmpc-write-probe")
        os.close(os.open(probe, os.O_CREAT | os.O_WRONLY | os.O_TRUNC, 0o600))
        probe.unlink()
    except NotADirectoryError:  # a file where one of its parents should be
        raise OutputDirError(
            f"output directory {out} cannot be created: a file is in its path; choose another "
            "(--out)"
        ) from None
    except OSError as exc:
        raise OutputDirError(
            f"output directory {out} is not writable ({exc.strerror or exc}); choose a writable "
            "one (--out)"
        ) from None
    return out


def remove_stale_temporaries(path: Path) -> list[Path]:
    """Remove the temporaries of ``path`` (``.<name>.tmp-<pid>``) whose writer process is gone
    (killed while it wrote); returns what was removed."""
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
