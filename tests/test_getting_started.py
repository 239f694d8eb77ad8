"""A new user's first steps from a fresh clone (issue 23): the README's commands work as
written, `--help` reads at 80 columns, the API lists its names, figures are named like the CLI's."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from helpers import EXP2, SHORT, sets
from ubfmpc.api import Run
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


# ============================================================ 10: the lazy API names
def test_dir_of_the_package_lists_the_lazy_api_names() -> None:
    import ubfmpc

    names = dir(ubfmpc)
    for name in ("Run", "config_of", "load", "metrics_table", "run", "__version__"):
        assert name in names
        assert getattr(ubfmpc, name) is not None


# ============================================================ 11: Run.figures names
@pytest.fixture(scope="module")
def short_run() -> Run:
    import ubfmpc

    return ubfmpc.run(EXP2, set={"reference.hold": 0.3, "reference.segment_time": 1.0}, seed=3)


def test_run_figures_are_named_as_the_cli_names_them(short_run: Run, tmp_path: Path) -> None:
    cli = tmp_path / "cli"
    args = ["run", str(EXP2), "--out", str(cli), "--seed", "3", *sets(SHORT)]
    assert runner.invoke(app, args).exit_code == 0
    cli_pngs = sorted(p.name for p in cli.glob("*.png"))
    paths = short_run.figures(tmp_path / "api")
    assert [p.parent for p in paths] == [tmp_path / "api"] * len(paths)
    names = sorted(p.name for p in paths)
    stem = "exp2-ubf-incf-s3"
    assert names and all(n.startswith(f"{stem}-") and n.endswith(".png") for n in names)
    assert {n.removeprefix(f"{stem}-") for n in names} == {
        n.split("-")[-1] for n in cli_pngs
    }  # the same kinds as `ubfmpc run` writes
    assert {n.removeprefix(f"{stem}-") for n in names} >= {"outputs.png", "estimate.png"}


def test_run_figures_take_the_stem_given(short_run: Run, tmp_path: Path) -> None:
    names = sorted(p.name for p in short_run.figures(tmp_path, stem="mine"))
    assert names and all(n.startswith("mine-") for n in names)
    assert sorted(p.name for p in tmp_path.iterdir()) == names


# ============================================================ 7: --help at 80 columns
def _commands() -> dict[str, Any]:
    import typer.main

    return dict(typer.main.get_command(app).commands)  # type: ignore[attr-defined]


def _examples(text: str) -> list[str]:
    """The commands and `key=value` examples a help text shows: its inline code and the lines
    of its code blocks."""
    blocks = re.findall(r"```\n(.*?)```", text, flags=re.S)
    inline = re.findall(r"`([^`\n]+)`", re.sub(r"```\n.*?```", "", text, flags=re.S))
    lines = [line.strip() for block in blocks for line in block.splitlines() if line.strip()]
    return [e for e in [*inline, *lines] if e.startswith("ubfmpc ") or "=" in e or " --" in e]


@pytest.mark.parametrize("command", sorted(_commands()))
def test_help_reads_at_80_columns(command: str) -> None:
    cmd = _commands()[command]
    result = runner.invoke(app, [command, "--help"], env={"COLUMNS": "80"}, terminal_width=80)
    assert result.exit_code == 0, result.output
    shown = result.stdout.splitlines()
    assert max(len(line) for line in shown) <= 80
    texts = [cmd.help or "", cmd.epilog or "", *(p.help or "" for p in cmd.params)]
    examples = [e for text in texts for e in _examples(text)]
    if command in ("run", "sweep", "report"):
        assert sum(e.startswith("ubfmpc ") for e in examples) >= 3  # its examples, in the help
    for example in examples:
        assert any(example in line for line in shown), f"{example!r} cut in {command} --help"
    for param in cmd.params:
        for name in (*param.opts, *param.secondary_opts):
            if name.startswith("-"):
                pattern = rf"(?<![\w-]){re.escape(name)}(?![\w…-])"
                assert re.search(pattern, result.stdout), f"{name} cut in {command} --help"
    assert not re.search(r"--[\w-]*…", result.stdout)  # no option name cut
    assert "<bool>" not in result.stdout


def test_run_help_says_figures_are_the_default() -> None:
    result = runner.invoke(app, ["run", "--help"], env={"COLUMNS": "80"}, terminal_width=80)
    assert "with --plot" not in result.stdout and "--no-plot" in result.stdout


def test_a_set_that_restates_a_default_keeps_the_files_name(tmp_path: Path) -> None:
    """Issue 23 item 5: `--set controller.cost=incf` (the file's own value) is the same run, so it
    is written under the plain name, not a second file with the run id; a real change is not."""
    base = ["run", "configs/double-integrator.yaml", "--out", str(tmp_path), "--no-plot"]
    first = CliRunner().invoke(app, base)
    assert first.exit_code == 0, first.output
    again = CliRunner().invoke(app, [*base, "--set", "controller.cost=incf"])
    assert again.exit_code == 0, again.output
    other = CliRunner().invoke(app, [*base, "--set", "controller.cost=stcf"])
    assert other.exit_code == 0, other.output
    names = sorted(p.name for p in tmp_path.glob("*.h5"))
    plain = "double-integrator-ubf-incf-s0.h5"
    assert len(names) == 2 and plain in names, names
    assert any(n.startswith("double-integrator-ubf-stcf-s0-") for n in names), names
