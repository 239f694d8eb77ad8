"""A sweep as the user describes it (command line or sweep file) and its expansion into validated
tasks, one resolved config each.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..archive import canonical_json, identity_json, run_id
from ..budget import MAX_RUNS, Budget, budget_problems
from ..config import (
    ConfigError,
    YAMLError,
    apply_overrides,
    build_plant,
    override_item,
    parse_override,
    parse_yaml,
    read_yaml,
    resolved_dict,
    validate_config,
)

#: The paper's grid (Sec. IV-B): both estimators × both cost functions.
PAPER_ESTIMATORS = ("ubf", "win")


PAPER_COSTS = ("stcf", "incf")


DEFAULT_SEEDS = "0:5"


class SweepError(ValueError):
    """A sweep cannot start or go on: bad grid, bad sweep file, the archive is in use or cannot
    be written (its message says what to do)."""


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
class SweepSpec:
    """A sweep as the user describes it (command line or a sweep file such as configs/paper.yaml).

    configs : experiment config files; estimators, costs : grid axes;
    seeds : ``"a:b"`` (b exclusive), ``"a,b,c"`` or a list; grid : config key → values (extra
    Cartesian axes); zip : config key → values, axes that advance together (all of one
    length; e.g. ``sensor.noise_bound`` with ``estimator.r``), one more Cartesian factor;
    overrides : ``key=value`` applied to every run; out : the archive.
    """

    configs: list[Path]
    estimators: list[str] = field(default_factory=lambda: list(PAPER_ESTIMATORS))
    costs: list[str] = field(default_factory=lambda: list(PAPER_COSTS))
    seeds: list[int] = field(default_factory=lambda: parse_seeds(DEFAULT_SEEDS))
    grid: dict[str, list[Any]] = field(default_factory=dict)
    zip: dict[str, list[Any]] = field(default_factory=dict)
    overrides: list[str] = field(default_factory=list)
    out: Path = Path("results/sweep.h5")

    def size(self) -> int:
        """The number of runs the spec asks for (before duplicates collapse), counted without
        expanding it."""
        points = math.prod(len(v) for v in self.grid.values())
        zipped = len(next(iter(self.zip.values()))) if self.zip else 1
        return (len(self.configs) * len(self.estimators) * len(self.costs) * points * zipped
                * len(self.seeds))  # fmt: skip

    def zipped(self) -> list[tuple[Any, ...]]:
        """The points of the zipped axes, one tuple per point (one empty tuple without any);
        :class:`SweepError` when their lengths differ."""
        lengths = {key: len(values) for key, values in self.zip.items()}
        if len(set(lengths.values())) > 1:
            detail = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise SweepError(f"--zip: the zipped axes need the same number of values ({detail})")
        return list(zip(*self.zip.values(), strict=True)) if self.zip else [()]


def parse_seeds(text: str | Sequence[int]) -> list[int]:
    """``"0:10"`` → 0 … 9, ``"1,4,7"`` → [1, 4, 7], ``"3"`` → [3]; lists pass through."""
    if not isinstance(text, str):
        return [int(s) for s in text]
    try:
        if ":" in text:
            a, b = (int(v) for v in text.split(":", 1))
            bounds = range(a, b)
            seeds = None
        else:
            seeds = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        raise SweepError(
            f"--seeds {text!r:.40}: expected a:b (b exclusive), a,b,c or one seed"
        ) from None
    if seeds is None:
        if len(bounds) > MAX_RUNS:
            raise SweepError(
                f"--seeds {text!r:.40}: {len(bounds)} seeds, more than a sweep may run "
                f"({MAX_RUNS}); pass fewer"
            )
        seeds = list(bounds)
    if not seeds or min(seeds) < 0 or max(seeds) > 2**63 - 1:
        raise SweepError(f"--seeds {text!r:.40}: expected at least one seed in 0 … 2⁶³−1")
    return seeds


def parse_grid(items: Sequence[str], option: str = "--grid") -> dict[str, list[Any]]:
    """``["controller.horizon=5,10,20"]`` → {"controller.horizon": [5, 10, 20]} (YAML values;
    lists too: ``noise=[1,1],[2,2]``). ``option`` names the option in messages."""
    grid: dict[str, list[Any]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        if not sep or not key.strip() or not values.strip():
            raise SweepError(f"{option} {item!r}: expected key.path=v1,v2,…")
        try:
            parsed = parse_yaml(f"[{values}]")
        except YAMLError:
            raise SweepError(f"{option} {item!r:.80}: the values are not valid YAML") from None
        except ConfigError as exc:
            raise SweepError(f"{option} {item!r:.80}: {exc.problems[0]}") from None
        grid[key.strip()] = list(parsed)
    return grid


def _yaml_value(value: Any) -> str:
    """An axis value as override text: its canonical JSON (JSON is YAML, unambiguous), or
    where JSON has no word for it (``.inf`` of an open constraint side) its YAML."""
    if isinstance(value, float | list | dict) and _non_finite(value):
        return override_item("", value).removeprefix("=")
    return canonical_json(value)


def _non_finite(value: Any) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    items = value.values() if isinstance(value, dict) else value if isinstance(value, list) else ()
    return any(_non_finite(v) for v in items)


def _str_list(path: Path, key: str, value: Any) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise SweepError(f"{path}: {key}: expected a non-empty list of names, got {value!r}")
    return list(value)


def load_sweep_file(path: Path) -> SweepSpec:
    """A sweep file: ``configs`` (paths relative to the file), ``estimators``, ``costs``,
    ``seeds``, ``grid`` (key → list), ``zip`` (key → list, all of one length), ``set`` (list of
    key=value) and ``out``.

    Every malformed key is a :class:`SweepError` naming the file and the key.
    """
    data = read_yaml(path)
    known = {"configs", "estimators", "costs", "seeds", "grid", "zip", "set", "out"}
    unknown = sorted(str(k) for k in set(data) - known)
    if unknown:
        raise SweepError(
            f"{path}: unknown sweep key(s) {', '.join(unknown)}; known: {sorted(known)}"
        )
    configs = data.get("configs")
    if not isinstance(configs, list) or not configs or not all(isinstance(c, str) for c in configs):
        raise SweepError(f"{path}: configs: expected a list of config files")
    axes = {}
    for name in ("grid", "zip"):
        axes[name] = data.get(name) or {}
        if not isinstance(axes[name], dict) or not all(
            isinstance(k, str) and isinstance(v, list) and v for k, v in axes[name].items()
        ):
            raise SweepError(
                f"{path}: {name}: expected a mapping of config keys to lists of values"
            )
    spec = SweepSpec(configs=[path.parent / c for c in configs], grid=axes["grid"],
                     zip=axes["zip"])  # fmt: skip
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


#: The keys the sweep's own axes set, each with its option.
OWNED_KEYS = {"estimator.kind": "--estimators", "controller.cost": "--costs", "seed": "--seeds"}


def _leaves(key: str, value: Any) -> set[str]:
    """The dotted keys that ``value`` sets at ``key``: a mapping merges into its section, so it
    sets its leaves (none when empty); any other value sets ``key`` itself."""
    if isinstance(value, dict):
        return {leaf for k, v in value.items() for leaf in _leaves(f"{key}.{k}", v)}
    return {key}


def _overlap(a: set[str], b: set[str]) -> str | None:
    """A key of ``a`` that is, contains or lies inside a key of ``b`` (None without one)."""
    for x in sorted(a):
        for y in sorted(b):
            if x == y or x.startswith(f"{y}.") or y.startswith(f"{x}."):
                return max(x, y, key=len)
    return None


def _check_one_source(spec: SweepSpec) -> None:
    """Refuse a config key that two parts of the spec would set, where one would silently win:
    an override and an axis (``--grid``, ``--zip`` and the sweep's own estimator, cost and seed
    axes), or two axes. A key counts with its sections and sub-keys: ``controller={horizon: 5}``
    sets ``controller.horizon``, ``controller=null`` sets every key of ``controller``."""
    sets = []
    for item in spec.overrides:
        path, value = parse_override(item)
        sets.append((item, _leaves(".".join(path), value)))
    axes = [(f"the {option} axis {key}", set().union(*(_leaves(key, v) for v in values)))
            for option, axis in (("--grid", spec.grid), ("--zip", spec.zip))
            for key, values in axis.items()]  # fmt: skip
    for key, option in OWNED_KEYS.items():
        for _, leaves in [*sets, *axes]:
            if _overlap({key}, leaves):
                raise SweepError(
                    f"{key} is a sweep axis: set it with {option}, not --set/--grid/--zip"
                )
    for item, leaves in sets:
        for axis, swept in axes:
            clash = _overlap(leaves, swept)
            if clash:
                raise SweepError(
                    f"{clash}: both set by --set {item} and swept by {axis}, which would win; "
                    "drop one of them"
                )
    for i, (axis, swept) in enumerate(axes):
        for other, also in axes[i + 1 :]:
            clash = _overlap(swept, also)
            if clash:
                raise SweepError(f"{clash}: swept by both {axis} and {other}; keep one")


def expand(spec: SweepSpec, budget: Budget | None = None) -> list[Task]:
    """The product of the spec — configs × estimators × costs × grid axes × the zipped points ×
    seeds — validated up front (and each run against ``budget``, when given); duplicates
    collapse by run id. A grid of more than :data:`~ubfmpc.budget.MAX_RUNS` is refused before
    it is expanded.

    Every problem of every grid point is collected into one :class:`ConfigError`. A key may
    come from one part of the spec only — an override, a ``--grid``/``--zip`` axis or the
    grid's own estimator, cost and seed — else a :class:`SweepError` names it, where one part
    would silently override the other.
    """
    _check_one_source(spec)
    zipped = spec.zipped()
    if spec.size() > MAX_RUNS:
        raise SweepError(
            f"the grid asks for {spec.size()} runs, more than a sweep may run ({MAX_RUNS}); "
            "sweep fewer seeds or values"
        )
    tasks: dict[str, Task] = {}
    problems: list[str] = []
    axes = list(spec.grid.items())
    for path in spec.configs:
        try:
            base = read_yaml(path)
        except ConfigError as exc:
            problems.extend(exc.problems)
            continue
        for est, cost, values, together in itertools.product(
            spec.estimators, spec.costs, itertools.product(*(v for _, v in axes)), zipped
        ):
            grid_items = [f"{k}={_yaml_value(v)}" for (k, _), v in zip(axes, values, strict=True)]
            grid_items += [f"{k}={_yaml_value(v)}" for k, v in zip(spec.zip, together, strict=True)]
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
                if budget is not None:
                    info = build_plant(cfg)[1]
                    over = budget_problems(cfg, info.n, info.nu, info.ny, budget)
                    problems.extend(f"{path} (sweep): {p}" for p in over if p not in problems)
                resolved = resolved_dict(cfg)
                rid = run_id(identity_json(resolved))
                extra = " ".join(grid_items)
                label = f"{cfg.name} {est}&{cost}{' ' + extra if extra else ''} seed {seed}"
                tasks.setdefault(rid, Task(rid, resolved, label, (str(path.parent.resolve()),)))
    if problems:
        raise ConfigError(problems)
    return list(tasks.values())


def build_spec(
    paths: Sequence[Path],
    *,
    estimators: Sequence[str] | None = None,
    costs: Sequence[str] | None = None,
    seeds: str | Sequence[int] | None = None,
    grid: Sequence[str] | Mapping[str, list[Any]] = (),
    zip_axes: Sequence[str] | Mapping[str, list[Any]] = (),
    overrides: Sequence[str] = (),
    out: Path | None = None,
) -> SweepSpec:
    """The sweep the command line describes: one sweep file (a YAML with ``configs:``) or
    experiment configs, then the options on top — ``estimators`` and ``costs`` (names; empty
    or None keeps the file's or the default), ``seeds`` (``a:b``, ``a,b,c`` or a list),
    ``grid`` items ``key=v1,v2`` (or a mapping key → list of values), ``zip_axes`` likewise
    (advancing together), ``overrides`` ``key=value`` and the archive ``out``. Raises
    :class:`SweepError` or ``ConfigError``."""
    if len(paths) == 1 and paths[0].is_file() and is_sweep_file(paths[0]):
        spec = load_sweep_file(paths[0])
    else:
        spec = SweepSpec(configs=list(paths))
    for option, names in (("--estimators", estimators), ("--costs", costs)):
        if names is not None and not names:
            raise SweepError(f"{option}: no names given; list them, e.g. {option} ubf,win")
    spec.estimators = list(estimators or spec.estimators)
    spec.costs = list(costs or spec.costs)
    if seeds is not None:
        spec.seeds = parse_seeds(seeds)
    for axes, items, option in ((spec.grid, grid, "--grid"), (spec.zip, zip_axes, "--zip")):
        if isinstance(items, Mapping):
            empty = [key for key, values in items.items() if not values]
            if empty:
                raise SweepError(f"{option} {empty[0]}: no values; give at least one")
            axes.update({key: list(values) for key, values in items.items()})
        else:
            axes.update(parse_grid(items, option))
    spec.overrides += list(overrides)
    spec.out = out or spec.out
    return spec
