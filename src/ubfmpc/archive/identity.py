"""Run identity and provenance: the canonical JSON of a resolved config, its sha256 and run id, and
where a run was written (git commit, package versions, host).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import importlib.metadata
import json
import os
import platform
import socket
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import h5py

from ubfmpc.estimators import ESTIMATORS
from ubfmpc.version import __version__

_GIT_TIMEOUT_S = 3.0


_PACKAGE_DIR = Path(__file__).resolve().parent


_VERSIONED = ("numpy", "scipy", "h5py", "highspy", "pydantic")


def canonical_json(obj: Any) -> str:
    """The canonical JSON text of a resolved config: sorted keys, no whitespace, no NaN/inf."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


#: Estimators whose ``estimator.<kind>`` section every run's identity hashes, used or not: those
#: whose sections ubfmpc 0.2 already had (dropping them now would change every existing run id).
HASHED_SECTIONS = ("ubf", "win")


@functools.cache
def _default_section(kind: str) -> dict[str, Any]:
    """``estimator.<kind>`` at its defaults, as resolved-config data."""
    return dataclasses.asdict(ESTIMATORS[kind].Options())


def identity_config(config: Mapping[str, Any]) -> dict[str, Any]:
    """The resolved config as its run identity sees it (docs/archive.md, "Run identity").

    Rule: a key whose value is the neutral default of a feature that is off is left out, so that
    a new feature does not change the id of any existing run. The keys of this rule, all of them:

    - ``estimator.<kind>`` of an estimator the run does not use (``kind ≠ estimator.kind``) when
      the section is at its defaults — for every kind except those of :data:`HASHED_SECTIONS`.

    (``plant.params.state_bound: null``, ``controller.constraints: []`` and
    ``controller.u_prev: null`` are left out of the resolved config itself, by its schema.)
    """
    est = config.get("estimator")
    if not isinstance(est, Mapping):
        return dict(config)
    unused = [
        kind
        for kind in ESTIMATORS
        if kind not in HASHED_SECTIONS
        and kind != est.get("kind")
        and kind in est
        and est[kind] == _default_section(kind)
    ]
    if not unused:
        return dict(config)
    return {**config, "estimator": {k: v for k, v in est.items() if k not in unused}}


def identity_json(config: Mapping[str, Any]) -> str:
    """The canonical JSON a run's identity hashes: that of :func:`identity_config`."""
    return canonical_json(identity_config(config))


def config_sha256(config_json: str) -> str:
    """sha256 (64 hex digits) of the canonical config JSON, stored as the ``config_sha256`` attr."""
    return hashlib.sha256(config_json.encode("utf-8")).hexdigest()


def run_id(config_json: str) -> str:
    """The run's identity: the first 16 hex digits of :func:`config_sha256`."""
    return config_sha256(config_json)[:16]


@dataclass(frozen=True)
class Provenance:
    """Where a run was written: ubfmpc's git state, package versions and the host.

    ``git_dirty`` is meaningful only when ``git_commit != "unknown"`` (it is False otherwise);
    it ignores untracked files.
    """

    git_commit: str
    git_dirty: bool
    versions: dict[str, str]
    host: str
    platform: str = ""


def _git(*args: str) -> str | None:
    """``git args`` in the package directory, stdout or None (no git, not a checkout, timeout)."""
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}  # never take index.lock from a reader
    try:
        done = subprocess.run(
            ["git", *args],
            cwd=_PACKAGE_DIR,
            capture_output=True,
            text=True,
            timeout=_GIT_TIMEOUT_S,
            check=False,
            env=env,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@functools.cache
def provenance() -> Provenance:
    """The writer's provenance, computed once per process.

    The commit is that of the git checkout holding this package's source, and only if the
    package is tracked there (an install inside some other repository's ignored ``.venv`` is
    "unknown"). Versions come from ``importlib.metadata``; missing packages are omitted.
    """
    commit = _git("rev-parse", "HEAD")
    tracked = commit is not None and _git("ls-files", "--error-unmatch", "--", "__init__.py")
    if commit and tracked:
        status = _git("status", "--porcelain", "--untracked-files=no")
        git_commit, dirty = commit, bool(status)
    else:
        git_commit, dirty = "unknown", False
    versions = {"python": platform.python_version(), "ubfmpc": __version__}
    for dist in _VERSIONED:
        with contextlib.suppress(importlib.metadata.PackageNotFoundError):
            versions[dist] = importlib.metadata.version(dist)
    versions["hdf5"] = h5py.version.hdf5_version
    host = socket.gethostname() or platform.node() or "unknown"
    return Provenance(git_commit, dirty, versions, host, platform.platform())


def utc_now() -> str:
    """The current time, UTC, ISO 8601 with milliseconds (``2024-05-01T12:00:00.000+00:00``)."""
    return datetime.now(UTC).isoformat(timespec="milliseconds")
