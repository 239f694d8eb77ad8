"""Archives are never written behind a sweep's back, never replaced unasked, and a damaged run is
found, left out and recomputed — never counted as done (issue 22, items 1–3, 11, 18, 21, 22).

Damage is made as a disk or a copy makes it: bytes of one data chunk flipped in place (the chunk's
offset from h5py's ``get_chunk_info``), or a dataset gone.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from matplotlib.figure import Figure
from typer.testing import CliRunner

import ubfmpc
import ubfmpc.api
from helpers import signal_group, start, wait_for_text
from helpers import ubfmpc as ubfmpc_cmd
from ubfmpc.archive import (
    TRAJECTORIES,
    Archive,
    ArchiveError,
    ArchiveExistsError,
    compact,
    list_runs,
    load_run,
)
from ubfmpc.cli import app
from ubfmpc.sweep import SweepError, archive_lock

runner = CliRunner()
DI = Path("configs/double-integrator.yaml")
SWEEP = ["sweep", str(DI), "--estimators", "ubf", "--costs", "incf"]


def _sweep(out: Path, seeds: str = "0:3", *extra: str) -> Any:
    return runner.invoke(app, [*SWEEP, "--seeds", seeds, "--out", str(out), *extra])


def _lines(text: str) -> list[str]:
    """The lines of ``text`` but blank ones and notes (the cold numba cache's)."""
    return [line for line in text.splitlines() if line.strip() and not line.startswith("note:")]


def _one_error(result: Any, *needles: str) -> str:
    """The single stderr line of a refused command (exit 2, no traceback), holding ``needles``."""
    lines = _lines(result.stderr)
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit), result.exception
    assert len(lines) == 1 and lines[0].startswith("error: "), lines
    for needle in needles:
        assert needle in lines[0], lines
    return lines[0]


@pytest.fixture(scope="module")
def sweep_archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A finished sweep of the double integrator: three seeds, one combination."""
    out = tmp_path_factory.mktemp("sweep") / "s.h5"
    result = _sweep(out)
    assert result.exit_code == 0, result.output
    return out


@pytest.fixture
def archive_copy(sweep_archive: Path, tmp_path: Path) -> Path:
    path = tmp_path / "s.h5"
    shutil.copy(sweep_archive, path)
    return path


# ============================================================ 1: report and the lock
def test_report_refuses_at_once_an_archive_whose_lock_a_sweep_holds(
    archive_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")  # libhdf5's own lock is off
    before = archive_copy.read_bytes()
    with archive_lock(archive_copy):
        for extra in ([], ["--no-archive-tables"]):
            rep = runner.invoke(app, ["report", str(archive_copy), "--out", str(tmp_path / "r"),
                                      *extra])  # fmt: skip
            _one_error(rep, str(archive_copy), f"is being written by a sweep (pid {os.getpid()})")
    assert archive_copy.read_bytes() == before  # not a byte written
    assert not (tmp_path / "r").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.h5"]  # and the lock file is gone


def test_a_sweep_is_refused_while_a_report_writes_the_archive(archive_copy: Path) -> None:
    before = archive_copy.read_bytes()
    with archive_lock(archive_copy, "report"):
        refused = _sweep(archive_copy, "0:4")
    _one_error(refused, f"is being written by a running `ubfmpc report` (pid {os.getpid()})")
    assert archive_copy.read_bytes() == before


def test_report_takes_the_lock_while_it_writes_and_leaves_no_lock_file(
    archive_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import ubfmpc.report.build as build

    seen: list[str] = []
    write_table = build.Archive.write_table

    def spy(self: Archive, name: str, *args: Any, **kwargs: Any) -> None:
        with pytest.raises(SweepError, match=r"being written by another ubfmpc report"):
            archive_lock(archive_copy, "report").__enter__()
        seen.append(name)
        write_table(self, name, *args, **kwargs)

    monkeypatch.setattr(build.Archive, "write_table", spy)
    rep = runner.invoke(app, ["report", str(archive_copy), "--out", str(tmp_path / "r")])
    assert rep.exit_code == 0, rep.output
    assert seen == ["study"]
    assert not archive_copy.with_name("s.h5.lock").exists()


@pytest.mark.slow
def test_report_refuses_a_running_sweeps_archive_without_hdf5_locking(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Real processes, libhdf5's file locking off (as on many network file systems): the report
    refuses at once, exit 2, and the sweep's archive holds no table and every run intact."""
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")
    out, log = tmp_path / "s.h5", tmp_path / "sweep.txt"
    sweep = start(ubfmpc_cmd(*SWEEP, "--seeds", "0:400", "--out", str(out)), log)
    try:
        wait_for_text(log, "to run", sweep, timeout=300)  # the archive is locked and open
        rep = subprocess.run(ubfmpc_cmd("report", str(out), "--out", str(tmp_path / "r")),
                             capture_output=True, text=True, timeout=300)  # fmt: skip
        assert sweep.poll() is None, "the sweep ended before the report ran: make it longer"
        assert rep.returncode == 2, rep.stderr
        assert f"is being written by a sweep (pid {sweep.pid})" in rep.stderr, rep.stderr
        assert "Traceback" not in rep.stderr and len(_lines(rep.stderr)) == 1, rep.stderr
        signal_group(sweep, signal.SIGINT)
        assert sweep.wait(timeout=120) == 130, log.read_text()
    finally:
        signal_group(sweep, signal.SIGKILL)
    assert not (tmp_path / "r").exists()
    with h5py.File(out, "r") as f:
        assert "tables" not in f
    with Archive(out) as a:
        ids = a.run_ids()
        assert ids and a.damaged(ids) == {}


# ============================================================ 2: Run.save
@pytest.fixture(scope="module")
def one_run() -> ubfmpc.api.Run:
    return ubfmpc.run(DI, seed=7)


def _foreign_hdf5(path: Path) -> None:
    with h5py.File(path, "w") as f:
        f["data"] = np.arange(3)


@pytest.mark.parametrize(
    ("make", "what"),
    [
        (lambda p, s: p.write_text("my notes\n"), "is not an HDF5 file"),
        (lambda p, s: shutil.copy(s, p), "a ubfmpc archive of 3 runs"),
        (lambda p, s: _foreign_hdf5(p), "an HDF5 file of another program"),
        (lambda p, s: ubfmpc.run(DI, seed=8).save(p), "already holds another run"),
    ],
    ids=["text", "sweep", "foreign-hdf5", "another-run"],
)
def test_run_save_refuses_to_replace_what_is_not_this_runs_archive(
    one_run: Any, sweep_archive: Path, tmp_path: Path, make: Callable[..., Any], what: str
) -> None:
    path = tmp_path / "notes.txt"
    make(path, sweep_archive)
    before = path.read_bytes()
    with pytest.raises(ArchiveExistsError, match="force=True") as refused:
        one_run.save(path)
    assert what in str(refused.value) and str(path) in str(refused.value)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"]  # no temporary left
    one_run.save(path, force=True)  # asked for: replaced
    assert [r.run_id for r in ubfmpc.load(path)] == [one_run.run_id]


def test_run_save_replaces_its_own_archive(one_run: Any, tmp_path: Path) -> None:
    path = tmp_path / "r.h5"
    one_run.save(path)
    one_run.save(path)  # the same run, saved again: no refusal
    assert [r.run_id for r in ubfmpc.load(path)] == [one_run.run_id]


def test_run_says_what_the_file_it_would_replace_is(tmp_path: Path) -> None:
    """Item 22: a text file where `ubfmpc run` writes is not called "another run"."""
    cfg = ubfmpc.api.config_of(DI)
    path = ubfmpc.api.archive_path(tmp_path, cfg)
    path.write_text("run,rmse\n1,0.001\n")
    refused = runner.invoke(app, ["run", str(DI), "--out", str(tmp_path), "--no-plot"])
    line = _one_error(refused, str(path), "is not an HDF5 file", "--force")
    assert "another run" not in line
    assert path.read_text() == "run,rmse\n1,0.001\n"


# ============================================================ 3: damaged runs
def _flip_chunk(path: Path, rid: str, dataset: str) -> None:
    """Flip bytes in the middle of the first chunk of ``dataset`` of run ``rid``, in place."""
    with h5py.File(path, "r") as f:
        info = f[f"runs/{rid}/{dataset}"].id.get_chunk_info(0)
    with path.open("r+b") as fh:
        fh.seek(info.byte_offset + info.size // 2)
        chunk = fh.read(8)
        fh.seek(info.byte_offset + info.size // 2)
        fh.write(bytes(b ^ 0xFF for b in chunk))


def _delete(path: Path, rid: str, dataset: str) -> None:
    with h5py.File(path, "a") as f:
        del f[f"runs/{rid}/{dataset}"]


DAMAGE = {
    "chunk-u": (_flip_chunk, "u", "dataset u cannot be read"),
    "chunk-A": (_flip_chunk, "A", "dataset A cannot be read"),
    "chunk-timing": (_flip_chunk, "timing/plant", "dataset timing/plant cannot be read"),
    "missing-x_hat": (_delete, "x_hat", "missing dataset(s) x_hat"),
    "missing-events": (_delete, "events/empty", "missing dataset(s) events/empty"),
    "missing-timing": (_delete, "timing/model", "missing dataset(s) timing/model"),
}


def _damage(path: Path, kind: str, which: int = 0) -> tuple[str, str]:
    """Damage run number ``which`` (by run id) of ``path``; its id and the expected reason."""
    make, dataset, reason = DAMAGE[kind]
    rid = sorted(r.run_id for r in list_runs(path))[which]
    make(path, rid, dataset)
    return rid, reason


@pytest.mark.parametrize("kind", sorted(DAMAGE))
def test_a_damaged_run_is_listed_as_damaged(archive_copy: Path, kind: str) -> None:
    rid, reason = _damage(archive_copy, kind)
    runs = {r.run_id: r for r in list_runs(archive_copy, verify=True)}
    assert runs[rid].status == "damaged" and reason in runs[rid].error
    assert [r.status for k, r in runs.items() if k != rid] == ["complete", "complete"]
    with pytest.raises(ArchiveError, match=r"is damaged .*recomputes damaged runs"):
        load_run(archive_copy, rid)
    shown = runner.invoke(app, ["show", str(archive_copy)])
    assert shown.exit_code == 0, shown.output
    (row,) = [line for line in shown.stdout.splitlines() if rid in line]
    assert "damaged" in row
    assert f"1 damaged run(s) ({rid})" in shown.stderr
    quick = runner.invoke(app, ["show", str(archive_copy), "--no-verify"])  # attributes only
    assert quick.exit_code == 0, quick.output
    (row,) = [line for line in quick.stdout.splitlines() if rid in line]
    assert "complete" in row


def _arrays(path: Path, rid: str) -> dict[str, bytes]:
    r = load_run(path, rid).result
    assert r is not None
    out = {name: np.asarray(getattr(r, attr)).tobytes() for name, (attr, _) in TRAJECTORIES.items()}
    return out | {"events/empty": r.events_empty.tobytes()}  # timing: the machine's, not the run's


@pytest.mark.parametrize("retry", [False, True], ids=["resume", "retry-failed"])
def test_the_next_sweep_recomputes_exactly_the_damaged_runs_bit_identically(
    archive_copy: Path, sweep_archive: Path, retry: bool
) -> None:
    chunked, _ = _damage(archive_copy, "chunk-u", 0)
    missing, _ = _damage(archive_copy, "missing-x_hat", 2)
    intact = sorted({r.run_id for r in list_runs(archive_copy)} - {chunked, missing})
    untouched = {rid: load_run(archive_copy, rid).finished_utc for rid in intact}
    again = _sweep(archive_copy, "0:3", *(["--retry-failed"] if retry else []))
    assert again.exit_code == 0, again.output
    assert "3 runs — 1 already done, 2 computed, 0 failed" in again.stderr, again.stderr
    for rid in (chunked, missing):
        assert f"{rid}: damaged in the archive" in again.stderr
    assert {r.run_id: r.status for r in list_runs(archive_copy, verify=True)} == {
        rid: "complete" for rid in (chunked, missing, *intact)
    }
    assert {rid: load_run(archive_copy, rid).finished_utc for rid in intact} == untouched
    for rid in (chunked, missing):  # bit-identical to the run of a fresh sweep
        assert _arrays(archive_copy, rid) == _arrays(sweep_archive, rid)
    rerun = _sweep(archive_copy, "0:3")
    assert "3 runs — 3 already done, 0 computed" in rerun.stderr, rerun.stderr


def test_compact_leaves_damaged_runs_behind_and_names_them(
    archive_copy: Path, tmp_path: Path
) -> None:
    chunked, _ = _damage(archive_copy, "chunk-A", 1)
    missing, _ = _damage(archive_copy, "missing-timing", 0)
    with pytest.warns(UserWarning, match="2 damaged run") as caught:
        copied = compact(archive_copy, tmp_path / "clean.h5")
    text = str(caught[0].message)
    assert chunked in text and missing in text
    assert chunked not in copied and missing not in copied and len(copied) == 1
    clean = list_runs(tmp_path / "clean.h5", verify=True)
    assert [(r.run_id, r.status) for r in clean] == [(copied[0], "complete")]


def test_report_leaves_a_damaged_run_out_with_a_warning(archive_copy: Path, tmp_path: Path) -> None:
    rid, reason = _damage(archive_copy, "chunk-u", 1)
    rep = runner.invoke(app, ["report", str(archive_copy), "--out", str(tmp_path / "r")])
    assert rep.exit_code == 0, rep.output
    assert f"warning: {rid} is damaged ({reason}" in rep.stderr and "left out" in rep.stderr
    text = (tmp_path / "r" / "report.md").read_text()
    (row,) = [line for line in text.splitlines() if rid in line]
    assert "damaged" in row
    head, *rows = [line.split(",") for line in (tmp_path / "r" / "study.csv").read_text().split()]
    rmse = [
        dict(zip(head, row, strict=True)) for row in rows if row[head.index("metric")] == "rmse_y"
    ]
    assert [row["n"] for row in rmse] == ["2"]  # the two intact seeds are the replicates


# ============================================================ 11: other plants
def _variant(tmp_path: Path, name: str, **params: Any) -> Path:
    """A one-seed sweep of the double integrator with other plant params."""
    out = tmp_path / f"{name}.h5"
    sets = [a for k, v in params.items() for a in ("--set", f"plant.params.{k}={v}")]
    res = runner.invoke(app, [*SWEEP, "--seeds", "0", "--out", str(out), *sets])
    assert res.exit_code == 0, res.output
    return out


@pytest.mark.parametrize(
    ("params", "differ"),
    [
        ({"output_units": "[rad]", "state_units": "[rad, rad/s]"}, "output units"),
        ({"output_names": "[q]", "state_names": "[q, w]"}, "output names"),
        ({"input_names": "[torque]"}, "input names"),
    ],
    ids=["units", "names", "inputs"],
)
def test_compare_refuses_runs_of_different_plants(
    sweep_archive: Path, tmp_path: Path, params: dict[str, str], differ: str
) -> None:
    other = _variant(tmp_path, "other", **params)
    refused = runner.invoke(app, ["compare", str(sweep_archive), str(other)])
    line = _one_error(refused, f"A ({sweep_archive})", f"B ({other}", differ, "plant 'lti'")
    assert "different plants" in line
    assert refused.stdout == ""  # refused before any table


# ============================================================ 18, 21: --plot
@pytest.mark.parametrize(
    ("target", "needle"),
    [
        ("x.xyz", ".xyz is not an image format"),
        ("g2.h5", ".h5 is an archive, not an image format"),
        ("figure", "no file extension"),
        ("sub", "is a directory"),
        ("missing/x.png", "does not exist"),
    ],
)
def test_compare_plot_refuses_a_path_that_is_no_image_before_computing(
    sweep_archive: Path, tmp_path: Path, target: str, needle: str
) -> None:
    (tmp_path / "sub").mkdir()
    before = sorted(tmp_path.rglob("*"))
    plot = tmp_path / target
    res = runner.invoke(app, ["compare", str(sweep_archive), str(sweep_archive), "--plot",
                              str(plot)])  # fmt: skip
    _one_error(res, "--plot", str(plot), needle)
    assert res.stdout == ""  # checked before computing anything
    assert sorted(tmp_path.rglob("*")) == before


@pytest.mark.parametrize("ext", ["pdf", "png", "svg"])
def test_ctrl_c_while_compare_writes_its_figure_leaves_no_file(
    sweep_archive: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, ext: str
) -> None:
    written: list[int] = []

    def interrupted(self: Figure, fh: Any, **kwargs: Any) -> None:
        fh.write(b"%PDF-1.4 half a figure")  # some bytes out, then Ctrl-C
        written.append(fh.tell())
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", interrupted)
    plot = tmp_path / f"p.{ext}"
    res = runner.invoke(app, ["compare", str(sweep_archive), str(sweep_archive), "--plot",
                              str(plot)])  # fmt: skip
    assert written, "the figure was never written"
    assert res.exit_code == 130, res.output
    assert "interrupted" in res.stderr and "no figure was written" in res.stderr
    assert "Traceback" not in res.output
    assert list(tmp_path.iterdir()) == []  # neither the target nor a temporary


def test_compare_plot_writes_the_format_of_its_extension(
    sweep_archive: Path, tmp_path: Path
) -> None:
    plot = tmp_path / "c.pdf"
    res = runner.invoke(app, ["compare", str(sweep_archive), str(sweep_archive), "--plot",
                              str(plot)])  # fmt: skip
    assert res.exit_code == 0, res.output
    assert plot.read_bytes().startswith(b"%PDF") and f"figure: {plot}" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.pdf"]
