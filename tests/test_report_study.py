"""The report of a study that is not the paper's (issues 20 and 23): the constraint table per group
against the stored metrics read with plain h5py, the price figure's points and error bars read
from its matplotlib objects, what report.md opens with, and no row or column for a figure of
merit that does not apply. Two small sweeps of the double integrator (one with a hard output
limit on its discrete plant, estimator × robust mode; one without constraints, stopping and
holding or not), made in-process."""

from __future__ import annotations

import json
import math
from pathlib import Path

import h5py
import numpy as np
import pytest
import scipy.stats
from matplotlib.container import ErrorbarContainer
from typer.testing import CliRunner

from ubfmpc.cli import app
from ubfmpc.report import make_report
from ubfmpc.report.constraints import constraint_tables, price_figure

DI = "configs/double-integrator.yaml"
LIMIT = 0.1  # [m]: the reference's first turning point, where the true plant crosses
LIMITED = [
    f"controller.constraints=[{{kind: output, upper: [{LIMIT}]}}]",
    "plant.integrator.method=discrete",
    "plant.process_noise=[1e-6, 1e-5]",
    "estimator.rho=[1e-6, 1e-5]",
]
ESTIMATORS, ROBUST, SEEDS = ("ubf", "kf"), ("none", "estimate", "tube"), 3


def _sweep(out: Path, *args: str) -> None:
    res = CliRunner().invoke(app, ["sweep", DI, "--costs", "incf", "--out", str(out), *args])
    assert res.exit_code == 0, res.output


@pytest.fixture(scope="module")
def limited(tmp_path_factory) -> tuple[Path, Path]:
    """estimator {ubf, kf} × robust {none, estimate, tube} × 3 seeds, a hard limit p ≤ 0.1 m."""
    base = tmp_path_factory.mktemp("limited")
    archive = base / "limited.h5"
    sets = [a for s in LIMITED for a in ("--set", s)]
    _sweep(archive, "--estimators", ",".join(ESTIMATORS), "--seeds", f"0:{SEEDS}",
           "--grid", f"controller.robust={','.join(ROBUST)}", *sets)  # fmt: skip
    make_report(archive, base / "rep", formats=(), table_in_archive=False)
    return archive, base / "rep"


def _stored(archive: Path) -> dict[tuple[str, str], list[dict]]:
    """(estimator, robust) → each run's stored figures, read with plain h5py (robust mode
    ``none`` is left out of the resolved config: its neutral default)."""
    out: dict[tuple[str, str], list[dict]] = {}
    with h5py.File(archive, "r") as f:
        for g in f["runs"].values():
            config = json.loads(g.attrs["config_json"])
            key = (config["estimator"]["kind"], config["controller"].get("robust", "none"))
            m = {name: np.asarray(g["metrics"][name][()]) for name in g["metrics"]}
            out.setdefault(key, []).append({**m, "steps": int(g.attrs["steps"])})
    return out


def _mean_ci(values: list[float]) -> tuple[float, float]:
    x = np.asarray(values, dtype=float)
    half = scipy.stats.t.ppf(0.975, x.size - 1) * np.std(x, ddof=1) / math.sqrt(x.size)
    return float(np.mean(x)), float(half)


def _expected(runs: list[dict]) -> dict[str, tuple[float, float]]:
    """The table's figures computed directly, in its units (%, mm, steps)."""
    return {
        "violated steps [%]": _mean_ci(
            [100 * float(r["constraint_violated_steps"][0]) / (r["steps"] - 1) for r in runs]
        ),
        "largest violation [mm]": _mean_ci([1e3 * r["constraint_max_violation"][0] for r in runs]),
        "RMSE of p (true, eq. 31) [mm]": _mean_ci([1e3 * r["rmse_y_true"][0] for r in runs]),
        "fallback steps": _mean_ci([float(r["infeasible_steps"]) for r in runs]),
    }


def _study(archive: Path, out: Path):
    return make_report(archive, out, formats=(), table_in_archive=False).study


def test_the_constraint_table_is_the_mean_and_ci95_of_the_stored_metrics(limited, tmp_path):
    archive, _ = limited
    study = _study(archive, tmp_path / "rep")
    (table,) = constraint_tables(study)
    assert table.title == f"0: output (hard): p ≤ {1e3 * LIMIT:g} mm"
    assert [c.heading for c in table.columns] == [
        "violated steps [%]", "largest violation [mm]", "RMSE of p (true, eq. 31) [mm]",
        "fallback steps",
    ]  # fmt: skip
    assert table.price is table.columns[2]  # the bounded output's RMSE, p
    stored = _stored(archive)
    cells = table.cells(study)
    assert len(cells) == len(ESTIMATORS) * len(ROBUST)
    for key, row in cells.items():
        point = study.point(key)
        runs = stored[(point["estimator.kind"], point["controller.robust"])]
        assert len(runs) == SEEDS
        expected = _expected(runs)
        for column, cell in zip(table.columns, row, strict=True):
            mean, half = expected[column.heading]
            assert cell.n == SEEDS
            assert cell.mean == pytest.approx(mean, rel=1e-12, abs=1e-15)
            assert cell.ci95 == pytest.approx(half, rel=1e-9, abs=1e-15)
    # not vacuous: the nominal controller crosses the limit, tube never does (discrete plant)
    by_robust = {study.point(k)["controller.robust"]: r[0].mean for k, r in cells.items()}
    assert by_robust["tube"] == 0.0
    assert max(r[0].mean for k, r in cells.items()
               if study.point(k)["controller.robust"] == "none") > 0.0  # fmt: skip


def test_report_md_shows_the_constraint_table_and_the_figure(limited):
    _, out = limited
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "## Constraints on the true plant" in text
    assert f"### Constraint 0: output (hard): p ≤ {1e3 * LIMIT:g} mm" in text
    head = ("| `estimator.kind` | `controller.robust` | violated steps [%] | largest violation "
            "[mm] | RMSE of p (true, eq. 31) [mm] | fallback steps | n |")  # fmt: skip
    assert head in text
    assert "| ubf | none |" in text and "| kf | tube |" in text  # none, not null
    assert "](constraints-price.png)" in text and "(constraints-price.pdf)" in text
    assert (out / "constraints-price.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_price_figure_has_one_point_per_group_with_its_ci95(limited, tmp_path):
    """Each point: x the mean violation rate, y the mean RMSE of the bounded output, the bars
    their ci95 (the x bar clipped at 0 %); colour the estimator, marker the robust mode."""
    archive, _ = limited
    study = _study(archive, tmp_path / "rep")
    tables = constraint_tables(study)
    fig = price_figure(study, tables)
    (ax,) = [a for a in fig.axes if a.get_visible()]
    containers = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    assert len(containers) == len(ESTIMATORS) * len(ROBUST)
    stored = _stored(archive)
    colours: dict[str, set] = {}
    markers: dict[str, set] = {}
    for c in containers:
        label = dict(part.split(" = ") for part in c.get_label().split(", "))
        est, robust = label["estimator.kind"], label["controller.robust"]
        expected = _expected(stored[(est, robust)])
        (rate, rate_ci), (rmse, rmse_ci) = (expected["violated steps [%]"],
                                            expected["RMSE of p (true, eq. 31) [mm]"])  # fmt: skip
        line, _, (xbars, ybars) = c.lines[0], c.lines[1], c.lines[2]
        assert line.get_xdata()[0] == pytest.approx(rate, abs=1e-12)
        assert line.get_ydata()[0] == pytest.approx(rmse, rel=1e-12)
        (xseg,) = xbars.get_segments()
        (yseg,) = ybars.get_segments()
        lo = max(rate - np.nan_to_num(rate_ci), 0.0)
        assert [p[0] for p in xseg] == pytest.approx([lo, rate + np.nan_to_num(rate_ci)])
        assert [p[1] for p in yseg] == pytest.approx([rmse - rmse_ci, rmse + rmse_ci])
        colours.setdefault(est, set()).add(line.get_color())
        markers.setdefault(robust, set()).add(line.get_marker())
    assert all(len(v) == 1 for v in colours.values()) and len(set.union(*colours.values())) == 2
    assert all(len(v) == 1 for v in markers.values()) and len(set.union(*markers.values())) == 3
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert {f"estimator.kind = {e}" for e in ESTIMATORS} <= set(legend)
    assert {f"controller.robust = {r}" for r in ROBUST} <= set(legend)
    assert ax.get_ylabel() == "RMSE of p (true, eq. 31) [mm]"
    # the tube and estimate points sit on one another at 0 %: a note names them
    notes = [t.get_text() for t in ax.texts]
    assert any("ubf tube" in n and "ubf estimate" in n for n in notes)


@pytest.fixture(scope="module")
def holding(tmp_path_factory) -> tuple[Path, Path]:
    """No constraints; the reference runs its path (horizon 5, 10) or stops at turning point 1
    and holds (horizon 10); UBF, 2 seeds."""
    base = tmp_path_factory.mktemp("holding")
    archive = base / "di.h5"
    _sweep(archive, "--estimators", "ubf", "--seeds", "0:2", "--grid", "controller.horizon=5,10")
    _sweep(archive, "--estimators", "ubf", "--seeds", "0:2",
           "--set", "reference.stop_at=1")  # fmt: skip
    make_report(archive, base / "rep", table_in_archive=False)
    return archive, base / "rep"


def test_no_nan_rows_and_hold_figures_only_for_runs_that_hold(holding):
    _, out = holding
    study_md = (out / "study.md").read_text(encoding="utf-8")
    assert "nan" not in study_md.lower()
    holds = [line for line in study_md.splitlines() if "| hold_" in line]
    assert holds and all(line.startswith("| 1 | 10 |") for line in holds)  # stop_at 1, N = 10
    report = (out / "report.md").read_text(encoding="utf-8")
    (head,) = [line for line in report.splitlines()
               if line.startswith("| `reference.stop_at`") and "RMSE" in line]  # fmt: skip
    assert "hold std of p [mm]" in head
    rows = [line for line in report.splitlines() if line.startswith(("| null |", "| 1 |"))]
    assert rows and all(("| — |" in r) == r.startswith("| null |") for r in rows)
    assert "nan" not in report.lower()


def test_no_hold_column_or_row_when_no_run_holds(limited):
    _, out = limited
    assert "hold" not in (out / "study.md").read_text(encoding="utf-8")
    assert "hold std" not in (out / "report.md").read_text(encoding="utf-8")


def test_the_report_opens_with_the_plant_and_the_axes_and_no_paper_parts(holding):
    _, out = holding
    text = (out / "report.md").read_text(encoding="utf-8")
    opening = text.split("\n\n")[1]
    assert opening.startswith("**What this archive is:** 6 complete run(s) of the plant `lti`")
    assert "1 output p" in opening and "`reference.stop_at`, `controller.horizon`" in opening
    assert "3 group(s)" in opening
    for paper in ("## Table I", "## Claims", "## Figures", "Kuklišová", "combination"):
        assert paper not in text, paper
    assert text.index("## What was swept") < text.index("## The study: figures of merit")
    assert "| run_id | config | `reference.stop_at` | `controller.horizon` | seed |" in text
    assert not (out / "table1.md").exists()


def test_a_repeated_vector_value_reads_short_in_legends_and_tables():
    from ubfmpc.report.study import axis_text, value_label

    assert value_label([1e-7] * 6) == "all 1e-07"
    assert value_label([1e-3, 2e-3]) == axis_text([1e-3, 2e-3]) == "[0.001, 0.002]"
    assert value_label([0.5]) == "[0.5]" and value_label("ubf") == "ubf"
