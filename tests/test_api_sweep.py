"""``ubfmpc.sweep`` and ``ubfmpc.report`` in the Python API (issue 23 item 10): the archive and
the report of the command line from Python values, the command line's messages for bad input,
a progress display that is silent, a callback or a bar, and a bar that Jupyter shows without
terminal codes (executed by nbclient, as the tour notebook is)."""

from __future__ import annotations

import re
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient
from typer.testing import CliRunner

import ubfmpc
from ubfmpc.archive import ArchiveError, list_runs
from ubfmpc.cli import app
from ubfmpc.config import ConfigError
from ubfmpc.sweep import SweepError

DI = Path("configs/double-integrator.yaml").resolve()
ANSI = re.compile(r"\x1b\[")


def _cli(*args: str) -> tuple[int, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.stderr


def test_dir_lists_sweep_and_report_and_both_stay_callable_beside_their_subpackages() -> None:
    import ubfmpc.report.build
    import ubfmpc.sweep.driver  # the import system sets the subpackages on ubfmpc

    assert {"sweep", "report", "run", "load", "SweepResult"} <= set(dir(ubfmpc))
    assert callable(ubfmpc.sweep) and callable(ubfmpc.report)
    assert ubfmpc.sweep.run_sweep is ubfmpc.sweep.driver.run_sweep  # still the library
    assert ubfmpc.report.make_report is ubfmpc.report.build.make_report


@pytest.mark.slow
def test_sweep_writes_the_runs_the_cli_writes_and_resumes(tmp_path: Path) -> None:
    axes = {"sensor.noise_bound": [[1e-3], [4e-3]], "estimator.r": [[1e-3], [4e-3]]}
    calls: list[tuple[int, int]] = []
    done = ubfmpc.sweep(DI, zip=axes, estimators=["ubf"], costs="incf", seeds=[0, 1],
                        set={"controller.horizon": 5}, out=tmp_path / "api" / "s.h5",
                        progress=lambda *a: calls.append(a))  # fmt: skip
    assert isinstance(done, ubfmpc.SweepResult)
    assert done.archive == tmp_path / "api" / "s.h5" and len(done.run_ids) == 4
    assert (done.summary.total, done.summary.skipped, len(done.summary.completed)) == (4, 0, 4)
    assert calls == [(0, 4), (1, 4), (2, 4), (3, 4), (4, 4)]
    assert [r.run_id for r in done.runs()] == list(done.run_ids)
    assert "4 runs — 0 already done, 4 computed, 0 failed" in repr(done)
    code, _ = _cli("sweep", str(DI), "--zip", "sensor.noise_bound=[1e-3],[4e-3]", "--zip",
                   "estimator.r=[1e-3],[4e-3]", "--estimators", "ubf", "--costs", "incf",
                   "--seeds", "0,1", "--set", "controller.horizon=5", "--out",
                   str(tmp_path / "cli.h5"))  # fmt: skip
    assert code == 0
    cli_ids = {r.run_id for r in list_runs(tmp_path / "cli.h5")}
    assert cli_ids == set(done.run_ids)  # the same resolved configs, so the same run ids
    again = ubfmpc.sweep(DI, zip=axes, estimators="ubf", costs=["incf"], seeds="0:2",
                         set={"controller.horizon": 5}, out=done.archive,
                         progress=False)  # fmt: skip
    assert (again.summary.skipped, again.summary.completed) == (4, [])

    rep = ubfmpc.report(done.archive, formats="md")
    assert rep.out_dir == done.archive.parent and (rep.out_dir / "report.md").is_file()
    assert (rep.out_dir / "study-sensor.noise_bound.png").is_file()
    code, _ = _cli("report", str(tmp_path / "cli.h5"), "--format", "md", "--out",
                   str(tmp_path / "cli-rep"))  # fmt: skip
    assert code == 0
    assert sorted(p.name for p in rep.files) == sorted(
        p.name for p in (tmp_path / "cli-rep").iterdir()
    )


def _message(exc: pytest.ExceptionInfo[BaseException]) -> list[str]:
    value = exc.value
    return value.problems if isinstance(value, ConfigError) else [str(value)]


@pytest.mark.parametrize(
    ("api", "cli"),
    [
        ({"grid": {"seed": [1, 2]}}, ["--grid", "seed=1,2"]),
        ({"zip": {"sensor.noise_bound": [[1e-3], [2e-3]], "estimator.r": [[1e-3]]}},
         ["--zip", "sensor.noise_bound=[1e-3],[2e-3]", "--zip", "estimator.r=[1e-3]"]),
        ({"set": {"controller.horizon": 0}}, ["--set", "controller.horizon=0"]),
        ({"seeds": "x"}, ["--seeds", "x"]),
        ({"dask": "nowhere"}, ["--dask", "nowhere"]),
        ({"estimators": []}, ["--estimators", ","]),
    ],
)  # fmt: skip
def test_bad_input_raises_the_cli_message_and_writes_nothing(
    tmp_path: Path, api: dict, cli: list[str]
) -> None:
    out = tmp_path / "x.h5"
    with pytest.raises((SweepError, ConfigError)) as exc:
        ubfmpc.sweep(DI, out=out, progress=False, **api)
    code, stderr = _cli("sweep", str(DI), *cli, "--out", str(out))
    assert code == 2
    assert [line.removeprefix("error: ") for line in stderr.splitlines()] == _message(exc)
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        ({"grid": "controller.horizon=5"}, "grid"),
        ({"grid": {"controller.horizon": 5}}, "grid['controller.horizon']"),
        ({"zip": {"estimator.r": [object()]}}, "zip['estimator.r'][0]"),
        ({"seeds": 1.5}, "seeds"),
        ({"jobs": 0}, "jobs"),
        ({"progress": "yes"}, "progress"),
        ({"estimators": 3}, "estimators"),
    ],
)
def test_an_argument_of_the_wrong_type_is_a_type_error_naming_it(
    tmp_path: Path, kwargs: dict, named: str
) -> None:
    with pytest.raises(TypeError, match=re.escape(named)):
        ubfmpc.sweep(DI, out=tmp_path / "x.h5", **kwargs)
    with pytest.raises(TypeError, match="configs"):
        ubfmpc.sweep(3, out=tmp_path / "x.h5")
    assert not list(tmp_path.iterdir())


def test_report_of_a_bad_archive_raises_the_cli_message(tmp_path: Path) -> None:
    bad = tmp_path / "none.h5"
    with pytest.raises(ArchiveError) as exc:
        ubfmpc.report(bad)
    code, stderr = _cli("report", str(bad))
    assert code == 2 and stderr.strip() == f"error: {exc.value}"
    with pytest.raises(ConfigError, match="no such config file"):
        ubfmpc.report(bad, paper_configs=[tmp_path / "missing.yaml"])


@pytest.mark.slow
def test_progress_true_prints_a_line_per_run_in_a_log_and_false_prints_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    ubfmpc.sweep(DI, estimators="ubf", costs="incf", seeds=2, out=tmp_path / "a.h5")
    err = capsys.readouterr().err
    assert "1 runs in the grid, 0 already in" in err and "[1/1] double-integrator" in err
    assert "1 runs — 0 already done, 1 computed, 0 failed" in err
    ubfmpc.sweep(DI, estimators="ubf", costs="incf", seeds=3, out=tmp_path / "a.h5",
                 progress=False)  # fmt: skip
    assert capsys.readouterr() == ("", "")


@pytest.mark.slow
def test_the_progress_bar_renders_in_jupyter_without_terminal_codes(tmp_path: Path) -> None:
    code = (
        "import ubfmpc\n"
        f"done = ubfmpc.sweep({str(DI)!r}, estimators='ubf,kf', costs='incf', seeds='0:2', "
        f"out={str(tmp_path / 'nb.h5')!r})\n"
        "done"
    )
    nb = nbformat.v4.new_notebook(cells=[nbformat.v4.new_code_cell(code)])
    client = NotebookClient(nb, timeout=300, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}})  # fmt: skip
    client.execute()
    outputs = nb.cells[0].outputs
    assert not [o for o in outputs if o.output_type == "error"], outputs
    html = [o.data["text/html"] for o in outputs if "text/html" in o.get("data", {})]
    # the bar, updated in place to its end: one display, at 4 of 4 runs
    bars = [h for h in html if "<progress" in h]
    assert len(bars) == 1 and '<progress value="4" max="4"' in bars[0], html
    assert "4/4 runs, 0 failed" in bars[0]
    text = notebook_text(nb)
    assert not ANSI.search(text), repr(text[:2000])
    assert "SweepResult(" in text and "4 runs — 0 already done, 4 computed" in text


def notebook_text(nb: nbformat.NotebookNode) -> str:
    """Every text of the notebook's outputs (streams, and each MIME type of displays and
    results), decoded: where a terminal code would show."""
    parts = []
    for cell in nb.cells:
        for o in cell.get("outputs", []):
            parts.append(o.get("text", ""))
            parts += [v if isinstance(v, str) else str(v) for v in o.get("data", {}).values()]
    return "\n".join(parts)


def test_every_docs_figure_is_made_by_make_docs_figures_and_its_doc_says_so() -> None:
    """docs/img/ holds only figures that tools/docs_figures.py (``make docs-figures``) makes
    from a study of configs/studies/, and every doc that shows one names that command."""
    import importlib.util

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("docs_figures", root / "tools/docs_figures.py")
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    shown = {p.name for p in (root / "docs/img").iterdir()}
    assert shown == {figure for made in tool.FIGURES.values() for figure, _ in made}
    for study in tool.FIGURES:
        assert (root / "configs/studies" / f"{study}.yaml").is_file()
    assert "docs-figures:" in (root / "Makefile").read_text()
    for doc in [root / "README.md", *sorted((root / "docs").glob("*.md"))]:
        text = doc.read_text()
        if "](img/" in text or "](docs/img/" in text:
            assert "make docs-figures" in text, doc.name
