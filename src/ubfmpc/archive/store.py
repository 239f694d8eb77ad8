"""The HDF5 store: :class:`Archive` (append runs crash-safely, list and load them, tables), and the
module-level readers.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import math
import os
import re
import warnings
from collections.abc import Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import h5py
import numpy as np

from ubfmpc.loop import TIMING_PARTS, RunResult
from ubfmpc.metrics import COMPONENTS, is_scalar
from ubfmpc.version import __version__

from ..atomic import atomic_path
from .identity import Provenance, utc_now
from .layout import (
    _CHUNK_BYTES,
    _GZIP_LEVEL,
    FORMAT,
    FORMAT_VERSION,
    STATUSES,
    TABLE1_DTYPE,
    TRAJECTORIES,
    ArchiveError,
    MetricValue,
    PathLike,
    StoredRun,
    Table,
    _check_name,
    _prepare,
    _read_plant,
    _str,
    _trailing,
    constraints_of,
)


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
        if re.search(r"\b(unable to lock|file locking|locked)\b", text, re.IGNORECASE):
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


def _check_metrics(metrics: Mapping[str, Any], plant: Any) -> None:
    """Every metric numeric, the vector ones of the run's own sizes; ValueError otherwise."""
    for name, value in metrics.items():
        arr = np.asarray(value)
        if arr.dtype.kind not in "fiubc":
            raise ValueError(f"metric {name} has dtype {arr.dtype}, not a number")
        if is_scalar(name) and arr.ndim != 0:
            raise ValueError(f"metric {name} has shape {arr.shape}, not a single number")
        attr = COMPONENTS.get(name)
        if attr is not None and arr.shape != (len(getattr(plant, attr)),):
            want = len(getattr(plant, attr))
            raise ValueError(f"metric {name} has shape {arr.shape}, not ({want},) ({attr})")


def _check_shapes(shapes: Mapping[str, tuple[int, ...]], plant: Any) -> None:
    """Every trajectory of shape (T, …) in the run's own sizes; ValueError otherwise."""
    T = shapes["t"][0] if len(shapes["t"]) == 1 else -1
    for name, (_, shape) in TRAJECTORIES.items():
        want = (T, *_trailing(shape, plant))
        if tuple(shapes[name]) != want:
            raise ValueError(f"{name} has shape {tuple(shapes[name])}, not {want}")


def _check_per_step(arrays: Mapping[str, np.ndarray], T: int) -> None:
    """Every per-step series (the timing parts, the events) of shape (T,); ValueError otherwise."""
    for name, arr in arrays.items():
        if arr.shape != (T,):
            raise ValueError(f"{name} has shape {arr.shape}, not ({T},)")


#: The way out of a damaged run, in every message that reports one.
REDO_DAMAGED = (
    "a resumed `ubfmpc sweep` recomputes damaged runs (a single run: rerun `ubfmpc run`), and "
    "`ubfmpc.archive.compact` copies the others into a clean file"
)


def _reason(exc: BaseException) -> str:
    """Why reading a run failed, in one line."""
    if isinstance(exc, KeyError) and exc.args:
        return str(exc.args[0])
    text = str(exc) if isinstance(exc, OSError | ValueError) else f"{type(exc).__name__}: {exc}"
    return text.replace("\n", " ")


def _damaged(rid: str, reason: str) -> StoredRun:
    """The listing of a run that cannot be read: status ``"damaged"``, the reason as error."""
    from ubfmpc.plants.base import PlantInfo

    none = PlantInfo.unknown()
    prov = Provenance(git_commit="unknown", git_dirty=False, versions={}, host="")
    return StoredRun(run_id=rid, name="?", status="damaged", error=reason, estimator="?",
                     cost="?", seed=-1, steps=0, config_sha256="", started_utc="",
                     finished_utc="", wall_s=0.0, metrics={}, config={}, plant=none,
                     provenance=prov)  # fmt: skip


class _UnreadableError(OSError):
    """A dataset whose bytes libhdf5 cannot read back; the message names it."""


def _read(dset: Any) -> np.ndarray:
    """A dataset in full; a read that fails (a chunk whose Fletcher-32 checksum fails, or that
    no longer decompresses: libhdf5's "filter returned failure") is :class:`_UnreadableError`."""
    try:
        return np.asarray(dset[()])
    except OSError as exc:
        name = str(dset.name)  # /runs/<run_id>/timing/model → timing/model
        member = name.split("/", 3)[-1] if name.startswith("/runs/") else name
        raise _UnreadableError(
            f"dataset {member} cannot be read, a chunk of it is corrupt ({exc})"
        ) from None


def _read_group_arrays(group: Any, sub: str) -> dict[str, np.ndarray]:
    if sub not in group:
        return {}
    return {name: _read(dset) for name, dset in group[sub].items()}


#: Every dataset a finished run holds (beside its metrics and extras).
RUN_DATASETS = (*TRAJECTORIES, *(f"timing/{part}" for part in TIMING_PARTS), "events/empty")
#: The datasets of runs written since they were added (issue 19's constraints): events/infeasible
#: in every run, constraints/* in runs with constraints (constraints/unconverged since issue 23).
OPTIONAL_DATASETS = ("events/infeasible", "constraints/active", "constraints/iterations",
                     "constraints/unconverged")  # fmt: skip


def _read_result(g: Any) -> RunResult:
    """Every dataset of run group ``g`` as a :class:`RunResult`, read in full — so libhdf5 checks
    each chunk's Fletcher-32 checksum — with each shape checked against the run's plant; a
    missing dataset is a KeyError naming it."""
    missing = [name for name in RUN_DATASETS if name not in g]
    if missing:
        raise KeyError(f"missing dataset(s) {', '.join(missing)}")
    a = g.attrs
    arrays = {name: _read(g[name]) for name in TRAJECTORIES}
    plant = _read_plant(a)
    _check_shapes({name: arr.shape for name, arr in arrays.items()}, plant)
    timing = _read_group_arrays(g, "timing")
    events = _read(g["events/empty"])
    T = arrays["t"].shape[0]
    _check_per_step({**{f"timing/{p}": timing[p] for p in TIMING_PARTS},
                     "events/empty": events}, T)  # fmt: skip
    optional = {name: _read(g[name]) for name in OPTIONAL_DATASETS if name in g}
    constraints = constraints_of(_str(a["constraints"])) if "constraints" in a else ()
    _check_per_step({k: v for k, v in optional.items() if k != "constraints/active"}, T)
    active = optional.get("constraints/active")
    unconverged = optional.get("constraints/unconverged")
    if active is not None and active.shape != (T, len(constraints)):
        raise ValueError(
            f"constraints/active has shape {active.shape}, not {(T, len(constraints))}"
        )
    result = RunResult(
        name=_str(a["name"]),
        estimator=_str(a["estimator"]),
        cost=_str(a["cost"]),
        seed=int(a["seed"]),
        config_yaml=_str(a["config_yaml"]),
        plant=plant,
        **{attr: arrays[dset] for dset, (attr, _) in TRAJECTORIES.items()},
        timing=timing,
        events_empty=events,
        extras=_read_group_arrays(g, "extras"),
        events_infeasible=optional.get("events/infeasible"),
        constraints=constraints,
        u_prev=np.asarray(a["u_prev"], dtype=float) if "u_prev" in a else None,
        active=None if active is None else active.astype(bool),
        iterations=optional.get("constraints/iterations"),
        unconverged=None if unconverged is None else unconverged.astype(bool),
        status=_str(a["status"]),
        error=_str(a["error"]),
        steps=int(a.get("steps", 0)),
        mpc_solver=_str(a.get("mpc_solver", "")),
        warnings=tuple(json.loads(_str(a["warnings"]))) if "warnings" in a else (),
        started_utc=_str(a["started_utc"]),
        finished_utc=_str(a["finished_utc"]),
        wall_s=float(a["wall_s"]),
        config=_config_of(a),
    )
    return result


def _config_of(attrs: Any) -> dict[str, Any]:
    """The run's resolved config as data: its canonical JSON, or for a run written before that
    attribute existed, its YAML text (read by the config's hardened reader)."""
    if "config_json" in attrs:
        return dict(json.loads(_str(attrs["config_json"])))
    from ..config import parse_yaml

    data = parse_yaml(_str(attrs["config_yaml"]))
    return data if isinstance(data, dict) else {}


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

    def list_runs(self, *, verify: bool = False) -> list[StoredRun]:
        """Every finished run (complete or failed) without its trajectories, by run_id; a run
        whose attributes or metrics are damaged is listed with status ``"damaged"`` and the
        reason as its error (never dropped silently). With ``verify``, so is a run whose data
        are damaged (every dataset read: :meth:`check_run` with ``data=True``)."""
        infos = []
        runs = self._runs()
        for rid in self.run_ids():
            try:
                info = self._record(rid, runs[rid])
            except Exception as exc:  # a damaged group that still carries a status
                infos.append(_damaged(rid, _reason(exc)))
                continue
            if verify:
                try:
                    _read_result(runs[rid])
                except Exception as exc:
                    info = dataclasses.replace(info, status="damaged", error=_reason(exc))
            infos.append(info)
        return infos

    def _record(self, rid: str, g: Any, result: RunResult | None = None) -> StoredRun:
        a = g.attrs
        seed = a["seed"]
        if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer):
            raise ValueError(f"seed is {type(seed).__name__} {seed!r:.40}, not an integer")
        plant = result.plant if result is not None else _read_plant(a)
        metrics = _read_metrics(g)
        _check_metrics(metrics, plant)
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
            metrics=metrics,
            config=json.loads(_str(a["config_json"])) if "config_json" in a else {},
            plant=plant,
            provenance=prov,
            warnings=tuple(json.loads(_str(a["warnings"]))) if "warnings" in a else (),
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
            raise ArchiveError(f"{self.path}: run {rid!r} is damaged ({_reason(exc)}); "
                               f"{REDO_DAMAGED}") from None  # fmt: skip

    def check_run(self, rid: str, *, data: bool = False) -> None:
        """Raise :class:`ArchiveError` if run ``rid`` is damaged — its attributes, metrics or the
        shapes of its trajectories against its own plant's sizes. Without ``data`` the
        trajectories themselves are not read (only their shapes: cheap for any archive size);
        with ``data`` every dataset of the run is read, so a missing dataset or a chunk whose
        Fletcher-32 checksum fails is found too (the cost of loading the run)."""
        g = self._group(rid)
        try:
            if data:
                self._load(rid, g)
            else:
                self._record(rid, g)
                _check_shapes({name: g[name].shape for name in TRAJECTORIES}, _read_plant(g.attrs))
        except (KeyError, OSError, ValueError) as exc:
            raise ArchiveError(f"{self.path}: run {rid!r} is damaged ({_reason(exc)}); "
                               f"{REDO_DAMAGED}") from None  # fmt: skip

    def damaged(self, ids: Iterable[str]) -> dict[str, str]:
        """Of the finished runs ``ids``, those that are damaged — every dataset read, as by
        :meth:`check_run` with ``data=True`` — as run id → the reason."""
        out = {}
        for rid in ids:
            try:
                self._load(rid, self._group(rid))
            except Exception as exc:  # damage shows as any error of h5py or of the checks
                out[rid] = _reason(exc)
        return out

    def _load(self, rid: str, g: Any) -> StoredRun:
        return self._record(rid, g, _read_result(g))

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

        All or nothing: the disk must hold twice the table and a margin
        (:func:`require_space`, else ``OSError(ENOSPC)`` before anything is written); the new
        table is written under a staging name, flushed, and only then renamed over the old one,
        so a failure leaves the previous table. Columns are the rows' keys (all rows alike).
        ``table1`` uses :data:`TABLE1_DTYPE`;
        other tables get str → UTF-8 bytes ``S<n>``, int → int64, float → float64,
        bool → bool. ``attrs`` (str/number values) annotate the dataset, e.g. units.
        """
        file = self._writable()
        _check_name("table name", name)
        table = _table_array(name, rows)
        require_space(self.path.parent, 2 * table.nbytes, f"writing /tables/{name}")
        tables = file.require_group("tables")
        staged = f".{name}.new"
        with _no_evictions(file):
            if staged in tables:  # left by a writer that failed half-way
                del tables[staged]
            dset = tables.create_dataset(staged, data=table)
            dset.attrs["created_utc"] = utc_now()
            for key, value in (attrs or {}).items():
                dset.attrs[key] = value
            file.flush()  # the new table is complete before the old one goes
            if name in tables:
                del tables[name]
            tables.move(staged, name)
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


def compact(source: PathLike, dest: PathLike) -> list[str]:
    """Copy the finished runs and the tables of ``source`` into a new archive ``dest``.

    The way out of a damaged or bloated archive: half-written and torn run groups, and runs
    whose data are damaged (every dataset is read: a missing dataset, a chunk whose Fletcher-32
    checksum fails), are left behind — the damaged ones named in a :class:`UserWarning` — and
    the space of deleted runs is reclaimed. ``dest`` is written atomically (temporary file,
    then rename) and may not be ``source``. Returns the copied run ids.
    """
    source, dest = Path(source), Path(dest)
    if dest.resolve() == source.resolve():
        raise ValueError("compact: dest must differ from source")
    with atomic_path(dest) as tmp, Archive(source, "r") as src, Archive(tmp, "w") as out:
        for key in ("ubfmpc_version", "created_utc"):
            if key in src._file.attrs:
                out._file.attrs[key] = src._file.attrs[key]
        damaged = src.damaged(src.run_ids())
        ids = [rid for rid in src.run_ids() if rid not in damaged]
        for rid in ids:
            src._file.copy(src._file["runs"][rid], out._file["runs"], name=rid)
        if "tables" in src._file:
            src._file.copy(src._file["tables"], out._file, name="tables")
        out._file.flush()
    if damaged:
        listed = "; ".join(f"{rid} ({why})" for rid, why in damaged.items())
        warnings.warn(
            f"compact: {len(damaged)} damaged run(s) of {source} not copied to {dest}: {listed}; "
            "a resumed `ubfmpc sweep` into the new file recomputes them",
            UserWarning,
            stacklevel=2,
        )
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


def list_runs(source: PathLike | Archive, *, verify: bool = False) -> list[StoredRun]:
    """The finished runs (complete or failed; see ``StoredRun.failed``) of an archive, without
    their trajectories (``result = None``); damaged runs with status ``"damaged"`` — with
    ``verify``, also those whose data are damaged (:meth:`Archive.list_runs`)."""
    with _reading(source) as archive:
        return archive.list_runs(verify=verify)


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


#: Free space kept beyond a write's own bytes, for the file's metadata flushes. libhdf5 does not
#: fail cleanly when the disk fills (it reports some write errors only when objects are freed,
#: and can crash), so ubfmpc never lets it get there.
FREE_SPACE_MARGIN = 512 * 1024


def require_space(directory: Path, nbytes: int, what: str) -> None:
    """Raise ``OSError(ENOSPC)`` unless ``directory`` has ``nbytes`` + :data:`FREE_SPACE_MARGIN`
    free; ``what`` names the write in the message."""
    needed = int(nbytes) + FREE_SPACE_MARGIN
    try:
        st = os.statvfs(directory)
    except (OSError, AttributeError):  # no statvfs: let the write itself fail
        return
    free = st.f_bavail * st.f_frsize
    if free < needed:
        raise OSError(
            errno.ENOSPC,
            f"No space left on device: {free / 1024:.0f} KiB free in {directory}, {what} "
            f"needs {needed / 1024:.0f} KiB",
        )


def _raw_bytes(result: RunResult) -> int:
    arrays = [result.t, result.w, result.x, result.y, result.x_hat, result.x_lo, result.x_hi,
              result.u, result.A, result.B, result.cost_J, result.events_empty,
              *result.timing.values(), *result.extras.values(),
              *(a for a in (result.events_infeasible, result.active, result.iterations,
                            result.unconverged) if a is not None)]  # fmt: skip
    return sum(np.asarray(a).nbytes for a in arrays) + len(result.config_yaml.encode())


def require_free_space(directory: Path, result: RunResult) -> None:
    """Raise ``OSError(ENOSPC)`` unless ``directory`` has room to archive ``result``: twice its
    raw bytes (HDF5's chunk indices and attributes add ≈ 15 % to short runs; compression saves
    more on long ones) and :data:`FREE_SPACE_MARGIN`
    (:func:`require_space`)."""
    require_space(directory, 2 * _raw_bytes(result), "writing a run")
