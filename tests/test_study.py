"""Parameter studies: --zip axes, the study's axes and groups, the tidy table against means
computed directly from the archived metrics, ci95 against scipy's t quantile, /tables/study."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.stats
from typer.testing import CliRunner

import ubfmpc
from ubfmpc.cli import app
from ubfmpc.report import ci95, make_report
from ubfmpc.sweep import SweepError, SweepSpec, expand

DI = Path("configs/double-integrator.yaml")
NOISE = "sensor.noise_bound=[1e-3],[4e-3]"
R = "estimator.r=[1e-3],[4e-3]"


@pytest.fixture(scope="module")
def study(tmp_path_factory) -> tuple[Path, Path]:
    base = tmp_path_factory.mktemp("study")
    archive = base / "s.h5"
    res = CliRunner().invoke(app, [
        "sweep", str(DI), "--estimators", "ubf", "--costs", "incf", "--seeds", "0:3",
        "--zip", NOISE, "--zip", R, "--grid", "controller.horizon=5,10", "--out", str(archive),
    ])  # fmt: skip
    assert res.exit_code == 0, res.output
    out = base / "rep"
    res = CliRunner().invoke(app, ["report", str(archive), "--out", str(out)])
    assert res.exit_code == 0, res.output
    return archive, out


def test_zipped_axes_advance_together_and_multiply_with_the_grid() -> None:
    together = {"sensor.noise_bound": [[1e-3], [4e-3]], "estimator.r": [[1e-3], [4e-3]]}
    spec = SweepSpec(configs=[DI], estimators=["ubf"], costs=["incf"], seeds=[0],
                     grid={"controller.horizon": [5, 10]}, zip=together)  # fmt: skip
    tasks = expand(spec)
    pairs = {(t.config["controller"]["horizon"], t.config["sensor"]["noise_bound"][0],
              t.config["estimator"]["r"][0]) for t in tasks}  # fmt: skip
    assert pairs == {(n, b, b) for n in (5, 10) for b in (1e-3, 4e-3)}  # never 1e-3 with 4e-3
    spec.zip["estimator.r"] = [[1e-3]]
    with pytest.raises(SweepError, match=r"sensor\.noise_bound has 2, estimator\.r has 1"):
        expand(spec)


def test_a_zip_length_mismatch_is_one_line_and_exit_2(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["sweep", str(DI), "--zip", NOISE, "--zip", "estimator.r=[1]",
                                   "--out", str(tmp_path / "x.h5")])  # fmt: skip
    assert res.exit_code == 2 and res.stderr.count("error:") == 1
    assert "the same number of values" in res.stderr and not (tmp_path / "x.h5").exists()


def test_the_axes_are_the_keys_that_vary_and_groups_are_not_pooled(study) -> None:
    archive, out = study
    report = make_report(archive, out, formats=(), table_in_archive=False)
    assert list(report.study.axes) == ["sensor.noise_bound", "estimator.r", "controller.horizon"]
    assert len(report.study.groups) == 4 and all(len(g) == 3 for g in report.study.groups.values())
    for key, runs in report.study.groups.items():
        point = report.study.point(key)
        for r in runs:
            assert r.config["controller"]["horizon"] == point["controller.horizon"]
            assert r.config["sensor"]["noise_bound"] == point["sensor.noise_bound"]


def test_the_tidy_table_is_the_mean_of_the_archived_metrics(study) -> None:
    archive, out = study
    runs = ubfmpc.load(archive)
    lines = (out / "study.csv").read_text().splitlines()
    header = lines[0].split(",")
    assert header == ["sensor.noise_bound", "estimator.r", "controller.horizon", "metric",
                      "component", "mean", "std", "ci95", "n"]  # fmt: skip
    import csv

    rows = list(csv.DictReader(lines))
    for horizon in (5, 10):
        for bound in (1e-3, 4e-3):
            values = [r.metrics["rmse_y"][0] for r in runs
                      if r.config["controller"]["horizon"] == horizon
                      and r.config["sensor"]["noise_bound"] == [bound]]  # fmt: skip
            (row,) = [
                x for x in rows
                if x["metric"] == "rmse_y" and x["controller.horizon"] == str(horizon)
                and json.loads(x["sensor.noise_bound"]) == [bound]
            ]  # fmt: skip
            assert float(row["mean"]) == pytest.approx(np.mean(values), rel=1e-12)
            assert float(row["std"]) == pytest.approx(np.std(values, ddof=1), rel=1e-12)
            t = scipy.stats.t.ppf(0.975, len(values) - 1)
            assert float(row["ci95"]) == pytest.approx(
                t * np.std(values, ddof=1) / math.sqrt(len(values)), rel=1e-12
            )
            assert int(row["n"]) == 3 and row["component"] == "p"
    with h5py.File(archive) as f:
        table = f["tables/study"][()]
        assert json.loads(f["tables/study"].attrs["axes"])[2] == "controller.horizon"
        assert table["controller.horizon"].dtype.kind in "if"  # numbers stay numbers
        assert table["sensor.noise_bound"].dtype.kind == "S"  # lists as JSON text
        assert len(table) == len(rows)


def test_ci95_uses_students_t() -> None:
    x = [1.0, 2.0, 4.0, 7.0]
    expected = scipy.stats.t.ppf(0.975, 3) * np.std(x, ddof=1) / 2.0
    assert ci95(x) == pytest.approx(expected, rel=1e-14)
    assert math.isnan(ci95([1.0]))


def test_numeric_axes_get_a_figure_and_two_a_heatmap(study) -> None:
    _, out = study
    for name in ("study-sensor.noise_bound.png", "study-controller.horizon.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert not (out / "study-estimator.r.png").exists()  # zipped with the noise: one figure
    assert (out / "study-heatmap-sensor.noise_bound-controller.horizon.png").is_file()
    text = (out / "report.md").read_text()
    assert text.index("## What was swept") < text.index("## The study")
    assert "## Table I" not in text and "## Claims" not in text  # no run of the paper's robot
    assert "`controller.horizon` | 5, 10" in text


def test_compare_pairs_runs_by_seed(tmp_path: Path) -> None:
    runner = CliRunner()
    for name, r in (("a", "[1e-3]"), ("b", "[3e-3]")):
        res = runner.invoke(app, ["sweep", str(DI), "--estimators", "ubf", "--costs", "incf",
                                  "--seeds", "0:3", "--set", f"estimator.r={r}",
                                  "--out", str(tmp_path / f"{name}.h5")])  # fmt: skip
        assert res.exit_code == 0, res.output
    a, b = tmp_path / "a.h5", tmp_path / "b.h5"
    res = runner.invoke(app, ["compare", str(a), str(b), "--plot", str(tmp_path / "c.png")])
    assert res.exit_code == 0, res.output
    assert "estimator.r" in res.stdout and "[0.001]" in res.stdout and "[0.003]" in res.stdout
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from ubfmpc.compare import metric_rows, resolve

    sides = [resolve(str(a)), resolve(str(b))]
    (row,) = [
        r for r in metric_rows(sides) if r["metric"] == "rmse_x_hat" and r["component"] == "p"
    ]
    by_seed = {r.seed: r.metrics["rmse_x_hat"][0] for r in sides[0].runs}
    diffs = [r.metrics["rmse_x_hat"][0] - by_seed[r.seed] for r in sides[1].runs]
    mean, half, n = row["paired"][0]
    assert n == 3 and mean == pytest.approx(np.mean(diffs), rel=1e-12)
    assert half == pytest.approx(ci95(diffs), rel=1e-12)
    one = f"{a}:{sides[0].runs[0].run_id}"
    assert runner.invoke(app, ["compare", one, str(b)]).exit_code == 0
    bad = runner.invoke(app, ["compare", f"{a}:deadbeef", str(b)])
    assert bad.exit_code == 2 and "no complete run 'deadbeef'" in bad.stderr


def test_zipped_axes_are_one_axis_of_the_study_figure(study) -> None:
    """--zip noise and r with --grid N: the figure against the noise draws one line per N, each
    through both noise values, labelled by both zipped keys (issue 23: ten isolated dots, one
    legend entry each); the heatmap fills every cell of noise × N."""
    from ubfmpc.report.trends import heatmap_figure, trend_figure

    archive, out = study
    found = make_report(archive, out, formats=(), table_in_archive=False).study
    fig = trend_figure(found, "sensor.noise_bound")
    panels = [ax for ax in fig.axes if ax.get_visible() and ax.get_lines()]
    assert panels
    for ax in panels:
        labels = sorted(line.get_label() for line in ax.get_lines())
        assert labels == ["controller.horizon = 10", "controller.horizon = 5"]
        for line in ax.get_lines():
            assert list(line.get_xdata()) == [1e-3, 4e-3]
        assert ax.get_xlabel().startswith("sensor.noise_bound = estimator.r")
    assert "sensor.noise_bound = estimator.r" in fig.get_suptitle()
    heat = heatmap_figure(found, "sensor.noise_bound", "controller.horizon")
    cells = np.asarray(heat.axes[0].images[0].get_array())
    assert cells.shape == (2, 2) and np.all(np.isfinite(cells))
    assert heat.axes[0].get_xlabel() == "sensor.noise_bound = estimator.r"
