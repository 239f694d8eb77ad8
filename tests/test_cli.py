"""The command line: what each command writes and prints, and how it refuses bad input."""

import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest
import yaml
from typer.testing import CliRunner

from helpers import only_archive
from ubfmpc.archive import list_runs, load_run
from ubfmpc.cli import app

SHORT = ["--set", "reference.hold=0.3", "--set", "reference.segment_time=1.0"]
runner = CliRunner()


def test_validate_prints_the_resolved_config() -> None:
    result = runner.invoke(app, ["validate", "configs/exp1.yaml", "--set", "controller.horizon=20"])
    assert result.exit_code == 0, result.output
    assert "horizon: 20" in result.stdout
    printed = yaml.safe_load(result.stdout)
    assert printed["controller"]["horizon"] == 20 and printed["estimator"]["kind"] == "ubf"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "estimator.rho=[1, 1, 1, 1, 1]"], "estimator.rho: expected 6 values, got 5"),
        (["--set", "controller.horizn=3"], "controller.horizn: unknown key"),
        (["--set", "controller.horizon"], "expected key.path=value"),
    ],
)
def test_bad_config_is_one_line_status_two_no_traceback(args: list[str], needle: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "ubfmpc.cli", "validate", "configs/exp1.yaml", *args],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert needle in proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    assert len([line for line in proc.stderr.splitlines() if line.startswith("error:")]) == 1


def test_run_writes_archive_and_figures_and_prints_the_table(tmp_path: Path) -> None:
    result = runner.invoke(
        app, ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--seed", "2", *SHORT]
    )
    assert result.exit_code == 0, result.output
    archive = only_archive(tmp_path)
    assert archive.name.startswith("exp2-ubf-incf-s2-") and len(archive.stem) == 25  # + 8 hex
    (info,) = list_runs(archive)
    assert info.status == "complete" and info.seed == 2
    stored = load_run(archive, info.run_id)
    assert stored.config["reference"]["hold"] == 0.3
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == sorted(
        f"{archive.stem}-{k}.png" for k in ("outputs", "error", "inputs", "estimate", "path")
    )
    assert "rmse_y" in result.stdout and "real-time factor" in result.stdout
    assert not list(tmp_path.glob(".*tmp*"))


def test_run_without_plots_and_table_one_beside_experiment_one(tmp_path: Path) -> None:
    args = ["run", "configs/exp1.yaml", "--out", str(tmp_path), "--no-plot",
            "--set", "reference.points=[[0, 0, 0], [0.02, 0.01, 0.0]]"]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "paper Table I" in result.stdout
    assert not list(tmp_path.glob("*.png"))


def test_failed_run_exits_one_and_is_archived_as_failed(tmp_path: Path) -> None:
    bad = ["--set", "estimator.r=[1e-9, 1e-9, 1e-9]", "--set", "estimator.ubf.on_empty=raise"]
    result = runner.invoke(
        app, ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--no-plot", *SHORT, *bad]
    )
    assert result.exit_code == 1
    assert "failed" in result.output
    (info,) = list_runs(only_archive(tmp_path))
    assert info.failed and info.error.startswith("step ")


def test_show_lists_runs(tmp_path: Path) -> None:
    runner.invoke(app, ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--no-plot", *SHORT])
    result = runner.invoke(app, ["show", str(only_archive(tmp_path))])
    assert result.exit_code == 0, result.output
    assert (
        "1 run(s)" in result.stdout
        and "ubf & incf" in result.stdout
        and "complete" in result.stdout
    )


@pytest.mark.parametrize("kind", ["missing", "text", "foreign"])
def test_show_refuses_bad_files_with_status_two(tmp_path: Path, kind: str) -> None:
    path = tmp_path / "x.h5"
    if kind == "text":
        path.write_text("not hdf5")
    elif kind == "foreign":
        with h5py.File(path, "w") as f:
            f["data"] = [1, 2, 3]
    result = runner.invoke(app, ["show", str(path)])
    assert result.exit_code == 2
    assert str(path) in result.output


def test_help_teaches_every_command() -> None:
    result = runner.invoke(app, ["--help"])
    assert result.exit_code == 0
    listed = {line.split()[1] for line in result.stdout.splitlines() if line.startswith("│ ")}
    registered = {c.name or c.callback.__name__ for c in app.registered_commands}  # type: ignore[union-attr]
    assert registered == {"run", "sweep", "report", "validate", "show", "compare"}
    assert registered <= listed, listed
    run_help = runner.invoke(app, ["run", "--help"]).stdout
    for flag in ("--set", "--seed", "--out", "--plot", "--force"):
        assert flag in run_help, flag


def test_report_renders_table_and_claims_from_a_sweep(tmp_path: Path) -> None:
    """A shortened Exp. II is not at the paper's settings: --paper-config names it as such."""
    archive = tmp_path / "sweep.h5"
    short = tmp_path / "exp2-short.yaml"
    text = Path("configs/exp2.yaml").read_text()
    text = text.replace("hold: 4.0", "hold: 1.3").replace("segment_time: 2.0", "segment_time: 1.0")
    short.write_text(text)
    sweep = ["sweep", str(short), "--seeds", "0", "--out", str(archive)]
    assert runner.invoke(app, sweep).exit_code == 0
    plain = runner.invoke(app, ["report", str(archive), "--out", str(tmp_path / "plain")])
    assert plain.exit_code == 0 and "no run at the paper's settings" in plain.stderr
    assert not (tmp_path / "plain" / "table1.md").exists()
    assert (tmp_path / "plain" / "study.csv").is_file()
    result = runner.invoke(
        app,
        ["report", str(archive), "--out", str(tmp_path / "rep"), "-f", "md",
         "--paper-config", str(short)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert "(d)" in result.stdout and "Table I is left out" in result.stderr  # Exp. II only
    assert (tmp_path / "rep" / "report.md").is_file()
    assert not (tmp_path / "rep" / "table1.md").exists()
    assert not (tmp_path / "rep" / "table1.csv").exists()
    bad = runner.invoke(app, ["report", str(archive), "-f", "docx"])
    assert bad.exit_code == 2 and "docx" in bad.output


def test_run_refuses_to_replace_a_different_run_without_force(tmp_path: Path) -> None:
    """Two config files with one `name` make one archive name: the second run is refused
    unless --force (with --set the names differ by the run id and never collide)."""
    text = Path("configs/exp2.yaml").read_text().replace("hold: 4.0", "hold: 0.3")
    (tmp_path / "a.yaml").write_text(text)
    (tmp_path / "b.yaml").write_text(text.replace("q_dy: 3.0", "q_dy: 7.0"))
    out = tmp_path / "out"
    out.mkdir()
    base = ["run", str(tmp_path / "a.yaml"), "--out", str(out), "--no-plot"]
    assert runner.invoke(app, base).exit_code == 0
    assert runner.invoke(app, base).exit_code == 0  # the same run is recomputed
    (first,) = list_runs(out / "exp2-ubf-incf-s0.h5")
    other = ["run", str(tmp_path / "b.yaml"), "--out", str(out), "--no-plot"]
    refused = runner.invoke(app, other)
    assert refused.exit_code == 2 and "--force" in refused.output
    assert [r.run_id for r in list_runs(out / "exp2-ubf-incf-s0.h5")] == [first.run_id]
    assert runner.invoke(app, [*other, "--force"]).exit_code == 0
    (replaced,) = list_runs(out / "exp2-ubf-incf-s0.h5")
    assert replaced.run_id != first.run_id
    with_set = runner.invoke(app, [*base, "--set", "controller.q_dy=5"])
    assert with_set.exit_code == 0 and len(list(out.glob("*.h5"))) == 2  # no collision


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("sampling_period=1e-9", "reference: 1.2e+10 samples at sampling_period = 1e-09 s"),
        ("plant.integrator.substeps=1000000000", "plant.integrator.substeps: 1.2e+12 RK4"),
        ("controller.horizon=3000", "controller.horizon: N = 3000 with the condensed QR"),
    ],
)
def test_a_run_beyond_the_budget_is_refused_before_it_starts(
    tmp_path: Path, override: str, expected: str
) -> None:
    args = ["run", "configs/exp1.yaml", "--out", str(tmp_path), "--set", override]
    if "horizon" in override:
        args += ["--set", "controller.solver=qr"]
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and expected in res.stderr, res.output
    assert list(tmp_path.iterdir()) == []


def test_a_sweep_checks_its_grid_and_every_run_before_it_expands(tmp_path: Path) -> None:
    out = tmp_path / "s.h5"
    res = runner.invoke(app, ["sweep", "configs/exp2.yaml", "--seeds", "0:1000000000",
                              "--out", str(out)])  # fmt: skip
    assert res.exit_code == 2 and "1000000000 seeds, more than a sweep may run" in res.stderr
    res = runner.invoke(app, ["sweep", "configs/exp2.yaml", "--seeds", "0", "--out", str(out),
                              "--set", "sampling_period=1e-9"])  # fmt: skip
    assert res.exit_code == 2 and "over the limit" in res.stderr and not out.exists()
    ok = runner.invoke(app, ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--no-plot",
                             *SHORT, "--max-samples", "10"])  # fmt: skip
    assert ok.exit_code == 2 and "raise --max-samples" in ok.stderr


def test_a_damaged_superblock_is_not_called_a_lock(tmp_path: Path) -> None:
    """Regression: any libhdf5 error mentioning "superblock" was reported as "locked by another
    process" (the check matched "lock" inside "superblock")."""
    path = tmp_path / "sb.h5"
    path.write_bytes(b"\x89HDF\r\n\x1a\n" + bytes([9]) + b"\x00" * 600)  # superblock version 9
    res = runner.invoke(app, ["show", str(path)])
    assert res.exit_code == 2 and "superblock" in res.stderr and "locked" not in res.stderr


def test_report_can_leave_a_read_only_archive_untouched(tmp_path: Path) -> None:
    archive = tmp_path / "a.h5"
    sweep = ["sweep", "configs/double-integrator.yaml", "--estimators", "ubf", "--costs", "incf"]
    res = runner.invoke(app, [*sweep, "--seeds", "0", "--out", str(archive)])
    assert res.exit_code == 0, res.output
    archive.chmod(0o444)
    if os.access(archive, os.W_OK):  # root writes anyway: nothing to test
        pytest.skip("root can write a read-only file")
    refused = runner.invoke(app, ["report", str(archive), "--out", str(tmp_path / "r")])
    assert refused.exit_code == 2 and "--no-archive-tables" in refused.stderr
    done = runner.invoke(app, ["report", str(archive), "--out", str(tmp_path / "r"),
                               "--no-archive-tables"])  # fmt: skip
    assert done.exit_code == 0, done.output
