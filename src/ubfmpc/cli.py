"""The ``ubfmpc`` command line: parse, delegate to the library, render with rich.

Heavy libraries (numpy, scipy, h5py, matplotlib) are imported inside the commands, so that
``ubfmpc --help`` starts fast. Diagnostics go to stderr; results to files and stdout.
Bad input (a config, an override, an archive) exits with status 2 and one line per problem.
"""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, NoReturn

import typer
from rich.console import Console
from typer.core import TyperCommand

if TYPE_CHECKING:
    from collections.abc import Sequence

    from .api import Run
    from .config import Config
    from .loop import RunResult

app = typer.Typer(
    name="ubfmpc",
    help=(
        "Output-feedback MPC under uniform disturbances: reproduce and extend the experiments "
        "of Kuklišová Pavelková & Belda (CoDIT 2020) on a planar parallel kinematic machine.\n\n"
        "Start with `ubfmpc run configs/exp1.yaml` (Experiment I), or check a config with "
        "`ubfmpc validate`."
    ),
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode="markdown",
)


# Examples go in the epilog, one a line, where 80 columns show them whole (an option's help
# column is too narrow for them).
RUN_EXAMPLES = """**Examples**

- `ubfmpc run configs/exp1.yaml` — Experiment I, into results/
- `ubfmpc run configs/exp2.yaml --out results/exp2 --seed 3`
- `ubfmpc run configs/exp1.yaml --set controller.horizon=20`
- `ubfmpc run configs/exp1.yaml --set model.discretization=euler --no-plot`
"""
SWEEP_EXAMPLES = """**Examples**

- `ubfmpc sweep` — the paper's sweep, configs/paper.yaml
- `ubfmpc sweep configs/exp2.yaml --seeds 0:3 --jobs 2 --out results/h.h5`
- `ubfmpc sweep configs/exp2.yaml --grid controller.horizon=5,10,20`

A noise study, the sensor's bound and the estimator's r advancing together:

```
ubfmpc sweep configs/exp2.yaml --estimators ubf --costs incf \\
  --zip sensor.noise_bound=[1e-3,1e-3,1e-3],[2e-3,2e-3,2e-3] \\
  --zip estimator.r=[1e-3,1e-3,1e-3],[2e-3,2e-3,2e-3]
```
"""
REPORT_EXAMPLES = """**Examples**

- `ubfmpc report results/paper/sweep.h5` — the report beside the archive
- `ubfmpc report results/h.h5 --out results/h-report --format md`
- `ubfmpc report results/h.h5 --no-archive-tables` — a read-only archive
"""


class HelpCommand(TyperCommand):
    """A command whose ``--help`` reads at 80 columns: a flag (``--plot/--no-plot``, ``--help``)
    shows no ``<bool>`` type, which only narrowed the description column."""

    def format_help(self, ctx: Any, formatter: Any) -> None:
        for param in self.get_params(ctx):
            if getattr(param, "is_flag", False):
                param.metavar = ""
        super().format_help(ctx, formatter)


# Full-width tables when the output goes to a file or a pipe, not rich's 80-column default.
err = Console(stderr=True, width=None if sys.stderr.isatty() else 160)
out = Console(width=None if sys.stdout.isatty() else 160)

ConfigArg = Annotated[
    Path, typer.Argument(help="YAML experiment config, e.g. configs/exp1.yaml.", show_default=False)
]
MaxSamplesOpt = Annotated[
    int | None,
    typer.Option(
        "--max-samples",
        min=1,
        metavar="N",
        help="Refuse a run of more samples than this (duration / Ts). [default: 10⁷]",
        show_default=False,
    ),
]
MaxMemoryOpt = Annotated[
    float,
    typer.Option(
        "--max-memory",
        min=0.0,
        metavar="GiB",
        help="Refuse a run that needs more memory; 0: half the RAM, shared by the workers.",
    ),
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        metavar="KEY=VALUE",
        help="Override a config key (a YAML value); repeatable.",
        show_default=False,
    ),
]


def _fail(lines: list[str], code: int = 2) -> NoReturn:
    for line in lines:
        err.print(f"[bold red]error:[/] {line}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


class Terminated(KeyboardInterrupt):
    """SIGTERM as an exception, raised by the handler :func:`main` installs, so that it unwinds
    like Ctrl-C: ``finally`` blocks and context managers close the archive and drop the lock."""


def _on_sigterm(signum: int, frame: object) -> None:
    raise Terminated()


def _interrupted(exc: BaseException, message: str, *, at_once: bool = False) -> NoReturn:
    """Ctrl-C (exit 130) or SIGTERM (exit 143, 128 + the signal) stopped a command.

    ``at_once``: leave without the interpreter's exit handlers. After a sweep's worker processes
    were killed, one of them may have died half-way through sending its result, and
    ``concurrent.futures`` would then wait forever at exit for a message that never completes.
    Callers pass it only once the archive is closed and the lock released.
    """
    cause = getattr(exc, "cause", exc)
    term = isinstance(cause, Terminated)
    err.print(
        f"[yellow]interrupted{' (SIGTERM)' if term else ''}[/]{message}",
        highlight=False,
        soft_wrap=True,
    )
    code = 128 + (signal.SIGTERM if term else signal.SIGINT)
    if at_once:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    raise typer.Exit(code)


def _load(config: Path, overrides: list[str]) -> Config:
    from .config import ConfigError, load_config

    try:
        return load_config(config, overrides)
    except ConfigError as exc:
        _fail(exc.problems)


@app.command(cls=HelpCommand)
def validate(config: ConfigArg, set_: SetOpt = None) -> None:
    """Check a config and print it fully resolved (every key, defaults filled in).

    Exits with status 2 and one line per problem (file, key, expected, found) if it is invalid.
    """
    from rich.syntax import Syntax

    from .config import build_plant, resolved_dict, resolved_yaml
    from .health import declared_mismatch

    cfg = _load(config, set_ or [])
    out.print(Syntax(resolved_yaml(cfg), "yaml", theme="ansi_dark", background_color="default"))
    _warn(declared_mismatch(resolved_dict(cfg), build_plant(cfg)[1].output_names))
    err.print(f"[green]ok:[/] {config} is valid")


def _samples(max_samples: int | None) -> dict[str, int]:
    return {} if max_samples is None else {"max_samples": max_samples}


def _note_cold_cache() -> None:
    """Say so when the first run on this machine will compile the numba kernels (≈ 50 s)."""
    from .kernels import COLD_CACHE_NOTE, cache_is_warm

    if not cache_is_warm():
        err.print(f"[cyan]note:[/] {COLD_CACHE_NOTE} …", highlight=False)


def _warn(lines: Sequence[str], where: str = "") -> None:
    for line in lines:
        err.print(f"[yellow]warning:[/] {where}{line}", highlight=False, soft_wrap=True)


def _simulate(cfg: Config) -> Run:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .api import run
    from .config import reference_of

    total = reference_of(cfg).t.shape[0] - 1
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeRemainingColumn(),
    )
    label = f"{cfg.name} {cfg.estimator.kind}&{cfg.controller.cost} seed {cfg.seed}"
    _note_cold_cache()
    if not err.is_terminal:  # no live bar in a log: say that the run has started
        err.print(f"running {label}: {total} steps", highlight=False)
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(label, total=total)
        return run(cfg, progress=lambda k: bar.update(task, completed=k + 1))


def _summary_table(cfg: Config, result: RunResult, metrics: dict) -> None:
    import numpy as np
    from rich.table import Table

    from .metrics import display_unit
    from .paper import TABLE1, combo_label, is_paper_plant

    info = result.plant
    exp1 = cfg.reference.stop_at is None and is_paper_plant(info.name)  # Table I: Exp. I
    paper = TABLE1.get((cfg.estimator.kind, cfg.controller.cost)) if exp1 else None
    title = (f"{cfg.name}: {combo_label(cfg.estimator.kind, cfg.controller.cost)}, "
             f"seed {cfg.seed}, {result.steps} samples")  # fmt: skip

    def table(
        names: Sequence[str], rows: list[tuple[str, np.ndarray, float, str]], title: str = ""
    ) -> Table:
        t = Table(title=title or None, min_width=len(title) + 4 if title else None)  # no wrap
        t.add_column("figure of merit")
        for head in names:
            t.add_column(head, justify="right")
        for name, values, scale, fmt in rows:
            t.add_row(name, *(fmt.format(v * scale) for v in values))
        return t

    milli = display_unit("rmse_y")[::2]  # (scale, format)
    outputs = [("rmse_y [10⁻³]  (eq. 31)", metrics["rmse_y"], *milli)]
    if paper is not None:
        outputs.append(("paper Table I, Exp. I [10⁻³]", np.array(paper), *milli))
    outputs.append(("rmse_y_true [10⁻³]", metrics["rmse_y_true"], *milli))
    if np.all(np.isfinite(metrics["hold_p2p"])):
        outputs.append(("hold peak-to-peak [10⁻³]", metrics["hold_p2p"], *milli))
        outputs.append(("hold std [10⁻³]", metrics["hold_std"], *milli))
    out.print(table(info.output_names, outputs, title))
    states = [
        ("rmse x̂ − x [10⁻³]", metrics["rmse_x_hat"], *milli),
        (
            "enclosure in the box [%]",
            metrics["enclosure_rate"],
            *display_unit("enclosure_rate")[::2],
        ),
    ]
    out.print(table(info.state_names, states))
    if paper is not None:
        err.print(
            "note: the paper publishes neither the robot's dimensions nor Ts, the turning points "
            "or the timing; ours were chosen so that the RMSE lands in Table I's magnitude — "
            "compare magnitudes, not digits (docs/reproduction.md)",
            highlight=False,
        )
    if cfg.reference.stop_at is not None and not np.all(np.isfinite(metrics["hold_p2p"])):
        err.print(
            f"[yellow]note:[/] no hold statistics: reference.hold = {cfg.reference.hold:g} s "
            "leaves fewer than 2 samples after the 1 s of settling",
            highlight=False,
        )

    if "constraint_violated_steps" in metrics:
        out.print(_constraints_table(result, metrics))

    def shown(metric: str) -> str:
        scale, unit, fmt = display_unit(metric)
        return f"{fmt.format(metrics[metric] * scale)} {unit}"

    parts = ", ".join(
        f"{p} {shown(f'timing_{p}_median')}" for p in ("model", "controller", "plant", "estimator")
    )
    out.print(
        f"empty-intersection events: {int(metrics['empty_events'])}   "
        f"median step {shown('step_median')} ({parts})   "
        f"real-time factor {metrics['real_time_factor']:.1f} "
        f"at Ts = {cfg.sampling_period * 1e3:g} ms"
    )


def _constraints_table(result: RunResult, metrics: dict) -> Any:
    """The figures of merit of each constraint (docs/constraints.md), and the fallbacks."""
    from rich.table import Table

    from .metrics import constraint_label

    steps = max(result.steps - 1, 0)
    t = Table(title=f"constraints: {int(metrics['infeasible_steps'])} of {result.steps} MPC steps "
                    "fell back (hard problem infeasible)")  # fmt: skip
    t.add_column("constraint")
    t.add_column("active in the plan (steps)", justify="right")
    t.add_column(f"violated by the true plant (of {steps} steps)", justify="right")
    t.add_column("largest violation", justify="right")
    for i, c in enumerate(result.constraints):
        t.add_row(constraint_label(i, c), str(int(metrics["constraint_active_steps"][i])),
                  str(int(metrics["constraint_violated_steps"][i])),
                  f"{metrics['constraint_max_violation'][i]:.3g}")  # fmt: skip
    return t


def _run_figures(result: RunResult, plant: Any, out_dir: Path, stem: str) -> list[Path]:
    """The one-run figures; a plant's ``draw`` that fails is a warning (the rest is written)."""
    import warnings

    from .plots import save_run_figures
    from .plots.files import PlantDrawWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", PlantDrawWarning)
        figures = save_run_figures(result, plant, out_dir, stem)
    for w in caught:
        if issubclass(w.category, PlantDrawWarning):
            _warn([str(w.message)])
        else:
            warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return figures


@app.command(cls=HelpCommand, epilog=RUN_EXAMPLES)
def run(
    config: ConfigArg,
    out_dir: Annotated[
        Path,
        typer.Option("--out", "-o", metavar="DIR", help="Directory for the archive and figures."),
    ] = Path("results"),
    set_: SetOpt = None,
    seed: Annotated[
        int | None, typer.Option(metavar="N", help="Seed of the run (overrides the config's).")
    ] = None,
    plot: Annotated[bool, typer.Option(help="Write PNG figures beside the archive.")] = True,
    force: Annotated[
        bool,
        typer.Option("--force", help="Replace an archive of this name holding another run."),
    ] = False,
    max_samples: MaxSamplesOpt = None,
    max_memory: MaxMemoryOpt = 0.0,
) -> None:
    """Run one closed-loop experiment: simulate, archive (HDF5) and plot.

    Writes `OUT/<name>-<estimator>-<cost>-s<seed>.h5` — with a `--set` that changes the
    resolved config, the name also carries the first 8 hex digits of the run id
    (`…-s0-1a2b3c4d.h5`), so runs with other settings never collide — and, unless
    `--no-plot`, PNG figures beside it (outputs vs reference, tracking error, inputs, estimate
    with its box, and the plant's drawing: the robot's XY path); OUT is created if missing.
    Then prints the figures of merit (beside the paper's Table I for the robot) and any
    warnings (a run whose hard constraints were infeasible at some steps fell back to the soft
    problem there: it completes with a warning, exit 0). Exits 1 if the run failed numerically
    (the failed run is archived with the step and the reason), 2 on bad input or when the
    output cannot be written, 130 on Ctrl-C and 143 on SIGTERM (nothing written).
    """
    from .api import archive_path, check_replace
    from .archive import ArchiveError
    from .atomic import OutputDirError, make_output_dir
    from .budget import Budget, budget_problems
    from .config import build_plant, resolved_dict

    overrides = list(set_ or []) + ([f"seed={seed}"] if seed is not None else [])
    cfg = _load(config, overrides)
    info = build_plant(cfg)[1]
    budget = Budget(max_memory=int(max_memory * 2**30), **_samples(max_samples))
    over = budget_problems(cfg, info.n, info.nu, info.ny, budget)
    if over:
        _fail([f"{config}: {p}" for p in over])
    # a --set that leaves the resolved config as the file has it (a default restated) is no
    # other setting: the run keeps the file's name
    seeded = [f"seed={seed}"] if seed is not None else []
    changed = bool(set_) and resolved_dict(cfg) != resolved_dict(_load(config, seeded))
    path = archive_path(out_dir, cfg, with_id=changed)
    try:
        make_output_dir(out_dir)
        if not force:
            check_replace(path, cfg)  # before simulating; the publish checks again
    except (OutputDirError, ArchiveError) as exc:
        _fail([str(exc)])
    try:  # the archive is written to a temporary file published in one step: all or nothing
        done = _simulate(cfg)
        result, metrics = done.result, done.metrics
        done.save(path, force=force)
    except KeyboardInterrupt as exc:
        _interrupted(exc, "; nothing was written")
    except (ArchiveError, OSError) as exc:
        _fail([f"could not write {path}: {exc}; nothing was written"])
    err.print(f"[green]archive:[/] {path}")
    if plot:
        try:  # each figure is written to a temporary file renamed into place
            figures = _run_figures(result, build_plant(cfg)[0], out_dir, path.stem)
        except KeyboardInterrupt as exc:
            _interrupted(exc, f" while writing the figures; the archive {path} is complete")
        except OSError as exc:
            _fail([f"could not write the figures to {out_dir}: {exc}; the archive {path} is "
                   "complete, figures written before the error are complete, no partial file "
                   "is left"])  # fmt: skip
        names = ", ".join(f.name.removeprefix(path.stem + "-") for f in figures)
        err.print(
            f"[green]figures:[/] {out_dir}/{path.stem}-{{{names}}}", highlight=False, soft_wrap=True
        )
    _summary_table(cfg, result, metrics)
    _warn(result.warnings)
    if result.status != "complete":
        _fail([f"the run failed at {result.error}"], code=1)


@app.command(cls=HelpCommand)
def show(
    archive: Annotated[Path, typer.Argument(help="An HDF5 archive written by ubfmpc.")],
    verify: Annotated[
        bool,
        typer.Option(
            help="Read every run's data, so that a damaged run (a missing dataset, a chunk "
            "whose checksum fails) is listed as damaged; off: attributes and metrics only, "
            "faster on large archives."
        ),
    ] = True,
) -> None:
    """Print what an archive holds: its runs, their status, config summary and metrics.

    A sweep's runs are sorted by its swept keys (those whose values differ between the runs,
    the seed aside), each shown in a column of its own, then by seed. Damaged runs are listed
    as such (a resumed `ubfmpc sweep` recomputes them).
    """
    import numpy as np
    from rich import box
    from rich.table import Table

    from .archive import ArchiveError, list_runs
    from .archive.store import REDO_DAMAGED
    from .config import flatten, varying_keys
    from .report.study import find_study, value_label

    try:
        runs = list_runs(archive, verify=verify)
    except ArchiveError as exc:
        _fail([str(exc)])
    study = find_study([r for r in runs if r.config])  # a damaged run may have lost its config
    runs = [r for g in study.groups.values() for r in g] + [r for r in runs if not r.config]
    swept = [k for k in study.axes if k not in ("estimator.kind", "controller.cost")]
    t = Table(title=f"{archive}: {len(runs)} run(s)", box=box.SIMPLE_HEAD)
    t.add_column("run_id", no_wrap=True)
    t.add_column("name")
    for key in swept:
        t.add_column(key, justify="right")
    t.add_column("estimator & cost", no_wrap=True)
    t.add_column("seed", justify="right")
    t.add_column("steps", justify="right")
    t.add_column("rmse_y [10⁻³]", justify="right", no_wrap=True)
    constrained = any("infeasible_steps" in r.metrics for r in runs)
    if constrained:  # the constraints' figures (docs/constraints.md)
        t.add_column("fell back (steps)", justify="right")
        t.add_column("violated (steps, per constraint)", justify="right")
    t.add_column("status")
    for r in runs:
        rmse = r.metrics.get("rmse_y")
        rmse_s = "—" if rmse is None else " ".join(f"{v * 1e3:.3f}" for v in np.ravel(rmse))
        limits = []
        if constrained:
            violated = r.metrics.get("constraint_violated_steps")
            per = "—" if violated is None else " ".join(map(str, np.ravel(violated)))
            limits = [str(r.metrics.get("infeasible_steps", "—")), per]
        status = "complete" if r.status == "complete" else f"[red]{r.status}[/]: {r.error}"
        if r.warnings:
            status += f" [yellow]({len(r.warnings)} warning{'s' if len(r.warnings) > 1 else ''})[/]"
        flat = flatten(r.config)
        axes = [value_label(flat.get(k)) if r.config else "—" for k in swept]
        t.add_row(r.run_id, r.name, *axes, f"{r.estimator} & {r.cost}", str(r.seed),
                  str(r.steps), rmse_s, *limits, status)  # fmt: skip
    out.print(t)
    differ = varying_keys([r.config for r in runs], ignore=("seed", "name"))
    if differ:
        d = Table(title="config keys that differ between the runs", box=box.SIMPLE_HEAD)
        d.add_column("key")
        d.add_column("values")
        for key, values in differ.items():
            d.add_row(key, ", ".join(json.dumps(v) for v in values))
        out.print(d)
    for r in runs:
        _warn(r.warnings, f"{r.run_id}: ")
    damaged = [r.run_id for r in runs if r.status == "damaged"]
    if damaged:
        _warn([f"{len(damaged)} damaged run(s) ({', '.join(damaged[:5])}"
               f"{', …' if len(damaged) > 5 else ''}): {REDO_DAMAGED}"])  # fmt: skip


def _csv(text: str | None) -> list[str] | None:
    return None if text is None else [v.strip() for v in text.split(",") if v.strip()]


@app.command(cls=HelpCommand, epilog=SWEEP_EXAMPLES)
def sweep(
    configs: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Experiment configs, or one sweep file (a YAML with `configs:`, like "
            "configs/paper.yaml). None: the paper sweep, configs/paper.yaml.",
            show_default=False,
        ),
    ] = None,
    estimators: Annotated[
        str | None,
        typer.Option(metavar="LIST", help="Comma-separated estimators. [default: ubf,win]"),
    ] = None,
    costs: Annotated[
        str | None, typer.Option(metavar="LIST", help="Comma-separated costs. [default: stcf,incf]")
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(metavar="SEEDS", help="`a:b` (b excluded), `a,b,c` or one. [default: 0:5]"),
    ] = None,
    set_: SetOpt = None,
    grid: Annotated[
        list[str] | None,
        typer.Option(
            metavar="KEY=V1,V2",
            help="A grid axis (every combination with the others); repeatable.",
            show_default=False,
        ),
    ] = None,
    zip_: Annotated[
        list[str] | None,
        typer.Option(
            "--zip",
            metavar="KEY=V1,V2",
            help="Axes that advance together (as many values each); repeatable.",
            show_default=False,
        ),
    ] = None,
    jobs: Annotated[
        int, typer.Option("--jobs", "-j", min=1, metavar="N", help="Parallel worker processes.")
    ] = 1,
    dask: Annotated[
        str | None,
        typer.Option(
            metavar="ADDRESS",
            help="Run on a Dask cluster: `tcp://host:port`, or `local` (--jobs workers here); "
            "needs `pip install 'ubfmpc[dask]'`.",
            show_default=False,
        ),
    ] = None,
    out_path: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="FILE",
            help="The archive (its directory is created if missing). [default: a sweep file's "
            "`out`, else results/sweep.h5]",
        ),
    ] = None,
    fail_fast: Annotated[
        bool, typer.Option("--fail-fast", help="Stop at the first failed run.")
    ] = False,
    retry_failed: Annotated[
        bool, typer.Option("--retry-failed", help="Recompute runs archived as failed.")
    ] = False,
    max_samples: MaxSamplesOpt = None,
    max_memory: MaxMemoryOpt = 0.0,
) -> None:
    """Run the grid configs × estimators × costs × grid axes × zipped axes × seeds into one
    archive.

    `--grid` axes multiply (every combination); `--zip` axes advance together (the i-th value of
    each). Then `ubfmpc report` finds the study's axes — the keys whose values differ — and
    tabulates and plots every figure of merit against them.

    Resumable: runs already finished in the archive are skipped, so rerunning an interrupted
    sweep computes only what is missing (a run is identified by the hash of its resolved
    config). Failed runs are archived with their error and listed at the end; the exit status
    is 1 if any failed, 2 on bad input or an archive that cannot be written (disk full), 130 on
    Ctrl-C and 143 on SIGTERM (the finished runs stay archived; rerun to resume).
    """
    from .api import SweepProgress
    from .config import ConfigError
    from .sweep import (
        SweepError,
        SweepInterrupted,
        build_spec,
        oversubscribed,
        plan_tasks,
        run_sweep,
    )

    paths = list(configs or [Path("configs/paper.yaml")])
    try:
        spec = build_spec(paths, estimators=_csv(estimators), costs=_csv(costs), seeds=seeds,
                          grid=grid or [], zip_axes=zip_ or [], overrides=set_ or [],
                          out=out_path)  # fmt: skip
        tasks = plan_tasks(spec, jobs=jobs, dask=dask, max_samples=max_samples,
                           max_memory=max_memory)  # fmt: skip
    except ConfigError as exc:
        _fail(exc.problems)
    except SweepError as exc:
        _fail([str(exc)])
    except KeyboardInterrupt as exc:
        _interrupted(exc, "; nothing was written")
    _note_cold_cache()
    _warn(oversubscribed(jobs, dask))
    try:
        with SweepProgress(spec.out, err) as shown:
            summary = run_sweep(tasks, spec.out, jobs=jobs, dask=dask, fail_fast=fail_fast,
                                retry_failed=retry_failed, on_start=shown.start,
                                on_done=shown.done)  # fmt: skip
    except SweepError as exc:
        _fail([str(exc)])
    except SweepInterrupted as exc:
        _interrupted(
            exc,
            f" after {exc.done} of {exc.todo} runs; rerun the same command to resume "
            f"(the archive {spec.out} keeps every run finished, {exc.summary.skipped + exc.done} "
            f"of the {exc.summary.total} in the grid)",
            at_once=jobs > 1 and dask is None,
        )
    except KeyboardInterrupt as exc:  # while the archive was opened or closed
        _interrupted(
            exc,
            f"; rerun the same command to resume ({spec.out} keeps every run finished)",
            at_once=jobs > 1 and dask is None,
        )
    shown.finish(summary)
    redone = {*summary.completed, *(task.run_id for task, _ in summary.failed)}
    _warn([f"{rid}: damaged in the archive ({why}), so it was computed again"
           if rid in redone else f"{rid}: damaged in the archive ({why}); not computed again "
           "yet — rerun the same command" for rid, why in summary.damaged.items()])  # fmt: skip
    if summary.warned:
        err.print(f"[yellow]{len(summary.warned)} run(s) with warnings[/] (`ubfmpc show` lists "
                  "them all):", highlight=False)  # fmt: skip
        for task, warnings in summary.warned[:10]:
            _warn(warnings[:1], f"{task.run_id} {task.label}: ")
    if summary.failed:
        raise typer.Exit(1)


@app.command(cls=HelpCommand, epilog=REPORT_EXAMPLES)
def report(
    archive: Annotated[Path, typer.Argument(help="An HDF5 archive of ubfmpc runs (a sweep).")],
    out_dir: Annotated[
        Path | None,
        typer.Option(
            "--out",
            "-o",
            metavar="DIR",
            help="Directory for the report. [default: beside the archive]",
        ),
    ] = None,
    formats: Annotated[
        str,
        typer.Option("--format", "-f", metavar="LIST", help="Comma-separated table formats."),
    ] = "md,csv,tex",
    archive_tables: Annotated[
        bool,
        typer.Option(help="Write the tables into the archive too (off: leave it untouched)."),
    ] = True,
    paper_config: Annotated[
        list[Path] | None,
        typer.Option(
            "--paper-config",
            metavar="YAML",
            help="A config of the paper's settings; repeatable. [default: configs/exp1.yaml, "
            "configs/exp2.yaml]",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Report an archive: its study (every figure of merit per group of the keys that vary,
    with figures against each numeric axis) and, from the runs at the paper's settings, the
    paper's Table I, Figs. 2–4 and claims (a)–(f).

    Never re-simulates: everything comes from the archived runs. Writes `report.md` (it opens
    with what was swept), `study.{csv,md}`, `study-<key>.png`, `table1.{md,csv,tex}`, the
    paper's figures as PNG and PDF, and `/tables/study`, `/tables/table1` into the archive.
    The study's axes are the config keys whose values differ between the runs (seed aside, name
    where it tells runs apart); runs are grouped by all of them, seeds are replicates. Table I
    and the claims use only the runs whose resolved config equals configs/exp1.yaml or
    configs/exp2.yaml (or the --paper-config files) apart from seed, name, estimator and cost.

    Damaged runs are left out with a warning. An archive a sweep is writing is refused at
    once (exit 2), before anything is read or written; while the report writes the archive's
    tables it holds the sweep's lock, so no sweep starts meanwhile.
    """
    from rich import box
    from rich.table import Table

    from .api import report as make_report
    from .archive import ArchiveError
    from .archive.store import REDO_DAMAGED
    from .config import ConfigError
    from .report import FORMATS, ReportError

    chosen = _csv(formats) or []
    unknown = sorted(set(chosen) - set(FORMATS))
    if unknown:
        _fail([f"--format: unknown {', '.join(unknown)}; expected some of {', '.join(FORMATS)}"])
    target = out_dir or archive.parent
    try:
        rep = make_report(archive, target, formats=chosen, paper_configs=paper_config,
                          archive_tables=archive_tables)  # fmt: skip
    except ConfigError as exc:  # a --paper-config
        _fail(exc.problems)
    except (ArchiveError, ReportError) as exc:
        _fail([str(exc)])
    except OSError as exc:
        _fail([f"could not write the report to {target}: {exc}"])
    except KeyboardInterrupt as exc:
        _interrupted(exc, f"; the report in {target} is incomplete, rerun the same command")
    if rep.table1_rows:
        header, rows = rep.table1_grid()
        t = Table(title="Table I — Experiment I, RMSE_i (eq. 31) × 10⁻³: ours (mean ± std, n) | "
                  "paper", box=box.SIMPLE_HEAD)  # fmt: skip
        for head in header:
            t.add_column(head, justify="right" if head != header[0] else "left")
        for row in rows:
            t.add_row(*row)
        out.print(t)
    if not rep.table1_rows and rep.study_rows:
        axes = list(rep.study.axes) if rep.study is not None else []
        t = Table(title="RMSE of the outputs (eq. 31) per group: mean ± ci95 (n seeds)",
                  box=box.SIMPLE_HEAD)  # fmt: skip
        for head in (*axes, "output", "rmse_y"):
            t.add_column(head)
        for r in (r for r in rep.study_rows if r["metric"] == "rmse_y"):
            stat = f"{r['mean']:.4g} ± {r['ci95']:.2g} ({r['n']})"
            t.add_row(*(json.dumps(r[a]) if not isinstance(r[a], str) else r[a] for a in axes),
                      r["component"], stat)  # fmt: skip
        out.print(t)
    colour = {"holds": "green", "does not hold": "red", "cannot be checked": "yellow"}
    colour.update({c.verdict: "yellow" for c in rep.claims if c.verdict.startswith("holds (")})
    for claim in rep.claims:
        c = colour.get(claim.verdict, "white")
        out.print(f"({claim.key}) {claim.statement}: [{c}]{claim.verdict}[/]", highlight=False)
    for note in rep.notes:
        err.print(f"[yellow]note:[/] {note}", highlight=False)
    damaged = [e for e in rep.failed if e.status == "damaged"]
    _warn([f"{e.run_id} is damaged ({e.error}): left out of the report" for e in damaged])
    if damaged:
        _warn([REDO_DAMAGED[0].upper() + REDO_DAMAGED[1:]])
    if rep.failed:
        err.print(f"[red]{len(rep.failed)} run(s) failed or unreadable — listed in report.md[/]")
    err.print(f"[green]report:[/] {target / 'report.md'} ({len(rep.files)} files)")


@app.command(cls=HelpCommand)
def compare(
    runs: Annotated[
        list[str],
        typer.Argument(
            help="Two or more archives (all their complete runs, seeds as replicates) or runs "
            "of them, `path.h5:RUN_ID` (`ubfmpc show` lists the ids).",
            show_default=False,
        ),
    ],
    plot: Annotated[
        Path | None,
        typer.Option(
            help="Write a figure overlaying the runs' outputs, errors and inputs, in the format "
            "of its extension (.png, .pdf, .svg, …).",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Compare runs: the config keys that differ, side by side, and every figure of merit of
    each side (`metric[component]`, in the units `ubfmpc run` prints) with its difference to
    the first; where the sides share seeds, the paired mean difference (other − first) and its
    95 % confidence interval (from two pairs on). Figures that apply to no side are left out.

    Exits 2 if an archive or a run id cannot be read, if the runs are of different plants, or
    if `--plot` names no image file (checked first); 130 on Ctrl-C, which never leaves a
    partial figure (it is written to a temporary file renamed into place).
    """
    try:
        _compare(runs, plot)
    except KeyboardInterrupt as exc:
        _interrupted(exc, f"; {'no figure was written' if plot is not None else 'nothing written'}")


def _compare(runs: list[str], plot: Path | None) -> None:
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    from .archive import ArchiveError
    from .compare import (
        CompareError,
        config_differences,
        metric_rows,
        resolve,
        run_labels,
        same_plant,
    )
    from .metrics import display_unit

    if len(runs) < 2:
        _fail(["compare needs at least two archives or runs, e.g. `ubfmpc compare a.h5 b.h5`"])
    if plot is not None:
        from .plots.files import figure_path_problem

        problem = figure_path_problem(plot)
        if problem is not None:
            _fail([f"--plot {problem}"])
    try:
        sides = [resolve(arg) for arg in runs]
        same_plant(sides)
    except (ArchiveError, CompareError) as exc:
        _fail([str(exc)])
    heads = [f"{chr(65 + i)}: {s.label} ({len(s.runs)} run{'s' if len(s.runs) > 1 else ''})"
             for i, s in enumerate(sides)]  # fmt: skip
    differ = config_differences(sides)
    t = Table(title="config keys that differ (… : varies within a side)", box=box.SIMPLE_HEAD)
    t.add_column("key")
    for head in heads:
        t.add_column(head)
    for key, values in differ.items():
        t.add_row(key, *values)
    out.print(t if differ else "the configs are the same (apart from name)")
    m = Table(title="figures of merit: mean over each side's runs", box=box.SIMPLE_HEAD)
    m.add_column("metric")
    m.add_column("unit")
    for head in heads:
        m.add_column(head.split(":")[0], justify="right")
    for i in range(1, len(sides)):
        m.add_column(f"{chr(65 + i)} − A", justify="right")
        m.add_column(f"paired {chr(65 + i)} − A ± ci95 (n)", justify="right")
    for row in metric_rows(sides):  # in the units `ubfmpc run` prints
        name = row["metric"] + (f"[{row['component']}]" if row["component"] else "")
        scale, unit, _ = display_unit(row["metric"])
        unit = unit if unit == "%" else f"{unit} {row['unit']}".strip()
        cells = [f"{v * scale:.4g}" for v in row["means"]]
        for d, p in zip(row["diffs"], row["paired"], strict=True):
            cells.append(f"{d * scale:+.3g}")
            ci = "" if p is None or p[2] < 2 else f" ± {p[1] * scale:.2g}"
            cells.append("—" if p is None else f"{p[0] * scale:+.3g}{ci} ({p[2]})")
        m.add_row(escape(name), unit, *cells)
    out.print(m)
    if plot is not None:
        from .plots import plot_overlay
        from .plots.files import save_figure

        labelled = {label: r.result for label, r in run_labels(sides, per_side=3)}
        try:
            save_figure(plot_overlay(labelled), plot)
        except ArchiveError as exc:  # a run's trajectories are read for the figure only
            _fail([f"{exc}; no figure was written"])
        except (OSError, RuntimeError) as exc:  # RuntimeError: e.g. .pgf without LaTeX
            _fail([f"could not write {plot}: {exc}; nothing was written"])
        err.print(f"[green]figure:[/] {plot}")


def main() -> None:
    """Console-script entry point.

    SIGTERM is made to behave like Ctrl-C (see :class:`Terminated`); each command says what was
    kept and exits with 128 + the signal number (130 for SIGINT, 143 for SIGTERM).
    """
    signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        app()
    except KeyboardInterrupt as exc:  # outside a command (e.g. while parsing arguments)
        _exit_interrupted(exc)


def _exit_interrupted(exc: KeyboardInterrupt) -> NoReturn:
    try:
        _interrupted(exc, "")
    except typer.Exit as stop:
        sys.exit(stop.exit_code)


if __name__ == "__main__":
    main()
