"""Reliability, round three (issue 22), the config and report side: replicates are runs that
differ only in their seed (7); a mapping `--set`/`--grid` merges into its section (8); a key set
by two parts of a sweep is refused (13); the caller's `progress` exceptions reach the caller (9);
numpy values in the API (17); a paper config of another plant (19).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import ubfmpc
from ubfmpc.cli import app
from ubfmpc.config import ConfigError, load_config, resolved_dict
from ubfmpc.report import GroupKey, ReportError, make_report, table1_rows
from ubfmpc.sweep import SweepError, SweepSpec, build_spec, expand

runner = CliRunner()
CONFIGS = Path(__file__).resolve().parents[1] / "configs"
DI = CONFIGS / "double-integrator.yaml"
DI_DATA: dict[str, Any] = yaml.safe_load(DI.read_text())
ONE = ["--estimators", "ubf", "--costs", "incf", "--seeds", "0"]


def _sweep(tmp_path: Path, *args: str, name: str = "s.h5") -> Path:
    archive = tmp_path / name
    res = runner.invoke(app, ["sweep", *args, "--out", str(archive)])
    assert res.exit_code == 0, res.output
    return archive


def _rmse_rows(report: Any) -> list[dict[str, Any]]:
    return [r for r in report.study_rows if r["metric"] == "rmse_y"]


# =============================================================================== 7: replicates
def test_runs_alike_but_for_their_name_are_two_groups_of_one_run(tmp_path: Path) -> None:
    """Regression: a grid over `name` with one seed made one group of two "replicates" (the same
    seed-0 run twice: n = 2, ci95 = 0). Only runs that differ in nothing but the seed pool."""
    archive = _sweep(tmp_path, str(DI), *ONE, "--grid", "name=a,b")
    report = make_report(archive, tmp_path / "rep", formats=(), table_in_archive=False)
    assert report.study is not None and list(report.study.axes) == ["name"]
    assert len(report.study.groups) == 2
    assert all(len(runs) == 1 for runs in report.study.groups.values())
    rows = _rmse_rows(report)
    assert {r["name"] for r in rows} == {"a", "b"}
    assert all(r["n"] == 1 and math.isnan(r["ci95"]) for r in rows)


def test_two_config_files_alike_but_for_their_name_are_two_groups(tmp_path: Path) -> None:
    other = tmp_path / "copy.yaml"
    other.write_text(yaml.safe_dump({**DI_DATA, "name": "copy"}))
    archive = _sweep(tmp_path, str(DI), str(other), *ONE)
    report = make_report(archive, tmp_path / "rep", formats=(), table_in_archive=False)
    assert all(r["n"] == 1 for r in _rmse_rows(report))
    assert len(report.study.groups) == 2


def test_seeds_of_one_name_are_still_replicates_and_a_labelling_name_no_axis(
    tmp_path: Path,
) -> None:
    """A name that only labels another axis's values (here zipped with the horizon) repeats
    that axis: it is no axis of its own, and each group holds its seeds."""
    archive = _sweep(tmp_path, str(DI), "--estimators", "ubf", "--costs", "incf", "--seeds",
                     "0:2", "--zip", "name=h5,h10", "--zip", "controller.horizon=5,10")  # fmt: skip
    report = make_report(archive, tmp_path / "rep", formats=(), table_in_archive=False)
    assert list(report.study.axes) == ["controller.horizon"]
    assert [len(runs) for runs in report.study.groups.values()] == [2, 2]
    assert all(r["n"] == 2 for r in _rmse_rows(report))


def test_table1_counts_seeds_not_runs_of_one_seed_under_two_names() -> None:
    """Regression: Table I pooled two runs of one seed at the paper's settings that differ only
    in their name (one group of Table I, as :func:`group_metrics` hands them over) as two
    replicates (n = 2, std = 0)."""
    one, two = {"rmse_y": [1e-3, 2e-3, 3e-3]}, {"rmse_y": [3e-3, 2e-3, 1e-3]}
    groups = {GroupKey("I", "ubf", "incf"): [(0, one), (0, one)],
              GroupKey("I", "win", "incf"): [(0, one), (1, two)]}  # fmt: skip
    rows = {(r["estimator"], r["cost"], r["output"]): r for r in table1_rows(groups)}
    assert [rows[("ubf", "incf", i)]["n"] for i in (1, 2, 3)] == [1, 1, 1]
    assert math.isnan(rows[("ubf", "incf", 1)]["std"])
    assert rows[("ubf", "incf", 1)]["mean"] == 1e-3
    assert [rows[("win", "incf", i)]["n"] for i in (1, 2, 3)] == [2, 2, 2]  # two seeds
    assert rows[("win", "incf", 1)]["mean"] == pytest.approx(2e-3)


# =============================================================================== 8: merging
def test_a_mapping_override_merges_into_the_files_section() -> None:
    """Regression: `--set 'controller={horizon: 6}'` replaced the section, so the file's
    `q_u: 1e-3` silently became the default 1e-2."""
    cfg = load_config(DI, ["controller={horizon: 6}"])
    assert cfg.controller.horizon == 6
    assert cfg.controller.q_u == DI_DATA["controller"]["q_u"] == 1e-3
    nested = load_config(DI, ["estimator={ubf: {update: joint}}"])
    assert nested.estimator.ubf.update == "joint"
    assert nested.estimator.rho == DI_DATA["estimator"]["rho"]
    assert ubfmpc.config_of(DI, set={"controller": {"horizon": 6}}).controller.q_u == 1e-3


def test_a_list_override_replaces_the_list_whole_and_null_clears_a_section() -> None:
    cfg = load_config(DI, ["reference.points=[[0], [0.2]]"])
    assert cfg.reference.points == [[0.0], [0.2]]
    cleared = load_config(DI, ["controller=null", "controller={horizon: 6}"])
    assert cleared.controller.horizon == 6 and cleared.controller.q_u == 1e-2  # the default


def test_a_grid_of_a_section_merges_each_value(tmp_path: Path) -> None:
    spec = SweepSpec(configs=[DI], estimators=["ubf"], costs=["incf"], seeds=[0],
                     grid={"controller": [{"horizon": 5}, {"horizon": 6}]})  # fmt: skip
    tasks = expand(spec)
    assert sorted(t.config["controller"]["horizon"] for t in tasks) == [5, 6]
    assert all(t.config["controller"]["q_u"] == 1e-3 for t in tasks)


# =============================================================================== 13: one source
CONFLICTS = [
    (["controller.horizon=5"], {"controller.horizon": [7, 8]}, {}, "--grid"),
    (["controller.horizon=5"], {}, {"controller.horizon": [7, 8]}, "--zip"),
    (["controller={horizon: 5}"], {"controller.horizon": [7, 8]}, {}, "--grid"),
    (["controller.horizon=5"], {"controller": [{"horizon": 7}, {"horizon": 8}]}, {}, "--grid"),
    (["controller={horizon: 5, q_u: 1.0}"], {}, {"controller.horizon": [7, 8]}, "--zip"),
]


@pytest.mark.parametrize(("overrides", "grid", "zipped", "option"), CONFLICTS)
def test_a_key_both_set_and_swept_is_refused(overrides, grid, zipped, option) -> None:
    """Regression: `--set controller.horizon=5 --grid controller.horizon=7,8` ran 7 and 8 and
    dropped the 5 without a word."""
    spec = SweepSpec(configs=[DI], estimators=["ubf"], costs=["incf"], seeds=[0], grid=grid,
                     zip=zipped, overrides=overrides)  # fmt: skip
    with pytest.raises(SweepError, match=rf"^controller\.horizon: .*{option}.*drop one") as exc:
        expand(spec)
    assert "\n" not in str(exc.value)


def test_set_and_grid_of_one_key_exit_2_in_one_line_and_write_nothing(tmp_path: Path) -> None:
    out = tmp_path / "s.h5"
    res = runner.invoke(app, ["sweep", str(DI), *ONE, "--set", "controller.horizon=5",
                              "--grid", "controller.horizon=7,8", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.output
    assert "controller.horizon" in res.stderr and "drop one" in res.stderr
    assert not out.exists()


@pytest.mark.parametrize(
    ("file_keys", "options"),
    [
        ({"grid": {"controller.horizon": [7, 8]}}, ["--set", "controller.horizon=5"]),
        ({"set": ["controller.horizon=5"]}, ["--grid", "controller.horizon=7,8"]),
        ({"zip": {"controller.horizon": [7, 8]}}, ["--set", "controller={horizon: 5}"]),
    ],
)
def test_a_study_files_axes_and_the_command_lines_set_are_one_source(
    tmp_path: Path, file_keys: dict[str, Any], options: list[str]
) -> None:
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({"configs": [str(DI)], "estimators": ["ubf"],
                                     "costs": ["incf"], "seeds": [0], **file_keys}))  # fmt: skip
    res = runner.invoke(app, ["sweep", str(study), *options, "--out", str(tmp_path / "s.h5")])
    assert res.exit_code == 2 and "controller.horizon" in res.stderr, res.output
    assert not (tmp_path / "s.h5").exists()


def test_a_section_override_beside_an_axis_of_another_key_is_fine() -> None:
    spec = build_spec(
        [DI], estimators=["ubf"], costs=["incf"], seeds="0",
        overrides=["controller={q_dy: 2.0}"], grid=["controller.horizon=7,8"],
    )  # fmt: skip
    tasks = expand(spec)
    assert sorted(t.config["controller"]["horizon"] for t in tasks) == [7, 8]
    assert all(t.config["controller"]["q_dy"] == 2.0 for t in tasks)
    assert all(t.config["controller"]["q_u"] == DI_DATA["controller"]["q_u"] for t in tasks)


@pytest.mark.parametrize("override", ["estimator={kind: win}", "controller={cost: stcf}"])
def test_a_section_override_of_the_sweeps_own_axis_is_refused(override: str) -> None:
    spec = SweepSpec(configs=[DI], estimators=["ubf"], costs=["incf"], seeds=[0],
                     overrides=[override])  # fmt: skip
    with pytest.raises(SweepError, match="is a sweep axis"):
        expand(spec)


# =============================================================================== 9: progress
class CallersError(RuntimeError):
    """An exception of the caller's own."""


@pytest.mark.parametrize("error", [ValueError("stop here"), CallersError("mine"), KeyError("k")])
def test_the_progress_callbacks_exception_reaches_the_caller_unchanged(
    error: Exception, tmp_path: Path
) -> None:
    """Regression: a ValueError raised by `progress` came back as a failed run, "step 100: the
    estimator: ValueError …"."""
    seen: list[int] = []

    def progress(k: int) -> None:
        seen.append(k)
        if k == 3:
            raise error

    with pytest.raises(type(error)) as exc:
        ubfmpc.run(DI, progress=progress)
    assert exc.value is error and seen == [0, 1, 2, 3]
    assert not list(tmp_path.iterdir())


def test_a_progress_that_returns_lets_the_run_complete() -> None:
    steps: list[int] = []
    run = ubfmpc.run(DI, progress=steps.append)
    assert run.status == "complete" and steps == list(range(len(run.t) - 1))


# =============================================================================== 17: numpy
def test_numpy_values_give_the_run_of_plain_values() -> None:
    """Regression: `set={"controller.horizon": np.int64(5)}`, numpy arrays and
    `seed=np.int64(4)` raised "Object of type int64 is not JSON serializable"."""
    with_numpy = ubfmpc.run(DI, seed=np.int64(4), set={
        "controller.horizon": np.int64(5),
        "estimator.rho": np.array([1e-6, 2e-5]),
        "controller.q_u": np.float64(2e-3),
        "plant.integrator.substeps": np.int32(4),
        "reference.points": np.array([[0.0], [0.1], [0.0]]),
    })  # fmt: skip
    plain_run = ubfmpc.run(DI, seed=4, set={
        "controller.horizon": 5,
        "estimator.rho": [1e-6, 2e-5],
        "controller.q_u": 2e-3,
        "plant.integrator.substeps": 4,
        "reference.points": [[0.0], [0.1], [0.0]],
    })  # fmt: skip
    assert with_numpy.run_id == plain_run.run_id and with_numpy.seed == 4
    np.testing.assert_array_equal(with_numpy.x, plain_run.x)


def test_a_mapping_config_with_numpy_values_is_the_plain_config() -> None:
    data = {**DI_DATA, "seed": np.uint8(3),
            "estimator": {**DI_DATA["estimator"], "rho": np.array([1e-6, 1e-5])}}  # fmt: skip
    assert resolved_dict(ubfmpc.config_of(data)) == resolved_dict(
        ubfmpc.config_of({**DI_DATA, "seed": 3})
    )


def test_plain_turns_numpy_into_python() -> None:
    from ubfmpc.api import plain

    value = plain({"a": np.bool_(True), "b": (np.float32(0.5), np.str_("x")),
                   "c": np.arange(2)}, "v")  # fmt: skip
    assert value == {"a": True, "b": [0.5, "x"], "c": [0, 1]}
    assert type(value["a"]) is bool and type(value["b"][0]) is float
    assert type(value["c"][0]) is int


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"set": "a=3"}, r"^set: expected a mapping of dotted config keys"),
        ({"set": ["controller.horizon=5"]}, r"^set: expected a mapping"),
        ({"set": {3: 5}}, r"^set: expected dotted config keys"),
        ({"set": {"controller.horizon": object()}}, r"^set\['controller.horizon'\]: expected"),
        ({"set": {"estimator.rho": [1e-6, {1, 2}]}}, r"^set\['estimator.rho'\]\[1\]: expected"),
        ({"seed": "4"}, r"^seed: expected an integer"),
        ({"seed": 4.0}, r"^seed: expected an integer"),
        ({"seed": True}, r"^seed: expected an integer"),
        ({"progress": 3}, r"^progress: expected a function"),
    ],
)
def test_a_wrong_type_is_a_type_error_naming_the_parameter(
    kwargs: dict[str, Any], message: str
) -> None:
    with pytest.raises(TypeError, match=message):
        ubfmpc.run(DI, **kwargs)


def test_a_config_of_the_wrong_type_is_named() -> None:
    with pytest.raises(TypeError, match=r"^config: expected the path of a YAML config"):
        ubfmpc.config_of(5)  # type: ignore[arg-type]


def test_a_non_finite_numpy_value_is_reported_as_not_finite() -> None:
    with pytest.raises(ConfigError, match=r"controller\.q_u: expected a finite number"):
        ubfmpc.config_of(DI, set={"controller.q_u": np.float64("nan")})


# =============================================================================== 19: paper config
@pytest.fixture(scope="module")
def di_archive(tmp_path_factory) -> Path:
    return _sweep(tmp_path_factory.mktemp("di"), str(DI), *ONE)


def test_a_paper_config_of_another_plant_is_refused_in_one_line(
    di_archive: Path, tmp_path: Path
) -> None:
    """Regression: `report s.h5 --paper-config di.yaml` ended in an IndexError of Table I's
    three outputs."""
    out = tmp_path / "rep"
    res = runner.invoke(app, ["report", str(di_archive), "--paper-config", str(DI),
                              "--out", str(out)])  # fmt: skip
    assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.output
    assert "'lti'" in res.stderr and "robot" in res.stderr and "Traceback" not in res.output
    assert not out.exists()
    with h5py.File(di_archive, "r") as f:
        assert "tables" not in f


def test_make_report_refuses_a_paper_config_of_another_plant(
    di_archive: Path, tmp_path: Path
) -> None:
    paper = [resolved_dict(load_config(DI))]
    with pytest.raises(ReportError, match="pkm4rrr"):
        make_report(di_archive, tmp_path / "rep", paper_configs=paper)
    assert not (tmp_path / "rep").exists()
