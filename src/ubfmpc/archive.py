"""The HDF5 results archive (docs/archive.md) — the only module that imports h5py.

One file holds one run (``ubfmpc run``, written by :func:`write_single_run`) or many
(``ubfmpc sweep``, appended through :class:`Archive`). Every other tool reads these files, so the
layout below is a contract; it may only grow by *adding* names.

Layout (``format_version = 1``)
-------------------------------
::

    / attrs: format = "ubfmpc-results", format_version = 1 (int64),
             ubfmpc_version (str, of the writer that created the file), created_utc (ISO 8601)
    /runs/<run_id>/                  run_id = first 16 hex digits of config_sha256
       attrs (str unless noted):
          name, status ("complete" | "failed"; written LAST), error ("" for complete runs),
          config_yaml (fully resolved), config_sha256 (64 hex digits), seed (int64),
          estimator, cost, git_commit (40 hex digits or "unknown"), git_dirty (bool),
          versions (JSON object: package → version), host, started_utc, finished_utc,
          wall_s (float64)
          additions: steps (int64, RunResult.steps), config_json (the canonical JSON that
          config_sha256 hashes), platform (platform.platform() of the writer);
          the plant (0.2): plant (its name), state_names, input_names, output_names,
          state_units, input_units, output_units (JSON lists of str), C (float64 (ny, n));
          runs without them are the paper's robot's (n = 6, nu = 4, ny = 3);
          mpc_solver (0.2): the MPC solver that ran, "qr" or "riccati" ("" before)
       t (T,)  w (T,ny)  x (T,n)  y (T,ny)  x_hat (T,n)  x_lo (T,n)  x_hi (T,n)  u (T,nu)
       A (T,n,n)  B (T,n,nu)  cost (T,)                    float64 (cost = RunResult.cost_J)
       timing/{model,controller,plant,estimator} (T,)      float64 seconds
       events/empty (T,)                                   int64
       metrics/<name>                                      one dataset per figure of merit:
                                                           0-d for scalars, else its array
       extras/<name>                                       addition: RunResult.extras, dtype kept
    /tables/<name>                   one compound (structured) dataset per table, see
                                     :data:`TABLE1_DTYPE` for ``table1``

Storage: every non-empty array of a run is chunked along time (≈256 KiB chunks), with the shuffle
filter, gzip level 4 and a Fletcher-32 checksum — all built into libhdf5, so any HDF5 reader
(h5py, pandas, MATLAB, h5dump) reads the files and a damaged chunk raises instead of returning
wrong numbers. Values are stored losslessly: float64 arrays round-trip bit for bit (−0.0, NaN
payloads, ±inf included).

Run identity. ``config_sha256 = sha256(canonical_json(config))`` of the fully resolved config
(a plain JSON-able dict that the caller passes beside the result); ``run_id`` is its first 16 hex
digits, so the stored ``config_sha256`` is exactly the digest the ``run_id`` truncates.

Crash safety (a writer killed with SIGKILL loses at most the run in flight).

1. A run group is visible to readers only once its ``status`` attribute is ``"complete"`` or
   ``"failed"``; readers ignore groups without it, and groups they cannot open.
2. :meth:`Archive.add_run` writes a run as an *unlinked* group — every dataset, every other
   attribute, flush, then ``status``, flush — and only then links it as ``/runs/<run_id>``
   (replacing an older group of that id) and flushes once more. The two big flushes write only
   new objects; the index of runs changes in the last flush alone, which touches a few small
   blocks.
3. While a run is written, libhdf5's metadata-cache evictions are off, so nothing but raw data
   in newly allocated space reaches the disk between flushes; archives are created with the
   file-space strategy "none" (freed space is never reused), so no write lands on bytes that
   the last flushed state still references.
4. Files keep the HDF5 1.8 superblock (version 2): with ``libver="latest"`` libhdf5 marks the
   superblock "open for writing" and a killed writer leaves a file nobody can open without
   ``h5clear``.

libhdf5 has no atomic commit, so a kill landing inside the last, small flush can in principle
still tear the index; that is the residual risk (none seen in 800 random kills of a writer
appending runs back to back). :func:`compact` copies the finished runs of an archive into a
clean file, dropping torn or stale groups and reclaiming the space of replaced runs. Single-run
files are written to a temporary file that is renamed into place, so readers never see one
half-written.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import importlib.metadata
import json
import math
import os
import platform
import socket
import subprocess
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Literal

import h5py
import numpy as np

from ubfmpc import __version__
from ubfmpc.loop import TIMING_PARTS, RunResult
from ubfmpc.plants.base import PlantInfo

FORMAT = "ubfmpc-results"
FORMAT_VERSION = 1
STATUSES = ("complete", "failed")

#: dataset name → (RunResult attribute, trailing shape in the plant's sizes n, nu, ny); the
#: leading dimension is T.
TRAJECTORIES: dict[str, tuple[str, tuple[str, ...]]] = {
    "t": ("t", ()),
    "w": ("w", ("ny",)),
    "x": ("x", ("n",)),
    "y": ("y", ("ny",)),
    "x_hat": ("x_hat", ("n",)),
    "x_lo": ("x_lo", ("n",)),
    "x_hi": ("x_hi", ("n",)),
    "u": ("u", ("nu",)),
    "A": ("A", ("n", "n")),
    "B": ("B", ("n", "nu")),
    "cost": ("cost_J", ()),
}

#: Run attributes that describe the plant (added in 0.2; JSON lists of str, ``C`` a float64
#: (ny, n) array). Archives written before hold runs of the paper's robot and lack them.
PLANT_ATTRS = (
    "state_names",
    "input_names",
    "output_names",
    "state_units",
    "input_units",
    "output_units",
)


def _trailing(shape: tuple[str, ...], info: PlantInfo) -> tuple[int, ...]:
    return tuple(int(getattr(info, size)) for size in shape)


@functools.cache
def _legacy_plant() -> PlantInfo:
    """The plant of a run archived before runs recorded theirs: the paper's robot."""
    from ubfmpc.plants import PKM

    return PlantInfo.of(PKM(), "pkm4rrr")


def _plant_attrs(info: PlantInfo) -> dict[str, Any]:
    attrs: dict[str, Any] = {"plant": _check_text("result.plant.name", info.name)}
    for name in PLANT_ATTRS:
        values = getattr(info, name)
        for v in values:
            _check_text(f"result.plant.{name}", v)
        attrs[name] = json.dumps(list(values), ensure_ascii=False)
    C = np.asarray(info.C, dtype=np.float64)
    if C.shape != (info.ny, info.n):
        raise ValueError(f"result.plant.C: expected shape ({info.ny}, {info.n}), got {C.shape}")
    attrs["C"] = C
    return attrs


def _read_plant(a: Any) -> PlantInfo:
    if "plant" not in a:
        return _legacy_plant()
    lists = {name: tuple(json.loads(_str(a[name]))) for name in PLANT_ATTRS}
    return PlantInfo(name=_str(a["plant"]), C=np.asarray(a["C"], dtype=float), **lists)


#: ``/tables/table1``: one row per estimator × cost × output. ``estimator``/``cost`` are
#: UTF-8 bytes (``b"ubf"``, ``b"incf"``), ``output`` is 1-based (y₁ … y₃ as in the paper's
#: Table I), ``mean``/``std`` over ``n`` seeds and ``paper`` (the paper's value, NaN where it
#: gives none) are in the metric's SI unit (m, rad) — not scaled by 10⁻³. Read it with
#: ``h5py.File(p)["tables/table1"][()]`` or ``pandas.DataFrame(that)``.
TABLE1_DTYPE = np.dtype(
    [
        ("estimator", "S16"),
        ("cost", "S16"),
        ("output", "<i8"),
        ("mean", "<f8"),
        ("std", "<f8"),
        ("n", "<i8"),
        ("paper", "<f8"),
    ]
)

_CHUNK_BYTES = 256 * 1024
_GZIP_LEVEL = 4
_GIT_TIMEOUT_S = 3.0
_PACKAGE_DIR = Path(__file__).resolve().parent
_VERSIONED = ("numpy", "scipy", "h5py", "highspy", "pydantic")

PathLike = str | os.PathLike[str]
MetricValue = np.ndarray | float | int | bool


class ArchiveError(Exception):
    """An archive cannot be read or written as asked; the message names the file, the problem
    and the way out."""


# --- run identity -------------------------------------------------------------------------------


def canonical_json(obj: Any) -> str:
    """The canonical JSON text of a resolved config: sorted keys, no whitespace, no NaN/inf."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def config_sha256(config_json: str) -> str:
    """sha256 (64 hex digits) of the canonical config JSON, stored as the ``config_sha256`` attr."""
    return hashlib.sha256(config_json.encode("utf-8")).hexdigest()


def run_id(config_json: str) -> str:
    """The run's identity: the first 16 hex digits of :func:`config_sha256`."""
    return config_sha256(config_json)[:16]


# --- provenance ---------------------------------------------------------------------------------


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


# --- values read back ---------------------------------------------------------------------------


@dataclass(frozen=True)
class StoredRun:
    """A finished run of an archive — the one record of a stored run.

    :func:`list_runs` gives its attributes, metrics, config, plant and provenance, with
    ``result = None`` (no trajectories read); :func:`load_run` adds ``result``, the equal
    :class:`RunResult` (bit-identical arrays). Metrics stored as 0-d datasets come back as
    Python scalars, others as arrays. ``config`` is the resolved config (``{}`` for a run
    written without ``config_json``); ``plant`` the run's plant (the robot for runs written
    before runs recorded it).
    """

    run_id: str
    name: str
    status: str
    error: str
    estimator: str
    cost: str
    seed: int
    steps: int
    config_sha256: str
    started_utc: str
    finished_utc: str
    wall_s: float
    metrics: dict[str, MetricValue]
    config: dict[str, Any]
    plant: PlantInfo
    provenance: Provenance
    result: RunResult | None = None

    @property
    def failed(self) -> bool:
        """True for a run that stopped with an error (``status == "failed"``)."""
        return self.status == "failed"

    @property
    def ubfmpc_version(self) -> str:
        """The version of ubfmpc that wrote the run."""
        return str(self.provenance.versions.get("ubfmpc", "?"))


@dataclass(frozen=True)
class Table:
    """A table of ``/tables``: rows as dicts (bytes decoded to str) and the dataset's attrs."""

    name: str
    rows: list[dict[str, Any]]
    attrs: dict[str, Any]


# --- validation (no IO) -------------------------------------------------------------------------


def _check_text(what: str, value: object) -> str:
    if not isinstance(value, str):
        raise TypeError(f"{what}: expected str, got {type(value).__name__}")
    if "\x00" in value:
        raise ValueError(f"{what}: HDF5 strings cannot hold NUL characters")
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ValueError(f"{what}: not encodable as UTF-8 ({exc.reason})") from None
    return value


def _sanitize_text(value: object) -> str:
    """Free-form diagnostics (``error``): escape what HDF5 cannot store instead of failing."""
    if not isinstance(value, str):
        raise TypeError(f"result.error: expected str, got {type(value).__name__}")
    value = value.replace("\x00", "\\x00")
    return value.encode("utf-8", "backslashreplace").decode("utf-8")


def _check_name(what: str, name: object) -> str:
    _check_text(what, name)
    assert isinstance(name, str)
    if not name or "/" in name or name in (".", ".."):
        raise ValueError(f"{what}: {name!r} is not a valid HDF5 member name (empty, '/' or '.')")
    return name


def _int64(what: str, value: object) -> np.int64:
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise TypeError(f"{what}: expected int, got {type(value).__name__}")
    if not -(2**63) <= int(value) < 2**63:
        raise ValueError(f"{what}: {value} does not fit in int64")
    return np.int64(value)


def _float_array(what: str, value: object, trailing: tuple[int, ...], T: int | None) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiub":
        raise TypeError(f"{what}: expected a real numeric array, got dtype {arr.dtype}")
    if arr.dtype.kind == "f" and arr.dtype.itemsize > 8:
        raise TypeError(f"{what}: dtype {arr.dtype} would lose precision as float64")
    arr = arr.astype(np.float64)
    if arr.ndim != 1 + len(trailing) or arr.shape[1:] != trailing:
        expected = "(T" + "".join(f", {n}" for n in trailing) + ")"
        raise ValueError(f"{what}: expected shape {expected}, got {arr.shape}")
    if T is not None and arr.shape[0] != T:
        raise ValueError(f"{what}: expected T = {T} samples (from t), got {arr.shape[0]}")
    return arr


def _numeric(what: str, value: object) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiubc":
        raise TypeError(f"{what}: expected numbers or booleans, got dtype {arr.dtype}")
    return arr.astype(arr.dtype.newbyteorder("="))


@dataclass(frozen=True)
class _Payload:
    """Everything one run group holds, validated before the file is touched."""

    run_id: str
    status: str
    attrs: dict[str, Any]
    arrays: dict[str, np.ndarray]
    metrics: dict[str, np.ndarray]


def _prepare(result: RunResult, config: Mapping[str, Any], metrics: Mapping[str, Any]) -> _Payload:
    if not isinstance(result, RunResult):
        raise TypeError(f"result: expected RunResult, got {type(result).__name__}")
    if not isinstance(config, Mapping):
        raise TypeError(
            f"config: expected the resolved config as a dict, got {type(config).__name__}"
        )
    if result.status not in STATUSES:
        raise ValueError(f"result.status: expected one of {STATUSES}, got {result.status!r}")
    try:
        cfg_json = canonical_json(dict(config))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"config: not representable as canonical JSON ({exc})") from None
    digest = config_sha256(cfg_json)
    prov = provenance()

    t = _float_array("result.t", result.t, (), None)
    T = t.shape[0]
    arrays: dict[str, np.ndarray] = {}
    info = result.plant
    if not isinstance(info, PlantInfo):
        raise TypeError(f"result.plant: expected PlantInfo, got {type(info).__name__}")
    for dset, (attr, shape) in TRAJECTORIES.items():
        trailing = _trailing(shape, info)
        arrays[dset] = _float_array(f"result.{attr}", getattr(result, attr), trailing, T)
    if not isinstance(result.timing, Mapping):
        raise TypeError("result.timing: expected a dict part → (T,) array")
    missing = [p for p in TIMING_PARTS if p not in result.timing]
    if missing:
        raise ValueError(f"result.timing: missing parts {missing} (expected {list(TIMING_PARTS)})")
    for part, value in result.timing.items():
        _check_name("result.timing key", part)
        arrays[f"timing/{part}"] = _float_array(f"result.timing[{part!r}]", value, (), T)
    events = np.asarray(result.events_empty)
    if events.dtype.kind not in "iub" or events.shape != (T,):
        raise ValueError(
            f"result.events_empty: expected an integer array of shape ({T},), "
            f"got {events.dtype} {events.shape}"
        )
    arrays["events/empty"] = events.astype(np.int64)
    if not isinstance(result.extras, Mapping):
        raise TypeError("result.extras: expected a dict name → array")
    for name, value in result.extras.items():
        _check_name("result.extras key", name)
        arrays[f"extras/{name}"] = _numeric(f"result.extras[{name!r}]", value)

    stored_metrics: dict[str, np.ndarray] = {}
    for name, value in metrics.items():
        _check_name("metrics key", name)
        stored_metrics[name] = _numeric(f"metrics[{name!r}]", value)

    attrs: dict[str, Any] = {
        "name": _check_text("result.name", result.name),
        "error": _sanitize_text(result.error),
        "config_yaml": _check_text("result.config_yaml", result.config_yaml),
        "config_sha256": digest,
        "config_json": cfg_json,
        "seed": _int64("result.seed", result.seed),
        "estimator": _check_text("result.estimator", result.estimator),
        "cost": _check_text("result.cost", result.cost),
        "git_commit": prov.git_commit,
        "git_dirty": np.bool_(prov.git_dirty),
        "versions": json.dumps(prov.versions, sort_keys=True),
        "host": prov.host,
        "platform": prov.platform,
        "started_utc": _check_text("result.started_utc", result.started_utc),
        "finished_utc": _check_text("result.finished_utc", result.finished_utc),
        "wall_s": np.float64(result.wall_s),
        "steps": _int64("result.steps", result.steps),
        "mpc_solver": _check_text("result.mpc_solver", result.mpc_solver),
        **_plant_attrs(info),
    }
    return _Payload(digest[:16], result.status, attrs, arrays, stored_metrics)


# --- low-level HDF5 -----------------------------------------------------------------------------


def _write_array(group: Any, name: str, arr: np.ndarray) -> None:
    """One dataset: chunked along axis 0, shuffle + gzip + Fletcher-32, unless empty or 0-d."""
    if arr.ndim == 0 or arr.size == 0:
        group.create_dataset(name, data=arr)
        return
    row_bytes = max(1, arr.itemsize * math.prod(arr.shape[1:]))
    rows = max(1, min(arr.shape[0], _CHUNK_BYTES // row_bytes))
    group.create_dataset(
        name,
        data=arr,
        chunks=(rows, *arr.shape[1:]),
        compression="gzip",
        compression_opts=_GZIP_LEVEL,
        shuffle=True,
        fletcher32=True,
    )


def _commit_status(group: Any, status: str) -> None:
    """Mark a fully written run group as existing (the last write of :meth:`Archive.add_run`)."""
    group.attrs["status"] = status


def _str(value: Any) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _str(value[()])
    return str(value)


def _status_of(runs: Any, rid: str) -> str | None:
    """The status of ``runs[rid]``; None when unset, unknown or unreadable (a torn write)."""
    try:
        status = _str(runs[rid].attrs["status"])
    except Exception:
        return None
    return status if status in STATUSES else None


@contextlib.contextmanager
def _no_evictions(file: Any) -> Iterator[None]:
    """Keep dirty metadata in memory until the next flush, so a kill cannot tear what is on disk.

    libhdf5 only lets evictions be disabled with adaptive cache resizing off; the original cache
    configuration is restored afterwards (the caller flushes first, so nothing is dirty then).
    """
    try:
        original = file.id.get_mdc_config()
        config = file.id.get_mdc_config()
        config.incr_mode = 0  # H5C_incr__off
        config.flash_incr_mode = 0  # H5C_flash_incr__off
        config.decr_mode = 0  # H5C_decr__off
        config.evictions_enabled = False
        file.id.set_mdc_config(config)
    except Exception:  # a driver without a metadata cache: nothing to protect
        yield
        return
    try:
        yield
    finally:
        with contextlib.suppress(Exception):
            file.id.set_mdc_config(original)


def _has_hdf5_signature(path: Path) -> bool:
    """The HDF5 signature at byte 0, 512, 1024, 2048, … (where a superblock may start)."""
    signature = b"\x89HDF\r\n\x1a\n"
    size = path.stat().st_size
    with path.open("rb") as fh:
        offset = 0
        while offset + len(signature) <= size:
            fh.seek(offset)
            if fh.read(len(signature)) == signature:
                return True
            offset = 512 if offset == 0 else offset * 2
    return False


def _open_existing(path: Path, mode: Literal["r", "r+"]) -> Any:
    if not path.exists():
        raise ArchiveError(
            f"{path}: no such file; check the path, or create it with `ubfmpc run` or "
            "`ubfmpc sweep`"
        )
    if not path.is_file():
        raise ArchiveError(f"{path}: is not a file; give the path of a .h5 archive")
    if not _has_hdf5_signature(path):
        raise ArchiveError(
            f"{path}: not an HDF5 file (no HDF5 signature); give the path of a ubfmpc .h5 archive"
        )
    try:
        file = h5py.File(path, mode)
    except OSError as exc:
        text = str(exc)
        if "truncated" in text:
            raise ArchiveError(
                f"{path}: truncated HDF5 file (shorter than its header says: {text}); it was cut "
                "while being copied or written — copy it again, or redo the run"
            ) from None
        if "lock" in text:
            raise ArchiveError(
                f"{path}: locked by another process (a running `ubfmpc sweep`?); wait for it to "
                "finish, or read a copy of the file"
            ) from None
        raise ArchiveError(
            f"{path}: cannot be opened as HDF5 ({text}); the file is damaged — copy it again, "
            "or redo the run"
        ) from None
    try:
        _check_root(file, path)
    except BaseException:
        file.close()
        raise
    return file


def _check_root(file: Any, path: Path) -> None:
    fmt = file.attrs.get("format")
    if fmt is None or _str(fmt) != FORMAT:
        what = "no root attribute 'format'" if fmt is None else f"format = {_str(fmt)!r}"
        raise ArchiveError(
            f"{path}: an HDF5 file of another program, not a ubfmpc archive ({what}, expected "
            f"{FORMAT!r}); give the path of a file written by `ubfmpc run` or `ubfmpc sweep`"
        )
    version = file.attrs.get("format_version")
    try:
        number = int(version)
    except (TypeError, ValueError):
        raise ArchiveError(
            f"{path}: ubfmpc archive with an unreadable format_version ({version!r}); the file is "
            "damaged or was not written by ubfmpc"
        ) from None
    if number > FORMAT_VERSION:
        raise ArchiveError(
            f"{path}: written by a newer ubfmpc (format_version {number} > {FORMAT_VERSION}); "
            "upgrade ubfmpc"
        )
    if number < 1:
        raise ArchiveError(f"{path}: invalid format_version {number}; the file is damaged")


def _create(path: Path, *, overwrite: bool) -> Any:
    try:
        file = h5py.File(path, "w" if overwrite else "w-", fs_strategy="none")
    except OSError as exc:
        raise ArchiveError(
            f"{path}: cannot create the archive ({exc}); check the directory"
        ) from None
    file.attrs["format"] = FORMAT
    file.attrs["format_version"] = np.int64(FORMAT_VERSION)
    file.attrs["ubfmpc_version"] = __version__
    file.attrs["created_utc"] = utc_now()
    file.create_group("runs")
    file.flush()
    return file


def _read_metrics(group: Any) -> dict[str, MetricValue]:
    out: dict[str, MetricValue] = {}
    if "metrics" not in group:
        return out
    for name, dset in group["metrics"].items():
        value = dset[()]
        out[name] = value.item() if isinstance(value, np.generic) else np.asarray(value)
    return out


def _read_group_arrays(group: Any, sub: str) -> dict[str, np.ndarray]:
    if sub not in group:
        return {}
    return {name: np.asarray(dset[()]) for name, dset in group[sub].items()}


# --- the archive --------------------------------------------------------------------------------


class Archive:
    """An open ubfmpc archive.

    Parameters
    ----------
    path : str or PathLike
    mode : ``"r"`` read only; ``"a"`` read and append, creating the file if missing; ``"w"``
        create a new, empty archive, replacing any file at ``path``.

    Only one process may write an archive (the sweep's driving process); libhdf5's file lock
    keeps others out while it is open. Use as a context manager, or :func:`open_archive`.
    """

    def __init__(self, path: PathLike, mode: Literal["r", "a", "w"] = "r") -> None:
        self.path = Path(path)
        self.mode = mode
        if mode == "r":
            self._file = _open_existing(self.path, "r")
        elif mode == "a":
            if self.path.exists():
                self._file = _open_existing(self.path, "r+")
            else:
                self._file = _create(self.path, overwrite=False)
        elif mode == "w":
            self._file = _create(self.path, overwrite=True)
        else:
            raise ValueError(f"mode: expected 'r', 'a' or 'w', got {mode!r}")

    # context manager and closing
    def __enter__(self) -> Archive:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Flush (when writable) and close the file; closing twice is harmless."""
        if self._file.id.valid:
            self._file.close()

    def __repr__(self) -> str:
        return f"Archive({str(self.path)!r}, mode={self.mode!r})"

    # reading
    def _runs(self) -> Any:
        return self._file.get("runs", {})

    def run_ids(self, *, include_failed: bool = True) -> list[str]:
        """Ids of the finished runs (complete, and failed unless ``include_failed=False``), sorted.

        Runs without a final ``status`` (half-written by a killed writer) or whose group cannot
        be opened (torn by a writer killed inside a flush) are not listed.
        """
        wanted = STATUSES if include_failed else ("complete",)
        runs = self._runs()
        try:
            names = list(runs)
        except Exception as exc:
            raise ArchiveError(
                f"{self.path}: the index of runs is damaged ({exc}); the file was torn by a "
                "killed writer and cannot be read — redo the sweep into a new file"
            ) from None
        return sorted(rid for rid in names if _status_of(runs, rid) in wanted)

    def completed_ids(self, *, include_failed: bool = True) -> set[str]:
        """Ids a resumed sweep skips: runs with status complete (and failed, by default)."""
        return set(self.run_ids(include_failed=include_failed))

    def list_runs(self) -> list[StoredRun]:
        """Every finished run (complete or failed) without its trajectories, by run_id."""
        infos = []
        runs = self._runs()
        for rid in self.run_ids():
            try:
                infos.append(self._record(rid, runs[rid]))
            except Exception:  # a torn group that still carries a status: not a result
                continue
        return infos

    def _record(self, rid: str, g: Any, result: RunResult | None = None) -> StoredRun:
        a = g.attrs
        prov = Provenance(
            git_commit=_str(a["git_commit"]),
            git_dirty=bool(a["git_dirty"]),
            versions=json.loads(_str(a["versions"])),
            host=_str(a["host"]),
            platform=_str(a.get("platform", "")),
        )
        return StoredRun(
            run_id=rid,
            name=_str(a["name"]),
            status=_str(a["status"]),
            error=_str(a["error"]),
            estimator=_str(a["estimator"]),
            cost=_str(a["cost"]),
            seed=int(a["seed"]),
            steps=int(a.get("steps", 0)),
            config_sha256=_str(a["config_sha256"]),
            started_utc=_str(a["started_utc"]),
            finished_utc=_str(a["finished_utc"]),
            wall_s=float(a["wall_s"]),
            metrics=_read_metrics(g),
            config=json.loads(_str(a["config_json"])) if "config_json" in a else {},
            plant=result.plant if result is not None else _read_plant(a),
            provenance=prov,
            result=result,
        )

    def _group(self, rid: str) -> Any:
        runs = self._runs()
        if rid not in runs:
            known = self.run_ids()
            hint = f"it holds {len(known)} finished run(s)" + (
                f", e.g. {', '.join(known[:3])}" if known else ""
            )
            raise ArchiveError(
                f"{self.path}: no run {rid!r} ({hint}); `ubfmpc show {self.path}` lists them"
            )
        if _status_of(runs, rid) is None:
            raise ArchiveError(
                f"{self.path}: run {rid!r} is incomplete (its writer stopped before marking it "
                "complete), so it is not a result; a resumed `ubfmpc sweep` redoes it"
            )
        return runs[rid]

    def load_run(self, rid: str) -> StoredRun:
        """The finished run ``rid``: an equal RunResult (bit-identical arrays) and its metrics."""
        g = self._group(rid)
        try:
            return self._load(rid, g)
        except (KeyError, OSError, ValueError) as exc:
            raise ArchiveError(
                f"{self.path}: run {rid!r} is damaged ({exc}); redo the run"
            ) from None

    def _load(self, rid: str, g: Any) -> StoredRun:
        a = g.attrs
        arrays = {name: np.asarray(g[name][()]) for name in TRAJECTORIES}
        result = RunResult(
            name=_str(a["name"]),
            estimator=_str(a["estimator"]),
            cost=_str(a["cost"]),
            seed=int(a["seed"]),
            config_yaml=_str(a["config_yaml"]),
            plant=_read_plant(a),
            **{attr: arrays[dset] for dset, (attr, _) in TRAJECTORIES.items()},
            timing=_read_group_arrays(g, "timing"),
            events_empty=np.asarray(g["events/empty"][()]),
            extras=_read_group_arrays(g, "extras"),
            status=_str(a["status"]),
            error=_str(a["error"]),
            steps=int(a.get("steps", 0)),
            mpc_solver=_str(a.get("mpc_solver", "")),
            started_utc=_str(a["started_utc"]),
            finished_utc=_str(a["finished_utc"]),
            wall_s=float(a["wall_s"]),
        )
        return self._record(rid, g, result)

    # writing
    def _writable(self) -> Any:
        if self.mode == "r":
            raise ArchiveError(f"{self.path}: opened read-only; open it with mode 'a' to write")
        return self._file

    def add_run(
        self,
        result: RunResult,
        *,
        config: Mapping[str, Any],
        metrics: Mapping[str, Any],
        replace: bool = False,
    ) -> str:
        """Write one run as ``/runs/<run_id>``, mark it finished last, flush; return the run_id.

        ``config`` is the fully resolved config as a plain dict; its canonical JSON gives the
        run_id and config_sha256. A half-written group of the same id (a killed writer's) is
        deleted and rewritten; a finished one (complete or failed) is an error unless
        ``replace=True``. The run is written as an unlinked group, flushed, its ``status`` set
        and flushed, and only then linked as ``/runs/<run_id>`` (replacing an old group) in a
        last, small flush; if writing fails, nothing is linked and the error is re-raised.
        The space of a deleted group is not reused (see the module docstring); :func:`compact`
        reclaims it.
        """
        file = self._writable()
        payload = _prepare(result, config, metrics)
        rid = payload.run_id
        runs = file.require_group("runs")
        if rid in runs:
            status = _status_of(runs, rid)
            if status is not None and not replace:
                raise ArchiveError(
                    f"{self.path}: run {rid} ({payload.attrs['name']}, seed "
                    f"{payload.attrs['seed']}) already exists with status {status!r}; pass "
                    "replace=True to overwrite it"
                )
        with _no_evictions(file):
            # Stage the run as an anonymous (unlinked) group: the big flush below writes only
            # new objects, so a kill inside it leaves unreachable bytes and an intact index.
            g = h5py.Group(h5py.h5g.create(file.id, None))
            for name, arr in payload.arrays.items():
                _write_array(g, name, arr)
            if "extras" not in g:
                g.create_group("extras")
            metrics_group = g.create_group("metrics")
            for name, arr in payload.metrics.items():
                metrics_group.create_dataset(name, data=arr)
            for key, value in payload.attrs.items():
                g.attrs[key] = value
            file.flush()
            _commit_status(g, payload.status)
            file.flush()
            # Publish: swap the link /runs/<rid> in one small flush.
            if rid in runs:
                try:
                    del runs[rid]
                except Exception as exc:
                    raise ArchiveError(
                        f"{self.path}: the old group of run {rid} is damaged ({exc}) and "
                        "libhdf5 cannot remove it; copy the finished runs into a fresh file "
                        f"with `ubfmpc.archive.compact({str(self.path)!r}, <new path>)` and "
                        "resume there"
                    ) from None
            runs[rid] = g
            file.flush()
        return rid

    def write_table(
        self,
        name: str,
        rows: Sequence[Mapping[str, Any]],
        *,
        attrs: Mapping[str, Any] | None = None,
    ) -> None:
        """Write ``/tables/<name>`` as one compound dataset, replacing a previous one.

        Columns are the rows' keys (all rows alike). ``table1`` uses :data:`TABLE1_DTYPE`;
        other tables get str → UTF-8 bytes ``S<n>``, int → int64, float → float64,
        bool → bool. ``attrs`` (str/number values) annotate the dataset, e.g. units.
        """
        file = self._writable()
        _check_name("table name", name)
        table = _table_array(name, rows)
        tables = file.require_group("tables")
        if name in tables:
            del tables[name]
        dset = tables.create_dataset(name, data=table)
        dset.attrs["created_utc"] = utc_now()
        for key, value in (attrs or {}).items():
            dset.attrs[key] = value
        file.flush()

    def read_table(self, name: str) -> Table:
        """``/tables/<name>`` as rows of Python values (bytes decoded)."""
        if "tables" not in self._file or name not in self._file["tables"]:
            raise ArchiveError(
                f"{self.path}: no table {name!r}; `ubfmpc report {self.path}` writes table1"
            )
        dset = self._file["tables"][name]
        data = dset[()]
        rows = []
        for rec in data:
            row: dict[str, Any] = {}
            for col in data.dtype.names:
                value = rec[col]
                row[col] = _str(value) if isinstance(value, bytes) else np.asarray(value).item()
            rows.append(row)
        return Table(name, rows, {k: _attr_value(v) for k, v in dset.attrs.items()})


def _attr_value(value: Any) -> Any:
    if isinstance(value, bytes | str):
        return _str(value)
    if isinstance(value, np.generic):
        return value.item()
    return value


def _table_array(name: str, rows: Sequence[Mapping[str, Any]]) -> np.ndarray:
    if name == "table1":
        dtype = TABLE1_DTYPE
        expected = set(dtype.names or ())
        for i, row in enumerate(rows):
            if set(row) != expected:
                raise ValueError(
                    f"table1 row {i}: expected columns {list(dtype.names or ())}, got {list(row)}"
                )
    else:
        if not rows:
            raise ValueError(f"table {name!r}: no rows (the column types come from the rows)")
        columns = list(rows[0])
        for i, row in enumerate(rows):
            if list(row) != columns:
                raise ValueError(f"table {name!r} row {i}: columns {list(row)} != {columns}")
        dtype = np.dtype(
            [(col, _column_dtype(name, col, [r[col] for r in rows])) for col in columns]
        )
    out = np.zeros(len(rows), dtype=dtype)
    for i, row in enumerate(rows):
        for col in dtype.names or ():
            value = row[col]
            if isinstance(value, str):
                value = value.encode("utf-8")
                if len(value) > dtype[col].itemsize:
                    raise ValueError(f"table {name!r} row {i}: {col} {value!r} is too long")
            out[i][col] = value
    return out


def _column_dtype(table: str, col: str, values: list[Any]) -> np.dtype:
    if all(isinstance(v, str) for v in values):
        return np.dtype(f"S{max(1, *(len(v.encode('utf-8')) for v in values))}")
    if all(isinstance(v, bool | np.bool_) for v in values):
        return np.dtype(bool)
    if all(isinstance(v, int | np.integer) and not isinstance(v, bool) for v in values):
        return np.dtype("<i8")
    if all(isinstance(v, int | float | np.integer | np.floating) for v in values):
        return np.dtype("<f8")
    raise TypeError(f"table {table!r} column {col!r}: values must be all str, bool or numbers")


# --- module-level helpers -----------------------------------------------------------------------


def compact(source: PathLike, dest: PathLike) -> list[str]:
    """Copy the finished runs and the tables of ``source`` into a new archive ``dest``.

    The way out of a damaged or bloated archive: half-written and torn run groups are left
    behind, the space of deleted runs is reclaimed. ``dest`` is written atomically (temporary
    file, then rename) and may not be ``source``. Returns the copied run ids.
    """
    source, dest = Path(source), Path(dest)
    if dest.resolve() == source.resolve():
        raise ValueError("compact: dest must differ from source")
    tmp = dest.with_name(f".{dest.name}.tmp-{os.getpid()}")
    try:
        with Archive(source, "r") as src, Archive(tmp, "w") as out:
            for key in ("ubfmpc_version", "created_utc"):
                if key in src._file.attrs:
                    out._file.attrs[key] = src._file.attrs[key]
            ids = src.run_ids()
            for rid in ids:
                src._file.copy(src._file["runs"][rid], out._file["runs"], name=rid)
            if "tables" in src._file:
                src._file.copy(src._file["tables"], out._file, name="tables")
            out._file.flush()
        os.replace(tmp, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise
    return ids


def open_archive(path: PathLike, mode: Literal["r", "a", "w"] = "a") -> Archive:
    """Open (by default: for appending, creating it if missing) an archive; a context manager."""
    return Archive(path, mode)


@contextlib.contextmanager
def _reading(source: PathLike | Archive) -> Iterator[Archive]:
    if isinstance(source, Archive):
        yield source
    else:
        with Archive(source, "r") as archive:
            yield archive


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


def list_runs(source: PathLike | Archive) -> list[StoredRun]:
    """The finished runs (complete or failed; see ``StoredRun.failed``) of an archive, without
    their trajectories (``result = None``)."""
    with _reading(source) as archive:
        return archive.list_runs()


def completed_ids(source: PathLike | Archive, *, include_failed: bool = True) -> set[str]:
    """Run ids with status complete (and failed, by default) — what a resumed sweep skips."""
    with _reading(source) as archive:
        return archive.completed_ids(include_failed=include_failed)


def load_run(source: PathLike | Archive, rid: str) -> StoredRun:
    """Load finished run ``rid``; :class:`ArchiveError` if it is missing or incomplete."""
    with _reading(source) as archive:
        return archive.load_run(rid)


def load_result(source: PathLike | Archive, rid: str) -> RunResult:
    """The trajectories of run ``rid`` (:attr:`StoredRun.result` of :func:`load_run`)."""
    result = load_run(source, rid).result
    assert result is not None  # load_run always reads them
    return result


def read_table(source: PathLike | Archive, name: str = "table1") -> Table:
    """A table of ``/tables`` (default ``table1``)."""
    with _reading(source) as archive:
        return archive.read_table(name)
