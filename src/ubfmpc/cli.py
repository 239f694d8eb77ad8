"""The ``ubfmpc`` command line: parse, delegate to the library, render with rich.

Heavy libraries (numpy, scipy, h5py, matplotlib) are imported inside the commands, so that
``ubfmpc --help`` starts fast. Diagnostics go to stderr; results to files and stdout.
Bad input (a config, an override, an archive) exits with status 2 and one line per problem.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer
from rich.console import Console

if TYPE_CHECKING:
    from .config import Config
    from .experiment import RunResult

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
err = Console(stderr=True)
out = Console()

ConfigArg = Annotated[
    Path, typer.Argument(help="YAML experiment config, e.g. configs/exp1.yaml.", show_default=False)
]
SetOpt = Annotated[
    list[str] | None,
    typer.Option(
        "--set",
        "-s",
        help="Override a config key, `key.path=value` (YAML value), repeatable; e.g. "
        "`--set controller.horizon=20 --set estimator.kind=win`.",
        show_default=False,
    ),
]


def _fail(lines: list[str], code: int = 2) -> NoReturn:
    for line in lines:
        err.print(f"[bold red]error:[/] {line}", highlight=False, soft_wrap=True)
    raise typer.Exit(code)


def _load(config: Path, overrides: list[str]) -> Config:
    from .config import ConfigError, load_config

    try:
        return load_config(config, overrides)
    except ConfigError as exc:
        _fail(exc.problems)


@app.command()
def validate(config: ConfigArg, set_: SetOpt = None) -> None:
    """Check a config and print it fully resolved (every key, defaults filled in).

    Exits with status 2 and one line per problem (file, key, expected, found) if it is invalid.
    """
    from rich.syntax import Syntax

    from .config import resolved_yaml

    cfg = _load(config, set_ or [])
    out.print(Syntax(resolved_yaml(cfg), "yaml", theme="ansi_dark", background_color="default"))
    err.print(f"[green]ok:[/] {config} is valid")


def _archive_path(out_dir: Path, cfg: Config) -> Path:
    return out_dir / f"{cfg.name}-{cfg.estimator.kind}-{cfg.controller.cost}-s{cfg.seed}.h5"


def _check_out_dir(out_dir: Path) -> None:
    import os

    if not out_dir.is_dir():
        _fail([f"output directory {out_dir} does not exist; create it or pass --out DIR"])
    if not os.access(out_dir, os.W_OK | os.X_OK):
        _fail([f"output directory {out_dir} is not writable; pass --out DIR"])


def _simulate(cfg: Config) -> RunResult:
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .config import reference_of
    from .experiment import run_experiment

    total = reference_of(cfg).t.shape[0] - 1
    columns = (
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} steps"),
        TimeRemainingColumn(),
    )
    label = f"{cfg.name} {cfg.estimator.kind}&{cfg.controller.cost} seed {cfg.seed}"
    with Progress(*columns, console=err, transient=True) as bar:
        task = bar.add_task(label, total=total)
        return run_experiment(cfg, progress=lambda k: bar.update(task, completed=k + 1))


def _summary_table(cfg: Config, result: RunResult, metrics: dict) -> None:
    import numpy as np
    from rich.table import Table

    from .paper import TABLE1, combo_label

    exp1 = cfg.reference.stop_at is None  # Table I is Experiment I
    paper = TABLE1.get((cfg.estimator.kind, cfg.controller.cost)) if exp1 else None
    t = Table(title=f"{cfg.name}: {combo_label(cfg.estimator.kind, cfg.controller.cost)}, "
              f"seed {cfg.seed}, {result.steps} steps")  # fmt: skip
    t.add_column("figure of merit")
    for head in ("x_TCP", "y_TCP", "ψ"):
        t.add_column(head, justify="right")

    def row(name: str, values: np.ndarray, scale: float = 1e3, fmt: str = "{:.3f}") -> None:
        t.add_row(name, *(fmt.format(v * scale) for v in values[:3]))

    row("rmse_y [10⁻³]  (eq. 31)", metrics["rmse_y"])
    if paper is not None:
        row("paper Table I, Exp. I [10⁻³]", np.array(paper))
    row("rmse_y_true [10⁻³]", metrics["rmse_y_true"])
    row("rmse x̂ pose [10⁻³]", metrics["rmse_x_hat"][:3])
    row("rmse x̂ velocity [10⁻³]", metrics["rmse_x_hat"][3:])
    row("enclosure pose [%]", metrics["enclosure_rate"][:3], 100, "{:.1f}")
    row("enclosure velocity [%]", metrics["enclosure_rate"][3:], 100, "{:.1f}")
    if np.all(np.isfinite(metrics["hold_p2p"])):
        row("hold peak-to-peak [10⁻³]", metrics["hold_p2p"])
    out.print(t)
    step = metrics["step_median"]
    parts = ", ".join(
        f"{p} {metrics[f'timing_{p}_median'] * 1e6:.0f} µs"
        for p in ("model", "controller", "plant", "estimator")
    )
    out.print(
        f"empty-intersection events: {int(metrics['empty_events'])}   "
        f"median step {step * 1e3:.2f} ms ({parts})   "
        f"real-time factor {metrics['real_time_factor']:.1f} "
        f"at Ts = {cfg.sampling_period * 1e3:g} ms"
    )


@app.command()
def run(
    config: ConfigArg,
    out_dir: Annotated[
        Path, typer.Option("--out", "-o", help="Directory for the archive and the figures.")
    ] = Path("results"),
    set_: SetOpt = None,
    seed: Annotated[
        int | None, typer.Option(help="Seed of the run (overrides the config's `seed`).")
    ] = None,
    plot: Annotated[bool, typer.Option(help="Write PNG figures beside the archive.")] = True,
) -> None:
    """Run one closed-loop experiment: simulate, archive (HDF5) and plot.

    Writes `OUT/<name>-<estimator>-<cost>-s<seed>.h5` and, with `--plot`, PNG figures beside it
    (outputs vs reference, tracking error, inputs, estimate with its box, XY path), then prints
    the figures of merit beside the paper's Table I. Exits 1 if the run failed numerically (the
    failed run is archived with the step and the reason), 2 on bad input.
    """
    from .archive import ArchiveError, write_single_run
    from .config import pkm_params, reference_of, resolved_dict
    from .metrics import compute_metrics

    overrides = list(set_ or []) + ([f"seed={seed}"] if seed is not None else [])
    cfg = _load(config, overrides)
    _check_out_dir(out_dir)
    result = _simulate(cfg)
    metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    path = _archive_path(out_dir, cfg)
    try:
        write_single_run(path, result, config=resolved_dict(cfg), metrics=metrics)
    except (ArchiveError, OSError) as exc:
        _fail([f"could not write {path}: {exc}"])
    err.print(f"[green]archive:[/] {path}")
    if plot:
        from .plots import save_run_figures

        try:
            figures = save_run_figures(result, pkm_params(cfg), out_dir, path.stem)
        except OSError as exc:
            _fail([f"could not write the figures to {out_dir}: {exc}"])
        names = ", ".join(f.name.removeprefix(path.stem + "-") for f in figures)
        err.print(f"[green]figures:[/] {out_dir}/{path.stem}-{{{names}}}", highlight=False)
    _summary_table(cfg, result, metrics)
    if result.status != "complete":
        _fail([f"the run failed at {result.error}"], code=1)


@app.command()
def show(
    archive: Annotated[Path, typer.Argument(help="An HDF5 archive written by ubfmpc.")],
) -> None:
    """Print what an archive holds: its runs, their status, config summary and metrics."""
    from rich.table import Table

    from .archive import ArchiveError, list_runs

    try:
        runs = list_runs(archive)
    except ArchiveError as exc:
        _fail([str(exc)])
    t = Table(title=f"{archive}: {len(runs)} run(s)")
    for col in ("run_id", "name", "estimator", "cost", "seed", "status", "steps"):
        t.add_column(col)
    t.add_column("rmse_y [10⁻³]", justify="right")
    t.add_column("wall [s]", justify="right")
    for r in runs:
        rmse = r.metrics.get("rmse_y")
        rmse_s = "—" if rmse is None else " ".join(f"{v * 1e3:.3f}" for v in rmse)  # type: ignore[union-attr]
        status = r.status if not r.failed else f"[red]failed[/]: {r.error}"
        t.add_row(
            r.run_id, r.name, r.estimator, r.cost, str(r.seed), status, str(r.steps), rmse_s,
            f"{r.wall_s:.1f}",
        )  # fmt: skip
    out.print(t)


def main() -> None:
    """Console-script entry point."""
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)
