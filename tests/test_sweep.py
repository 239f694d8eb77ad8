"""Sweeps: the grid, run identity, resume, executors that agree bit for bit, kills, locks."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from helpers import finished_while_writing
from ubfmpc.archive import Archive, list_runs, load_run
from ubfmpc.config import ConfigError
from ubfmpc.sweep import (
    SweepError,
    SweepSpec,
    archive_lock,
    expand,
    load_sweep_file,
    parse_grid,
    parse_seeds,
    run_sweep,
)

EXP2 = Path("configs/exp2.yaml")
SHORT = ["reference.hold=0.3", "reference.segment_time=1.0"]  # 0.5 + 1.0 + 0.3 s: 181 steps


def _spec(tmp_path: Path, **kw) -> SweepSpec:
    base = {"configs": [EXP2], "estimators": ["ubf"], "costs": ["stcf", "incf"],
            "seeds": [0, 1], "overrides": list(SHORT), "out": tmp_path / "sweep.h5"}  # fmt: skip
    base.update(kw)
    return SweepSpec(**base)


def _arrays(path: Path) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    with Archive(path, "r") as a:
        for rid in a.run_ids():
            r = a.load_run(rid).result
            out[rid] = {
                k: getattr(r, k) for k in ("x", "y", "x_hat", "x_lo", "x_hi", "u", "A", "B")
            }
    return out


def test_seed_and_grid_parsing() -> None:
    assert parse_seeds("0:3") == [0, 1, 2]
    assert parse_seeds("4,1") == [4, 1]
    assert parse_grid(
        ["controller.horizon=5,10", "estimator.r=[0.001,0.001,0.001],[0.002,0.002,0.002]"]
    ) == {
        "controller.horizon": [5, 10],
        "estimator.r": [[1e-3] * 3, [2e-3] * 3],
    }
    with pytest.raises(SweepError):
        parse_seeds("a:b")
    with pytest.raises(SweepError):
        parse_grid(["controller.horizon"])


def test_grid_is_the_cartesian_product_with_unique_run_ids(tmp_path: Path) -> None:
    tasks = expand(_spec(tmp_path, estimators=["ubf", "kf"], grid={"controller.horizon": [5, 10]}))
    assert len(tasks) == 2 * 2 * 2 * 2
    assert len({t.run_id for t in tasks}) == len(tasks)
    combos = {(t.config["estimator"]["kind"], t.config["controller"]["cost"],
               t.config["controller"]["horizon"], t.config["seed"]) for t in tasks}  # fmt: skip
    assert len(combos) == 16
    # the same grid point twice is one run
    again = expand(_spec(tmp_path, seeds=[0, 0], costs=["incf", "incf"]))
    assert len(again) == 1


def test_every_bad_grid_point_is_reported_before_anything_runs(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        expand(_spec(tmp_path, estimators=["ubf", "pf"], grid={"controller.horizon": [0, 10]}))
    text = "\n".join(info.value.problems)
    assert "estimator.kind" in text and "controller.horizon" in text
    assert not (tmp_path / "sweep.h5").exists()


def test_paper_sweep_file() -> None:
    spec = load_sweep_file(Path("configs/paper.yaml"))
    assert [p.name for p in spec.configs] == ["exp1.yaml", "exp2.yaml"]
    assert spec.seeds == list(range(10))
    assert len(expand(spec)) == 80  # 2 experiments × 2 estimators × 2 costs × 10 seeds


def test_resume_computes_only_missing_runs(tmp_path: Path) -> None:
    spec = _spec(tmp_path)
    first = run_sweep(expand(_spec(tmp_path, seeds=[0])), spec.out)
    assert len(first.completed) == 2 and first.skipped == 0
    second = run_sweep(expand(spec), spec.out)
    assert second.skipped == 2 and len(second.completed) == 2
    third = run_sweep(expand(spec), spec.out)
    assert third.skipped == 4 and third.completed == []
    # a changed config is a different run, never an overwrite
    changed = run_sweep(
        expand(_spec(tmp_path, seeds=[0], overrides=[*SHORT, "controller.q_u=0.02"])), spec.out
    )
    assert len(changed.completed) == 2
    assert len(list_runs(spec.out)) == 6


@pytest.mark.slow
def test_serial_processes_and_dask_give_bit_identical_archives(tmp_path: Path) -> None:
    pytest.importorskip("dask.distributed")
    tasks = expand(_spec(tmp_path))
    paths = {name: tmp_path / f"{name}.h5" for name in ("serial", "jobs2", "dask")}
    run_sweep(tasks, paths["serial"])
    run_sweep(tasks, paths["jobs2"], jobs=2)
    run_sweep(tasks, paths["dask"], jobs=2, dask="local")
    ref = _arrays(paths["serial"])
    assert len(ref) == 4
    for name in ("jobs2", "dask"):
        other = _arrays(paths[name])
        assert other.keys() == ref.keys()
        for rid, arrays in ref.items():
            for key, arr in arrays.items():
                assert np.array_equal(arr, other[rid][key], equal_nan=True), (name, rid, key)


def test_failed_runs_are_archived_and_the_sweep_goes_on(tmp_path: Path) -> None:
    bad = [*SHORT, "estimator.r=[1e-9, 1e-9, 1e-9]", "estimator.ubf.on_empty=raise"]
    tasks = expand(_spec(tmp_path, costs=["incf"], overrides=bad)) + expand(
        _spec(tmp_path, costs=["stcf"])
    )
    summary = run_sweep(tasks, tmp_path / "sweep.h5")
    assert len(summary.failed) == 2 and len(summary.completed) == 2
    runs = {r.run_id: r for r in list_runs(tmp_path / "sweep.h5")}
    for task, error in summary.failed:
        assert runs[task.run_id].failed and "EmptyIntersection" in runs[task.run_id].error
        assert error == runs[task.run_id].error
    fast = run_sweep(tasks, tmp_path / "fast.h5", fail_fast=True)
    assert fast.stopped_early and len(fast.failed) == 1


def test_a_second_writer_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "sweep.h5"
    with archive_lock(out), pytest.raises(SweepError, match="being written by another"):
        run_sweep(expand(_spec(tmp_path)), out)
    # a stale lock of a dead process is taken over
    (tmp_path / "sweep.h5.lock").write_text("999999999")
    assert len(run_sweep(expand(_spec(tmp_path, seeds=[0])), out).completed) == 2


@pytest.mark.slow
def test_sigkill_mid_sweep_leaves_a_readable_archive_and_resume_fills_it(tmp_path: Path) -> None:
    out = tmp_path / "sweep.h5"
    longer = ["reference.hold=2.0", "reference.segment_time=1.0"]  # ≈ 0.3 s per run
    cmd = [sys.executable, "-m", "ubfmpc.cli", "sweep", str(EXP2), "--estimators", "ubf",
           "--seeds", "0:15", "--out", str(out)]  # fmt: skip
    cmd += [a for s in longer for a in ("--set", s)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and finished_while_writing(out) < 3:
        time.sleep(0.1)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    survivors = list_runs(out)
    assert 3 <= len(survivors) < 30
    for info in survivors:
        assert load_run(out, info.run_id).result.status == "complete"
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(survivors)} already in" in rerun.stderr
    assert len(list_runs(out)) == 30


def test_cli_sweep_reports_bad_input_with_status_two(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from ubfmpc.cli import app

    result = CliRunner().invoke(
        app, ["sweep", str(EXP2), "--seeds", "x", "--out", str(tmp_path / "s.h5")]
    )
    assert result.exit_code == 2 and "--seeds" in result.output
    sweep_file = tmp_path / "bad.yaml"
    sweep_file.write_text(yaml.safe_dump({"configs": ["nope.yaml"], "colour": 1}))
    result = CliRunner().invoke(app, ["sweep", str(sweep_file)])
    assert result.exit_code == 2 and "unknown sweep key" in result.output
    assert not (tmp_path / "s.h5").exists()


@pytest.mark.parametrize("key", ["estimator.kind=kf", "controller.cost=stcf", "seed=3"])
def test_grid_axes_cannot_be_overridden_by_set(tmp_path: Path, key: str) -> None:
    with pytest.raises(SweepError, match="is a sweep axis"):
        expand(_spec(tmp_path, overrides=[*SHORT, key]))


def test_the_lock_follows_the_real_file_not_the_name(tmp_path: Path, monkeypatch) -> None:
    """Regression: with HDF5_USE_FILE_LOCKING=FALSE two sweeps reaching one archive through a
    symlink both ran and destroyed its index. The sweep lock is named from the resolved path, so
    a second writer is refused however it names the file (symlinked file or directory)."""
    monkeypatch.setenv("HDF5_USE_FILE_LOCKING", "FALSE")
    real_dir = tmp_path / "real"
    real_dir.mkdir()
    archive = real_dir / "sweep.h5"
    archive.write_bytes(b"")
    (tmp_path / "link.h5").symlink_to(archive)
    (tmp_path / "linkdir").symlink_to(real_dir)
    with archive_lock(archive):
        for other in (tmp_path / "link.h5", tmp_path / "linkdir" / "sweep.h5",
                      Path(os.path.relpath(archive))):  # fmt: skip
            with (
                pytest.raises(SweepError, match="being written by another ubfmpc sweep"),
                archive_lock(other),
            ):
                pass
    with archive_lock(tmp_path / "link.h5"):  # released: the symlink takes it now
        assert (real_dir / "sweep.h5.lock").exists()


@pytest.mark.slow
def test_an_unreachable_dask_scheduler_leaves_no_empty_archive(tmp_path: Path) -> None:
    pytest.importorskip("distributed")
    from typer.testing import CliRunner

    from ubfmpc.cli import app

    out = tmp_path / "s.h5"
    res = CliRunner().invoke(app, ["sweep", "configs/double-integrator.yaml", "--seeds", "0",
                                   "--estimators", "ubf", "--costs", "incf",
                                   "--dask", "tcp://127.0.0.1:1", "--out", str(out)])  # fmt: skip
    assert res.exit_code == 2 and "cannot reach the scheduler" in res.stderr
    assert list(tmp_path.iterdir()) == []  # no archive, no lock


@pytest.mark.parametrize("address", ["foo", "tcp://", "tcp://host:notaport", "tcp://h:99999"])
def test_a_malformed_dask_address_is_one_line_and_writes_nothing(tmp_path: Path, address) -> None:
    from typer.testing import CliRunner

    from ubfmpc.cli import app

    res = CliRunner().invoke(app, ["sweep", "configs/double-integrator.yaml", "--seeds", "0",
                                   "--dask", address, "--out", str(tmp_path / "s.h5")])  # fmt: skip
    assert res.exit_code == 2 and res.stderr.count("error:") == 1
    assert "scheduler address like tcp://host:8786" in res.stderr
    assert list(tmp_path.iterdir()) == []


def test_an_interrupt_inside_a_kernel_while_the_config_is_checked_is_no_failed_run(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A kill of the sweep reaches a worker as the CLI's SIGTERM interrupt, which numba wraps in
    a SystemError when it lands inside a compiled kernel (the robot's kinematics check the config
    too): the worker must stop, not archive the run as failed (it was a flaky 'worker error')."""
    from ubfmpc.sweep import executors

    def interrupted(*args: object, **kwargs: object) -> None:
        try:
            raise KeyboardInterrupt("SIGTERM")
        except KeyboardInterrupt as exc:
            raise SystemError("CPUDispatcher returned a result with an exception set") from exc

    monkeypatch.setattr(executors, "validate_config", interrupted)
    task = executors.Task(run_id="0" * 16, config={}, label="t")
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        executors.run_task(task)
