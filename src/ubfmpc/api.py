"""The Python API: what notebooks and the command line call (docs/api.md).

>>> import ubfmpc
>>> run = ubfmpc.run("configs/exp1.yaml", set={"controller.horizon": 20}, seed=3)
>>> run.x_hat, run.x_lo, run.x_hi          # numpy arrays (T, n)
>>> run.metrics["rmse_y"]                   # the figures `ubfmpc run` prints
>>> run.save("results/h20.h5")              # the archive `ubfmpc run` writes
>>> runs = ubfmpc.load("results/paper/sweep.h5")
>>> df = ubfmpc.metrics_table(runs)         # pandas: one row per run
>>> ds = run.to_xarray()                    # labelled by time and the plant's signal names
>>> done = ubfmpc.sweep("configs/exp2.yaml", grid={"controller.horizon": [5, 10]}, seeds="0:3",
...                     out="results/h.h5")      # the archive `ubfmpc sweep` writes
>>> rep = ubfmpc.report(done.archive)         # the report `ubfmpc report` writes

pandas and xarray are imported only by the functions that return their objects.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .config import (
    Config,
    apply_overrides,
    flatten,
    override_item,
    read_yaml,
    resolved_dict,
    validate_config,
)
from .loop import RunResult
from .plants.base import PlantInfo

if TYPE_CHECKING:
    import pandas
    import rich.console
    import rich.progress
    import xarray

    from .archive import StoredRun
    from .report import Report
    from .sweep import RunOutcome, SweepSummary

ConfigLike = str | os.PathLike[str] | Mapping[str, Any] | Config


def plain(value: Any, where: str) -> Any:
    """``value`` as plain config data: numpy scalars become Python numbers, booleans and
    strings, numpy arrays and tuples lists, mappings dicts (keys must be strings). Anything
    else is a :class:`TypeError` naming ``where`` (the parameter or key)."""
    if isinstance(value, np.ndarray):
        return plain(value.tolist(), where)
    if isinstance(value, np.generic):
        value = value.item()  # np.float64 is a float, np.str_ a str: convert them all
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, list | tuple):
        return [plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, Mapping):
        bad = [k for k in value if not isinstance(k, str)]
        if bad:
            raise TypeError(f"{where}: expected string keys, got {bad[0]!r:.40}")
        return {k: plain(v, f"{where}.{k}") for k, v in value.items()}
    raise TypeError(
        f"{where}: expected a number, string, boolean, None, list or mapping (numpy scalars "
        f"and arrays are fine), got {type(value).__name__}"
    )


def _set_of(values: Any) -> dict[str, Any]:
    """The ``set`` argument checked: a mapping of dotted keys (:class:`TypeError` if not)."""
    if not isinstance(values, Mapping):
        raise TypeError(
            "set: expected a mapping of dotted config keys to values, e.g. "
            f"{{'controller.horizon': 20}}, got {type(values).__name__} {values!r:.40}"
        )
    for key in values:
        if not isinstance(key, str) or not key.strip() or "=" in key:
            raise TypeError(
                f"set: expected dotted config keys such as 'controller.horizon', got {key!r:.40}"
            )
    return dict(values)


def overrides_of(values: Mapping[str, Any]) -> list[str]:
    """``{"controller.horizon": 20}`` → ``["controller.horizon=20"]``: the values made
    :func:`plain` and written as YAML that reads back exactly. :class:`TypeError` for
    ``values`` that is not a mapping of dotted keys, or a value of another type."""
    return [override_item(k, plain(v, f"set[{k!r}]")) for k, v in _set_of(values).items()]


def config_of(config: ConfigLike, set: Mapping[str, Any] | None = None) -> Config:
    """A validated :class:`Config` from a path, a mapping (the YAML's content) or a Config,
    with the dotted-key overrides ``set`` applied. Raises :class:`~ubfmpc.config.ConfigError`,
    or :class:`TypeError` for an argument of the wrong type."""
    overrides = overrides_of({} if set is None else set)
    where: tuple[Path, ...] = ()
    if isinstance(config, Config):
        if not overrides:
            return config
        data, source = resolved_dict(config), "<config>"
    elif isinstance(config, Mapping):
        data, source = plain(config, "config"), "<dict>"
    elif not isinstance(config, str | os.PathLike):
        raise TypeError(
            "config: expected the path of a YAML config, a mapping of config keys or a Config, "
            f"got {type(config).__name__}"
        )
    else:
        path = Path(config)
        data, source, where = read_yaml(path), str(path), (path.parent,)
    source += " (with set)" if overrides else ""
    return validate_config(apply_overrides(data, overrides), source, where)


def archive_path(out_dir: str | os.PathLike[str], cfg: Config, *, with_id: bool = False) -> Path:
    """Where `ubfmpc run` writes a run: ``OUT/<name>-<estimator>-<cost>-s<seed>.h5``; with
    ``with_id`` (a run with ``--set`` overrides) also the first 8 hex digits of its run id,
    ``…-s<seed>-<id>.h5``, so that runs of one config with other settings never collide."""
    stem = f"{cfg.name}-{cfg.estimator.kind}-{cfg.controller.cost}-s{cfg.seed}"
    if with_id:
        stem += f"-{_run_id(resolved_dict(cfg))[:8]}"
    return Path(out_dir) / f"{stem}.h5"


def check_replace(path: str | os.PathLike[str], cfg: Config) -> None:
    """Refuse (:class:`~ubfmpc.archive.ArchiveError`) a ``path`` that holds another run than
    ``cfg``'s: the file name holds name, estimator, cost and seed only, so a run with other
    settings would replace it. The same run is simply recomputed."""
    from .archive import single

    single.check_replace(path, _run_id(resolved_dict(cfg)))


class Run:
    """One closed-loop run: its arrays, figures of merit, resolved config and plant.

    Made by :func:`run` (in memory) or :func:`load` (from an archive, read on first access of
    an array). Arrays follow :class:`~ubfmpc.loop.RunResult`: ``t`` (T,), ``w``, ``y`` (T, ny),
    ``x``, ``x_hat``, ``x_lo``, ``x_hi`` (T, n), ``u`` (T, nu).
    """

    def __init__(
        self,
        config: Mapping[str, Any],
        metrics: Mapping[str, Any],
        *,
        result: RunResult | None = None,
        loader: Callable[[], RunResult] | None = None,
        run_id: str | None = None,
        info: StoredRun | None = None,
    ) -> None:
        self.config: dict[str, Any] = dict(config)
        self.metrics: dict[str, Any] = dict(metrics)
        self._result = result
        self._loader = loader
        self.run_id = run_id or _run_id(self.config)
        self._info = info

    def __repr__(self) -> str:
        return (
            f"Run({self.run_id}: {self.name}, {self.estimator} & {self.cost}, seed {self.seed}, "
            f"{self.status})"
        )

    @property
    def result(self) -> RunResult:
        """The :class:`~ubfmpc.loop.RunResult` (loaded from the archive on first use)."""
        if self._result is None:
            assert self._loader is not None
            self._result = self._loader()
        return self._result

    # what is known without the trajectories
    @property
    def name(self) -> str:
        return str(self.config.get("name", self._info.name if self._info else ""))

    @property
    def seed(self) -> int:
        return int(self.config.get("seed", self._info.seed if self._info else 0))

    @property
    def estimator(self) -> str:
        return str(self.config.get("estimator", {}).get("kind", ""))

    @property
    def cost(self) -> str:
        return str(self.config.get("controller", {}).get("cost", ""))

    @property
    def status(self) -> str:
        return self._info.status if self._info is not None else self.result.status

    @property
    def error(self) -> str:
        return self._info.error if self._info is not None else self.result.error

    @property
    def plant(self) -> PlantInfo:
        return self._info.plant if self._info is not None else self.result.plant

    @property
    def warnings(self) -> tuple[str, ...]:
        """What the data say against the run's assumptions (:mod:`ubfmpc.health`)."""
        return self._info.warnings if self._info is not None else self.result.warnings

    # trajectories
    t = property(lambda self: self.result.t, doc="(T,) time [s]")
    w = property(lambda self: self.result.w, doc="(T, ny) reference")
    x = property(lambda self: self.result.x, doc="(T, n) true state")
    y = property(lambda self: self.result.y, doc="(T, ny) measured outputs")
    u = property(lambda self: self.result.u, doc="(T, nu) inputs")
    x_hat = property(lambda self: self.result.x_hat, doc="(T, n) state estimate")
    x_lo = property(lambda self: self.result.x_lo, doc="(T, n) lower edge of the estimate's box")
    x_hi = property(lambda self: self.result.x_hi, doc="(T, n) upper edge of the estimate's box")

    def save(self, path: str | os.PathLike[str], *, force: bool = False) -> Path:
        """Write the run as a single-run archive (the file `ubfmpc run` writes), atomically.

        Checks the disk has room first (:class:`OSError` if not). A file already at ``path`` is
        replaced only if it is a single-run archive of this same run (recomputed); anything
        else — another run, a sweep's archive of many runs, a file that is no archive — is
        refused with :class:`~ubfmpc.archive.ArchiveExistsError` (also when another writer
        published it while this run was computed), unless ``force=True``.
        """
        from .archive import require_free_space, write_single_run

        target = Path(path)
        require_free_space(target.parent, self.result)
        write_single_run(target, self.result, config=self.config, metrics=self.metrics, force=force)
        return target

    def figures(self, out_dir: str | os.PathLike[str], stem: str | None = None) -> list[Path]:
        """The one-run PNG figures `ubfmpc run` writes, into ``out_dir``; returns their paths.

        Named as `ubfmpc run` names them, ``<name>-<estimator>-<cost>-s<seed>-<kind>.png``
        (:func:`archive_path`), or ``<stem>-<kind>.png``; pass ``stem`` to keep the figures of
        runs of one config with other settings apart.
        """
        from .config import build_plant
        from .plots import save_run_figures

        cfg = validate_config(self.config, f"run {self.run_id}")
        stem = stem or archive_path(out_dir, cfg).stem
        return save_run_figures(self.result, build_plant(cfg)[0], Path(out_dir), stem)

    def to_xarray(self) -> xarray.Dataset:
        """The trajectories as an ``xarray.Dataset`` with coordinates ``time`` [s] and the
        plant's ``state``, ``input`` and ``output`` names; metrics and identity as attrs."""
        import xarray as xr

        r, info = self.result, self.result.plant
        st, inp, outp = ("time", "state"), ("time", "input"), ("time", "output")
        data = {
            "x": (st, r.x),
            "x_hat": (st, r.x_hat),
            "x_lo": (st, r.x_lo),
            "x_hi": (st, r.x_hi),
            "u": (inp, r.u),
            "y": (outp, r.y),
            "w": (outp, r.w),
            "cost": (("time",), r.cost_J),
            "events_empty": (("time",), r.events_empty),
        }
        coords = {
            "time": r.t,
            "state": list(info.state_names),
            "input": list(info.input_names),
            "output": list(info.output_names),
            "state_unit": ("state", list(info.state_units)),
            "input_unit": ("input", list(info.input_units)),
            "output_unit": ("output", list(info.output_units)),
        }
        attrs = {"run_id": self.run_id, "name": self.name, "seed": self.seed,
                 "estimator": self.estimator, "cost": self.cost, "status": self.status,
                 "plant": info.name, "config_json": json.dumps(self.config)}  # fmt: skip
        return xr.Dataset(data, coords=coords, attrs=attrs)


def _run_id(config: Mapping[str, Any]) -> str:
    from .archive import identity_json, run_id

    return run_id(identity_json(config))


def run(
    config: ConfigLike,
    set: Mapping[str, Any] | None = None,
    seed: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> Run:
    """Simulate one closed-loop experiment and compute its figures of merit.

    ``config``: a YAML path, a mapping (the YAML's content) or a :class:`Config`; ``set``:
    overrides by the dotted keys of ``--set`` with Python values; ``seed`` overrides the
    config's. ``progress(k)`` is called after each step. `ubfmpc run` calls this.
    """
    from .experiment import measured_run

    values = _set_of({} if set is None else set)
    if seed is not None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
            raise TypeError(f"seed: expected an integer 0 … 2⁶³−1, got {type(seed).__name__}")
        values["seed"] = seed
    if progress is not None and not callable(progress):
        raise TypeError(
            f"progress: expected a function of the step index k, got {type(progress).__name__}"
        )
    cfg = config_of(config, values)
    result, metrics = measured_run(cfg, progress)
    return Run(resolved_dict(cfg), metrics, result=result)


def load(path: str | os.PathLike[str]) -> list[Run]:
    """The finished runs of an archive, each read lazily: metrics and config now, trajectories
    on first access. Raises :class:`~ubfmpc.archive.ArchiveError` for a bad archive."""
    from .archive import list_runs, load_result

    archive = Path(path)

    def loader(rid: str) -> Callable[[], RunResult]:
        return lambda: load_result(archive, rid)

    return [
        Run(info.config, info.metrics, loader=loader(info.run_id), run_id=info.run_id, info=info)
        for info in list_runs(archive)
    ]


def metrics_table(runs: Sequence[Run]) -> pandas.DataFrame:
    """One row per run: ``run_id``, ``status``, every config key (dotted; lists as JSON text)
    and every figure of merit (a vector metric as one column per component, named
    ``rmse_y[x_TCP]`` by the plant's signal names when the run records them)."""
    import pandas as pd

    from .metrics import component_names

    rows = []
    for r in runs:
        row: dict[str, Any] = {"run_id": r.run_id, "status": r.status}
        row.update(
            {k: json.dumps(v) if isinstance(v, list) else v for k, v in flatten(r.config).items()}
        )
        for key, value in r.metrics.items():
            arr = np.atleast_1d(np.asarray(value))
            if np.ndim(value) == 0:
                row[key] = arr[0].item()
                continue
            labels = component_names(key, r.plant, arr.size)
            for label, v in zip(labels, arr.tolist(), strict=True):
                row[f"{key}[{label}]"] = v
        rows.append(row)
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- sweeps, reports
PathLike = str | os.PathLike[str]


class SweepProgress:
    """The progress of a sweep as `ubfmpc sweep` and :func:`sweep` show it, on a rich
    ``console``: in a terminal a live bar; in Jupyter one line updated in place (an HTML
    progress bar, plain text for other front ends — no terminal codes); in a log (a pipe, a
    file) a line per archived run. :meth:`start` and :meth:`done` are the ``on_start`` and
    ``on_done`` of :func:`~ubfmpc.sweep.run_sweep`."""

    def __init__(self, out: Path, console: rich.console.Console) -> None:
        self.out, self.console = out, console
        self.todo = self.finished = self.failed = 0
        self.last = ""
        self._bar: rich.progress.Progress | None = None
        self._line: Any = None  # the Jupyter display handle

    def start(self, total: int, todo: int) -> None:
        """The archive is locked and open: say what is to run and show the bar."""
        from rich.progress import (
            BarColumn,
            MofNCompleteColumn,
            Progress,
            TextColumn,
            TimeElapsedColumn,
            TimeRemainingColumn,
        )

        self.todo = todo
        self.head = f"{total} runs in the grid, {total - todo} already in {self.out}, {todo} to run"
        if self.console.is_jupyter:
            from IPython.display import display

            self._line = display(_ProgressLine(self), display_id=True)
            return
        self.console.print(self.head, highlight=False, soft_wrap=True)
        columns = (
            TextColumn("[bold]sweep"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("runs  [red]{task.fields[failed]} failed[/]  {task.fields[last]}"),
            TimeElapsedColumn(),
            TextColumn("eta"),
            TimeRemainingColumn(),
        )
        self._bar = Progress(*columns, console=self.console)
        self._bar.add_task("sweep", total=todo, failed=0, last="")
        self._bar.start()

    def done(self, outcome: RunOutcome) -> None:
        """One more run archived."""
        ok = outcome.result.status == "complete"
        self.finished += 1
        self.failed += not ok
        self.last = outcome.task.label
        if self._line is not None:
            self._line.update(_ProgressLine(self))
        if self._bar is None:
            return
        self._bar.update(self._bar.task_ids[0], advance=1, failed=self.failed, last=self.last)
        if not self.console.is_terminal:  # a log (overnight sweeps): one line per archived run
            what = "done" if ok else f"FAILED: {outcome.result.error}"
            self.console.print(f"[{self.finished}/{self.todo}] {self.last}: {what}",
                               highlight=False, soft_wrap=True, markup=False)  # fmt: skip

    def __enter__(self) -> SweepProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        """Leave the bar as it ends (the sweep finished, failed or was interrupted)."""
        if self._bar is not None:
            self._bar.stop()

    def finish(self, summary: SweepSummary) -> None:
        """The sweep's counts and its failed runs, each with its error."""
        self._say(f"{self.out}:", "green", summary.counts())
        for task, error in summary.failed:
            self._say("failed:", "red", f"{task.run_id} {task.label}: {error}")

    def _say(self, head: str, style: str, text: str) -> None:
        """``head`` in ``style``, then ``text``; in Jupyter as plain text (what rich shows there
        carries terminal codes in its text/plain)."""
        from rich.text import Text

        if self.console.is_jupyter:
            print(head, text)
        else:
            self.console.print(Text.assemble((head, style), " ", text), soft_wrap=True)


class _ProgressLine:
    """What a sweep's progress shows in Jupyter: an HTML ``<progress>`` and one line of text."""

    def __init__(self, p: SweepProgress) -> None:
        self.done, self.todo = p.finished, p.todo
        last = f"; last: {p.last}" if p.last else ""
        self.text = f"{p.head}; {p.finished}/{p.todo} runs, {p.failed} failed{last}"

    def __repr__(self) -> str:
        return self.text

    def _repr_html_(self) -> str:
        import html

        bar = f'<progress value="{self.done}" max="{max(self.todo, 1)}" style="width: 16em">'
        return f"{bar}</progress> <code>{html.escape(self.text)}</code>"


class SweepResult:
    """What :func:`sweep` did: ``archive`` (its path), ``summary`` (the
    :class:`~ubfmpc.sweep.SweepSummary`: ``total``, ``skipped``, ``completed``, ``failed`` as
    (task, error), ``warned``, ``damaged``) and ``run_ids``, the runs of the sweep's grid in
    its order (the archive may hold others)."""

    def __init__(self, archive: Path, summary: SweepSummary, run_ids: Sequence[str]) -> None:
        self.archive, self.summary, self.run_ids = archive, summary, tuple(run_ids)

    def __repr__(self) -> str:
        return f"SweepResult({self.archive}: {self.summary.counts()})"

    def runs(self) -> list[Run]:
        """The sweep's runs as :func:`load` reads them (failed ones with their status)."""
        by_id = {r.run_id: r for r in load(self.archive)}
        return [by_id[rid] for rid in self.run_ids if rid in by_id]


def _paths(value: Any, where: str) -> list[Path]:
    """One path or a non-empty list of them (:class:`TypeError` naming ``where`` if not)."""
    if isinstance(value, str | os.PathLike):
        return [Path(value)]
    if (
        isinstance(value, Sequence)
        and value
        and all(isinstance(v, str | os.PathLike) for v in value)
    ):
        return [Path(v) for v in value]
    raise TypeError(
        f"{where}: expected the path of a config or sweep file, or a list of config paths, "
        f"got {type(value).__name__} {value!r:.40}"
    )


def _names(value: Any, where: str) -> list[str] | None:
    """``"ubf,win"`` or ``["ubf", "win"]`` → a list of names; None stays None."""
    if value is None:
        return None
    if isinstance(value, str):
        return [v.strip() for v in value.split(",") if v.strip()]
    if isinstance(value, Sequence) and all(isinstance(v, str) for v in value):
        return list(value)
    raise TypeError(
        f"{where}: expected names such as 'ubf,win' or ['ubf', 'win'], got {value!r:.40}"
    )


def _axes(value: Any, where: str) -> dict[str, list[Any]]:
    """A ``grid`` or ``zip`` argument: dotted key → a list of values, made :func:`plain`."""
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise TypeError(
            f"{where}: expected a mapping of dotted config keys to lists of values, e.g. "
            f"{{'controller.horizon': [5, 10]}}, got {type(value).__name__}"
        )
    axes = {}
    for key, values in value.items():
        if not isinstance(key, str) or not key.strip() or "=" in key:
            raise TypeError(f"{where}: expected dotted config keys, got {key!r:.40}")
        if isinstance(values, str) or not isinstance(values, Sequence | np.ndarray):
            raise TypeError(
                f"{where}[{key!r}]: expected a list of values, got {type(values).__name__}"
            )
        axes[key] = [plain(v, f"{where}[{key!r}][{i}]") for i, v in enumerate(values)]
    return axes


def _seeds(value: Any) -> str | list[int] | None:
    if value is None or isinstance(value, str):
        return value
    if isinstance(value, int | np.integer) and not isinstance(value, bool):
        return [int(value)]
    if isinstance(value, Sequence | range | np.ndarray) and all(
        isinstance(v, int | np.integer) and not isinstance(v, bool) for v in value
    ):
        return [int(v) for v in value]
    raise TypeError(
        f"seeds: expected 'a:b', 'a,b,c', an integer or a list of them, got {value!r:.40}"
    )


def sweep(
    configs: PathLike | Sequence[PathLike],
    *,
    grid: Mapping[str, Sequence[Any]] | None = None,
    zip: Mapping[str, Sequence[Any]] | None = None,
    seeds: str | int | Sequence[int] | None = None,
    estimators: str | Sequence[str] | None = None,
    costs: str | Sequence[str] | None = None,
    set: Mapping[str, Any] | None = None,
    out: PathLike | None = None,
    jobs: int = 1,
    dask: str | None = None,
    retry_failed: bool = False,
    fail_fast: bool = False,
    max_samples: int | None = None,
    max_memory: float = 0.0,
    progress: bool | Callable[[int, int], None] = True,
) -> SweepResult:
    """Run a sweep into one archive, as `ubfmpc sweep` does (docs/studies.md).

    ``configs``: experiment config files, or one sweep file (a YAML with ``configs:``, like
    configs/paper.yaml), its settings then overridden by the arguments. ``grid``: dotted key →
    values, every combination; ``zip``: dotted key → values, advancing together (as many
    each); ``seeds``: ``"a:b"`` (b excluded), ``"a,b,c"``, an integer or a list (default
    ``"0:5"``); ``estimators``, ``costs``: names (default: the sweep file's, or ubf, win and
    stcf, incf); ``set``: overrides of every run, as in :func:`run`; ``out``: the archive
    (default: the sweep file's ``out``, else results/sweep.h5; its directory is created).
    ``jobs`` worker processes, or a Dask cluster at ``dask`` (``"local"`` or an address).

    Resumable: runs already finished in the archive are skipped (``retry_failed``: failed ones
    are computed again). ``progress``: True shows a bar (a live one in a terminal, one updated
    in place in Jupyter) and the counts at the end; False shows nothing; a function is called
    as ``progress(done, to_run)`` at the start and after each archived run.

    Bad input raises, before anything runs, :class:`~ubfmpc.config.ConfigError` (one line per
    problem in ``.problems``) or :class:`~ubfmpc.sweep.SweepError` with the messages of
    `ubfmpc sweep`, or a :class:`TypeError` naming an argument of the wrong type. A failed run
    is archived with its error and counted in ``summary.failed``; an interrupt raises
    :class:`~ubfmpc.sweep.SweepInterrupted` and keeps every run finished before it.
    """
    from rich.console import Console

    from .sweep import build_spec, oversubscribed, plan_tasks, run_sweep

    if isinstance(jobs, bool) or not isinstance(jobs, int | np.integer) or jobs < 1:
        raise TypeError(f"jobs: expected an integer ≥ 1, got {jobs!r:.40}")
    if not (isinstance(progress, bool) or callable(progress)):
        raise TypeError(f"progress: expected True, False or a function (done, total), got "
                        f"{type(progress).__name__}")  # fmt: skip
    spec = build_spec(
        _paths(configs, "configs"),
        estimators=_names(estimators, "estimators"),
        costs=_names(costs, "costs"),
        seeds=_seeds(seeds),
        grid=_axes(grid, "grid"),
        zip_axes=_axes(zip, "zip"),
        overrides=overrides_of({} if set is None else set),
        out=None if out is None else _paths(out, "out")[0],
    )
    tasks = plan_tasks(spec, jobs=int(jobs), dask=dask, max_samples=max_samples,
                       max_memory=max_memory)  # fmt: skip
    for line in oversubscribed(jobs, dask):
        warnings.warn(line, stacklevel=2)
    shown = SweepProgress(spec.out, Console(stderr=True))
    on_start: Callable[[int, int], None] | None = shown.start if progress is True else None
    on_done: Callable[[RunOutcome], None] | None = shown.done if progress is True else None
    if callable(progress):
        tell = progress

        def on_start(total: int, todo: int) -> None:
            shown.todo = todo
            tell(0, todo)

        def on_done(outcome: RunOutcome) -> None:
            shown.finished += 1
            tell(shown.finished, shown.todo)

    with shown:
        summary = run_sweep(tasks, spec.out, jobs=int(jobs), dask=dask, fail_fast=fail_fast,
                            retry_failed=retry_failed, on_start=on_start,
                            on_done=on_done)  # fmt: skip
    if progress is True:
        shown.finish(summary)
    return SweepResult(spec.out, summary, [t.run_id for t in tasks])


def report(
    archive: PathLike,
    out: PathLike | None = None,
    *,
    formats: str | Sequence[str] | None = None,
    archive_tables: bool = True,
    paper_configs: Sequence[ConfigLike] | None = None,
) -> Report:
    """Report an archive, as `ubfmpc report` does: the study (every figure of merit per group of
    the keys that vary, with figures against each numeric axis) and, from the runs at the
    paper's settings, Table I, Figs. 2–4 and the claims — into ``out`` (default: beside the
    archive; created if missing). Never simulates.

    ``formats``: the table formats (``"md,csv"`` or a list; default all: md, csv, tex);
    ``archive_tables``: also
    write ``/tables/study`` and ``/tables/table1`` into the archive; ``paper_configs``: the
    configs (paths, mappings or Configs) of the paper's settings (default configs/exp1.yaml
    and configs/exp2.yaml). Returns the :class:`~ubfmpc.report.Report` record (``files``,
    ``claims``, ``study_rows``, …). Raises :class:`~ubfmpc.archive.ArchiveError` or
    :class:`~ubfmpc.report.ReportError` (the messages of `ubfmpc report`), before anything is
    written.
    """
    from .report import FORMATS, make_report

    where = Path(_paths(archive, "archive")[0])
    target = where.parent if out is None else Path(_paths(out, "out")[0])
    papers = [resolved_dict(config_of(c)) for c in paper_configs or ()]
    chosen = FORMATS if formats is None else _names(formats, "formats") or []
    return make_report(where, target, chosen, paper_configs=papers or None,
                       table_in_archive=archive_tables)  # fmt: skip
