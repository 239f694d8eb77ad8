"""The archive's layout as data: format constants, the trajectories and their shapes in the plant's
sizes, the plant attributes, the records read back, and the validation of a run before anything
is written.
"""

from __future__ import annotations

import functools
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ubfmpc.loop import TIMING_PARTS, RunResult
from ubfmpc.mpc.constraints import CONSTRAINT_TYPES, Constraint, OutputBound, Soft
from ubfmpc.plants.base import PlantInfo

from .identity import Provenance, canonical_json, config_sha256, identity_json, provenance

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


def constraints_json(constraints: tuple[Constraint, ...]) -> str:
    """The run attribute ``constraints``: a JSON list, one mapping per constraint with ``kind``,
    ``lower`` and ``upper`` (lists, null where a side is open), ``relative`` (outputs) and
    ``soft`` (``{weight, quadratic}`` or null) — the resolved config's form."""

    def side(v: np.ndarray) -> list[float | None]:
        return [float(x) if np.isfinite(x) else None for x in np.atleast_1d(v)]

    items = []
    for c in constraints:
        item: dict[str, Any] = {"kind": c.kind, "lower": side(c.lower), "upper": side(c.upper)}
        if isinstance(c, OutputBound):
            item["relative"] = c.relative
        item["soft"] = None if c.soft is None else {"weight": c.soft.weight,
                                                     "quadratic": c.soft.quadratic}  # fmt: skip
        items.append(item)
    return json.dumps(items)


def constraints_of(text: str) -> tuple[Constraint, ...]:
    """The constraint values of a run attribute ``constraints`` (:func:`constraints_json`)."""
    out = []
    for item in json.loads(text):
        lower = np.array([-np.inf if x is None else x for x in item["lower"]], dtype=float)
        upper = np.array([np.inf if x is None else x for x in item["upper"]], dtype=float)
        soft = None if item["soft"] is None else Soft(**item["soft"])
        extra = {"relative": bool(item["relative"])} if "relative" in item else {}
        out.append(CONSTRAINT_TYPES[item["kind"]](lower, upper, soft, **extra))
    return tuple(out)  # type: ignore[arg-type]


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


PathLike = str | os.PathLike[str]


MetricValue = np.ndarray | float | int | bool


class ArchiveError(Exception):
    """An archive cannot be read or written as asked; the message names the file, the problem
    and the way out."""


class ArchiveExistsError(ArchiveError):
    """Writing a run's archive would replace a file that holds something else — another run,
    a sweep's archive, a file that is no archive — and replacing was not asked for."""


@dataclass(frozen=True)
class StoredRun:
    """A finished run of an archive — the one record of a stored run.

    :func:`list_runs` gives its attributes, metrics, config, plant and provenance, with
    ``result = None`` (no trajectories read); :func:`load_run` adds ``result``, the equal
    :class:`RunResult` (bit-identical arrays). Metrics stored as 0-d datasets come back as
    Python scalars, others as arrays. ``config`` is the resolved config (``{}`` for a run
    written without ``config_json``); ``plant`` the run's plant (the robot for runs written
    before runs recorded it); ``warnings`` what the data say against the run's assumptions
    (:mod:`ubfmpc.health`; empty for runs written before 0.2).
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
    warnings: tuple[str, ...] = ()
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


def _per_step(what: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """Integer (or boolean) values of the given shape, as int64."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iub" or arr.shape != shape:
        raise ValueError(
            f"{what}: expected an integer array of shape {shape}, got {arr.dtype} {arr.shape}"
        )
    return arr.astype(np.int64)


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
    digest = config_sha256(identity_json(config))  # the run id's digest (identity_config)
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
    arrays["events/empty"] = _per_step("result.events_empty", result.events_empty, (T,))
    if result.events_infeasible is not None:
        arrays["events/infeasible"] = _per_step(
            "result.events_infeasible", result.events_infeasible, (T,)
        )
    if result.active is not None:  # uint8, not HDF5's enum of numpy's bool: for other tools
        per_step = _per_step("result.active", result.active, (T, len(result.constraints)))
        arrays["constraints/active"] = per_step.astype(np.uint8)
    if result.iterations is not None:
        arrays["constraints/iterations"] = _per_step("result.iterations", result.iterations, (T,))
    if result.unconverged is not None:
        per_step = _per_step("result.unconverged", result.unconverged, (T,))
        arrays["constraints/unconverged"] = per_step.astype(np.uint8)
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
        "warnings": json.dumps([_check_text("result.warnings", w) for w in result.warnings]),
        **_plant_attrs(info),
    }
    if result.constraints:
        attrs["constraints"] = constraints_json(result.constraints)
    if result.u_prev is not None:
        attrs["u_prev"] = _float_array("result.u_prev", result.u_prev, (), None)
    return _Payload(digest[:16], result.status, attrs, arrays, stored_metrics)


def _str(value: Any) -> str:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.shape == ():
        return _str(value[()])
    return str(value)
