"""`ubfmpc compare` and `ubfmpc show` on real small runs: components named `metric[name]`,
values in `ubfmpc run`'s units, no rows that do not apply, a figure sized from the plant whose
legend names the runs; a sweep's runs sorted by, and shown with, its swept keys."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from typer.testing import CliRunner

from ubfmpc.cli import app
from ubfmpc.compare import metric_rows, resolve, run_labels
from ubfmpc.metrics import display_unit
from ubfmpc.plots import plot_overlay
from ubfmpc.plots.compare import OVERLAY_MIN_WIDTH

DI = Path("configs/double-integrator.yaml")
EXP2 = Path("configs/exp2.yaml")
SHORT = ["--set", "reference.hold=0.3", "--set", "reference.segment_time=1.0"]


def _run(out: Path, config: Path, *sets: str) -> Path:
    out.mkdir()
    res = CliRunner().invoke(app, ["run", str(config), "--no-plot", "--out", str(out), *sets])
    assert res.exit_code == 0, res.output
    (archive,) = out.glob("*.h5")
    return archive


@pytest.fixture(scope="module")
def di_pair(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("di")
    return tuple(  # type: ignore[return-value]
        _run(base / name, DI, "--set", f"controller.horizon={h}")
        for name, h in (("a", 3), ("b", 5))
    )


@pytest.fixture(scope="module")
def robot_pair(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("robot")
    return tuple(  # type: ignore[return-value]
        _run(base / name, EXP2, *SHORT, "--set", f"controller.cost={cost}")
        for name, cost in (("a", "incf"), ("b", "stcf"))
    )


def _compare(*args: str) -> str:
    res = CliRunner().invoke(app, ["compare", *args])
    assert res.exit_code == 0, res.output
    return res.stdout


def _row(text: str, name: str) -> list[str]:
    (line,) = [ln for ln in text.splitlines() if ln.split()[:1] == [name]]
    return line.split()


def test_compare_names_vector_components_as_metric_brackets_name(di_pair) -> None:
    text = _compare(*map(str, di_pair))
    for name in ("enclosure_rate[p]", "enclosure_rate[v]", "rmse_x_hat[p]", "rmse_x_hat[v]",
                 "rmse_y[p]", "du_rms[a]"):  # fmt: skip
        assert _row(text, name)
    assert not [ln for ln in text.splitlines() if ln.split()[:1] == ["enclosure_rate"]]


def test_compare_prints_values_in_the_units_run_prints(di_pair) -> None:
    text = _compare(*map(str, di_pair))
    sides = [resolve(str(p)) for p in di_pair]
    for metric, unit in (("rmse_y", "10⁻³ m"), ("enclosure_rate", "%"), ("step_median", "ms")):
        scale = display_unit(metric)[0]
        row = _row(text, metric + ("[p]" if metric != "step_median" else ""))
        assert " ".join(row[1 : 1 + len(unit.split())]) == unit
        values = row[1 + len(unit.split()) :]
        for cell, side in zip(values[:2], sides, strict=True):
            raw = np.ravel(side.runs[0].metrics[metric])[0]
            assert float(cell) == pytest.approx(raw * scale, rel=1e-3)
    # run's own summary line uses the same scales: step_median in ms, timings in µs
    assert display_unit("step_median")[:2] == (1e3, "ms")
    assert display_unit("timing_model_median")[:2] == (1e6, "µs")


def test_compare_drops_rows_that_apply_to_no_side_and_single_runs_show_no_nan(
    robot_pair,
) -> None:
    text = _compare(*map(str, robot_pair))
    assert "hold_p2p" not in text and "hold_std" not in text  # reference.hold=0.3: no hold
    assert "nan" not in text
    sides = [resolve(str(p)) for p in robot_pair]
    assert not any(r["metric"].startswith("hold_") for r in metric_rows(sides))
    names = sides[0].runs[0].plant.output_names
    for name in names:
        row = _row(text, f"rmse_y[{name}]")
        assert row[-1] == "(1)" and "±" not in row  # one pair (seed 0): no interval
    assert _row(text, "enclosure_rate[" + sides[0].runs[0].plant.state_names[0] + "]")


def test_compare_single_pair_has_no_ci(di_pair) -> None:
    text = _compare(*map(str, di_pair))
    row = _row(text, "rmse_y[p]")
    assert row[-1] == "(1)" and "±" not in row


def _inside(fig, artist) -> bool:
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    box = artist.get_window_extent(canvas.get_renderer())
    page = fig.bbox
    return box.x0 >= page.x0 - 1 and box.x1 <= page.x1 + 1 and box.y0 >= page.y0 - 1


def test_compare_plot_of_a_one_input_one_output_plant_fits_title_and_legend(di_pair) -> None:
    sides = [resolve(str(p)) for p in di_pair]
    labelled = run_labels(sides, per_side=3)
    fig = plot_overlay({label: r.result for label, r in labelled})
    width, _ = fig.get_size_inches()
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 3 and width >= OVERLAY_MIN_WIDTH  # not one 3.6-inch column
    assert _inside(fig, fig._suptitle)
    (legend,) = fig.legends
    assert _inside(fig, legend)


def test_compare_legend_names_each_run_by_file_and_differing_key(di_pair, tmp_path) -> None:
    sides = [resolve(str(p)) for p in di_pair]
    labels = [label for label, _ in run_labels(sides, per_side=3)]
    assert labels == [
        f"A: {di_pair[0].name}, controller.horizon=3",
        f"B: {di_pair[1].name}, controller.horizon=5",
    ]
    fig = plot_overlay({label: r.result for label, r in run_labels(sides, per_side=3)})
    (legend,) = fig.legends
    shown = [t.get_text() for t in legend.get_texts()]
    assert set(labels) <= set(shown) and not any(re.fullmatch(r"[AB] seed \d+", s) for s in shown)


def test_compare_legend_of_robot_runs_names_the_differing_cost(robot_pair) -> None:
    sides = [resolve(str(p)) for p in robot_pair]
    labels = [label for label, _ in run_labels(sides, per_side=3)]
    assert labels == [
        f"A: {robot_pair[0].name}, controller.cost=incf",
        f"B: {robot_pair[1].name}, controller.cost=stcf",
    ]


@pytest.fixture(scope="module")
def horizon_sweep(tmp_path_factory) -> Path:
    archive = tmp_path_factory.mktemp("sweep") / "s.h5"
    res = CliRunner().invoke(app, ["sweep", str(DI), "--grid", "controller.horizon=3,5",
                                   "--seeds", "0:2", "--out", str(archive)])  # fmt: skip
    assert res.exit_code == 0, res.output
    return archive


def test_show_of_a_sweep_sorts_runs_by_the_swept_keys_and_shows_them(horizon_sweep) -> None:
    from ubfmpc.archive import list_runs

    res = CliRunner().invoke(app, ["show", str(horizon_sweep)])
    assert res.exit_code == 0, res.output
    lines = res.stdout.splitlines()
    (head,) = [ln for ln in lines if ln.split()[:1] == ["run_id"]]
    assert "controller.horizon" in head.split()
    col = head.split().index("controller.horizon")
    by_id = {r.run_id: r for r in list_runs(horizon_sweep)}
    rows = [ln.split() for ln in lines if ln.split()[:1] and ln.split()[0] in by_id]
    assert len(rows) == len(by_id) == 16
    shown = [int(row[col]) for row in rows]
    runs = [by_id[row[0]] for row in rows]
    assert shown == [r.config["controller"]["horizon"] for r in runs]  # the column is right
    order = [(r.config["controller"]["horizon"], r.estimator, r.cost) for r in runs]
    for combo in {o[1:] for o in order}:  # sorted by the swept key within the other axes
        horizons = [o[0] for o in order if o[1:] == combo]
        assert horizons == sorted(horizons) == [3, 3, 5, 5]
    for i in range(0, 16, 2):  # replicates adjacent, by seed
        assert order[i] == order[i + 1] and (runs[i].seed, runs[i + 1].seed) == (0, 1)
