"""A new user's first steps from a fresh clone (issue 23): the README's commands work as
written, `--help` reads at 80 columns, the API lists its names, figures are named like the CLI's."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from helpers import EXP2, SHORT, sets
from ubfmpc.cli import app

runner = CliRunner()


# ============================================================ 6: one output-directory rule
def test_run_creates_its_missing_output_directory_as_the_readme_says(tmp_path: Path) -> None:
    out = tmp_path / "results" / "exp2"  # `ubfmpc run configs/exp2.yaml --out results/exp2`
    result = runner.invoke(app, ["run", str(EXP2), "--out", str(out), "--no-plot", *sets(SHORT)])
    assert result.exit_code == 0, result.output
    assert [p.suffix for p in out.iterdir()] == [".h5"]


def test_sweep_creates_the_directory_of_its_archive(tmp_path: Path) -> None:
    archive = tmp_path / "results" / "study" / "s.h5"
    args = ["sweep", str(EXP2), "--estimators", "ubf", "--costs", "incf", "--seeds", "0",
            "--out", str(archive), *sets(SHORT)]  # fmt: skip
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert archive.is_file()


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize("where", ["blocker", "blocker/sub"])
def test_a_file_where_the_output_directory_goes_is_one_line_exit_2(
    tmp_path: Path, command: str, where: str
) -> None:
    (tmp_path / "blocker").write_text("a user's file")
    target = tmp_path / where
    out = target if command == "run" else target / "s.h5"
    extra = ["--estimators", "ubf", "--costs", "incf", "--seeds", "0"] if command == "sweep" else []
    result = runner.invoke(app, [command, str(EXP2), "--out", str(out), *extra, *sets(SHORT)])
    assert result.exit_code == 2, result.output
    lines = [line for line in result.stderr.splitlines() if line and not line.startswith("note:")]
    assert len(lines) == 1 and lines[0].startswith("error: output directory"), result.stderr
    assert str(target) in lines[0] and "--out" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["blocker"]
    assert (tmp_path / "blocker").read_text() == "a user's file"
