"""The HDF5 archive (docs/archive.md): exact layout, lossless round trip, crash safety, errors.

References: the layout table of docs/archive.md (checked with plain h5py, as other tools read
it) and
the RunResult contract of ``ubfmpc.experiment``. Round trips compare arrays by their bytes, so
"equal" means bit-identical (−0.0 and NaN payloads included).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ubfmpc import archive
from ubfmpc.archive import (
    TABLE1_DTYPE,
    Archive,
    ArchiveError,
    canonical_json,
    config_sha256,
    list_runs,
    load_run,
    run_id,
    save_run,
    write_single_run,
)
from ubfmpc.loop import TIMING_PARTS, RunResult
from ubfmpc.plants import PKM, PlantInfo

#: The paper's robot as a run records it.
ROBOT = PlantInfo.of(PKM(), "pkm4rrr")

SHAPES = {
    "t": (),
    "w": (3,),
    "x": (6,),
    "y": (3,),
    "x_hat": (6,),
    "x_lo": (6,),
    "x_hi": (6,),
    "u": (4,),
    "A": (6, 6),
    "B": (6, 4),
    "cost": (),
}
RUN_ATTRS = {
    "name": str,
    "status": str,
    "error": str,
    "config_yaml": str,
    "config_sha256": str,
    "seed": np.integer,
    "estimator": str,
    "cost": str,
    "git_commit": str,
    "git_dirty": np.bool_,
    "versions": str,
    "host": str,
    "started_utc": str,
    "finished_utc": str,
    "wall_s": np.floating,
    "steps": np.integer,
}


def make_result(T: int = 8, seed: int = 0, *, status: str = "complete", **kw: Any) -> RunResult:
    """A small RunResult with random trajectories of the docs/archive.md shapes."""
    rng = np.random.default_rng(seed)

    def r(*shape: int) -> np.ndarray:
        return rng.standard_normal((T, *shape))

    fields: dict[str, Any] = dict(
        name="exp1",
        estimator="ubf",
        cost="incf",
        seed=seed,
        config_yaml=f"name: exp1\nseed: {seed}\n",
        plant=ROBOT,
        t=np.arange(T) * 0.01,
        w=r(3),
        x=r(6),
        y=r(3),
        x_hat=r(6),
        x_lo=r(6) - 1.0,
        x_hi=r(6) + 1.0,
        u=r(4),
        A=r(6, 6),
        B=r(6, 4),
        cost_J=np.abs(r()),
        timing={p: np.abs(r()) * 1e-4 for p in TIMING_PARTS},
        events_empty=rng.integers(0, 2, T),
        extras={},
        status=status,
        error="" if status == "complete" else "RuntimeError: LP infeasible",
        steps=T,
        started_utc="2024-05-01T12:00:00.000+00:00",
        finished_utc="2024-05-01T12:00:01.500+00:00",
        wall_s=1.5,
    )
    fields.update(kw)
    return RunResult(**fields)


def make_config(seed: int = 0, estimator: str = "ubf") -> dict[str, Any]:
    return {"name": "exp1", "seed": seed, "estimator": {"kind": estimator}, "horizon": 10}


def bits_equal(a: Any, b: Any) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_results_equal(a: RunResult, b: RunResult) -> None:
    """Every field equal; every array bit-identical with the same dtype and shape."""
    for name in ("name", "estimator", "cost", "seed", "config_yaml", "status", "error", "steps"):
        assert getattr(a, name) == getattr(b, name), name
    for name in ("started_utc", "finished_utc"):
        assert getattr(a, name) == getattr(b, name), name
    assert struct.pack("<d", a.wall_s) == struct.pack("<d", b.wall_s)
    for name in ("t", "w", "x", "y", "x_hat", "x_lo", "x_hi", "u", "A", "B", "cost_J"):
        assert bits_equal(getattr(a, name), getattr(b, name)), name
    assert bits_equal(a.events_empty.astype(np.int64), b.events_empty)
    assert a.timing.keys() == b.timing.keys()
    for part in a.timing:
        assert bits_equal(a.timing[part], b.timing[part]), part
    assert a.extras.keys() == b.extras.keys()
    for name in a.extras:
        assert bits_equal(a.extras[name], b.extras[name]), name


# --- run identity --------------------------------------------------------------------------------


def test_run_id_is_truncated_sha256_of_canonical_json() -> None:
    cfg = {"b": [1, 2.5], "a": {"z": None, "y": "ü"}}
    text = canonical_json(cfg)
    assert text == '{"a":{"y":"\\u00fc","z":null},"b":[1,2.5]}'
    assert canonical_json({"a": {"y": "ü", "z": None}, "b": [1, 2.5]}) == text
    assert len(config_sha256(text)) == 64
    assert run_id(text) == config_sha256(text)[:16]
    with pytest.raises(ValueError):
        canonical_json({"x": float("nan")})


# --- round trip ---------------------------------------------------------------------------------

floats = st.floats(allow_nan=True, allow_infinity=True, width=64)
text = st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\x00"), max_size=40)
member = st.from_regex(r"[A-Za-z_][A-Za-z0-9_]{0,8}", fullmatch=True)


@st.composite
def run_results(draw: st.DrawFn) -> RunResult:
    T = draw(st.integers(1, 6))

    def arr(*shape: int) -> np.ndarray:
        return draw(hnp.arrays(np.float64, (T, *shape), elements=floats))

    failed = draw(st.booleans())
    extras = draw(
        st.dictionaries(
            member,
            st.one_of(
                hnp.arrays(np.float64, st.tuples(st.just(T), st.integers(1, 3)), elements=floats),
                hnp.arrays(np.int32, (T,)),
            ),
            max_size=2,
        )
    )
    return RunResult(
        name=draw(text),
        estimator=draw(st.sampled_from(["ubf", "win", "kf"])),
        cost=draw(st.sampled_from(["stcf", "incf"])),
        seed=draw(st.integers(-(2**63), 2**63 - 1)),
        config_yaml=draw(text),
        plant=ROBOT,
        t=arr(),
        w=arr(3),
        x=arr(6),
        y=arr(3),
        x_hat=arr(6),
        x_lo=arr(6),
        x_hi=arr(6),
        u=arr(4),
        A=arr(6, 6),
        B=arr(6, 4),
        cost_J=arr(),
        timing={p: arr() for p in TIMING_PARTS},
        events_empty=draw(hnp.arrays(np.int64, (T,))),
        extras=extras,
        status="failed" if failed else "complete",
        error=draw(text) if failed else "",
        steps=draw(st.integers(0, T)),
        started_utc=draw(text),
        finished_utc=draw(text),
        wall_s=draw(floats),
    )


metric_values = st.one_of(
    floats,
    st.integers(-(2**63), 2**63 - 1),
    hnp.arrays(np.float64, st.integers(1, 6), elements=floats),
)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(result=run_results(), metrics=st.dictionaries(member, metric_values, max_size=3))
def test_round_trip_is_bit_exact(result: RunResult, metrics: dict[str, Any]) -> None:
    config = make_config(seed=0)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.h5"
        rid = write_single_run(path, result, config=config, metrics=metrics)
        stored = load_run(path, rid)
    assert_results_equal(result, stored.result)
    assert stored.metrics.keys() == metrics.keys()
    for name, value in metrics.items():
        got = stored.metrics[name]
        if isinstance(value, np.ndarray):
            assert bits_equal(value, got), name
        else:
            assert type(got) is type(value), name
            assert bits_equal(value, got), name
    assert stored.config == config
    assert stored.run_id == rid == run_id(canonical_json(config))
    assert stored.config_sha256 == config_sha256(canonical_json(config))


def test_round_trip_of_an_empty_failed_run(tmp_path: Path) -> None:
    """T = 0 (a run that failed before its first step) stores and loads."""
    result = make_result(T=0, status="failed", steps=0, error="boom\x00 \udcff")
    rid = write_single_run(tmp_path / "r.h5", result, config=make_config(), metrics={})
    stored = load_run(tmp_path / "r.h5", rid).result
    assert stored.n_steps == 0 and stored.x.shape == (0, 6) and stored.A.shape == (0, 6, 6)
    assert stored.error == "boom\\x00 \\udcff"  # NUL and lone surrogates escaped, not lost


# --- the format of docs/archive.md -------------------------------------------------------------


def test_layout_matches_design(tmp_path: Path) -> None:
    T = 12
    result = make_result(T, seed=3, extras={"rho_hat": np.ones((T, 6))})
    metrics = {"rmse_y": np.array([1e-3, 2e-3, 3e-3]), "empty_events": 0}
    path = tmp_path / "run.h5"
    rid = write_single_run(path, result, config=make_config(3), metrics=metrics)

    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "ubfmpc-results"
        assert f.attrs["format_version"] == 1
        assert isinstance(f.attrs["format_version"], np.integer)
        assert isinstance(f.attrs["ubfmpc_version"], str)
        assert datetime.fromisoformat(f.attrs["created_utc"]).utcoffset().total_seconds() == 0
        assert list(f["runs"]) == [rid]
        assert len(rid) == 16 and int(rid, 16) >= 0
        g = f["runs"][rid]
        for key, kind in RUN_ATTRS.items():
            assert isinstance(g.attrs[key], kind), key
        assert g.attrs["status"] == "complete"
        assert g.attrs["error"] == ""
        assert g.attrs["config_yaml"] == result.config_yaml
        assert g.attrs["config_sha256"] == config_sha256(canonical_json(make_config(3)))
        assert g.attrs["config_sha256"][:16] == rid
        assert g.attrs["seed"] == 3 and g.attrs["steps"] == T
        assert g.attrs["estimator"] == "ubf" and g.attrs["cost"] == "incf"
        commit = g.attrs["git_commit"]
        assert commit == "unknown" or (len(commit) == 40 and int(commit, 16) >= 0)
        versions = json.loads(g.attrs["versions"])
        assert {"python", "numpy", "h5py"} <= versions.keys()
        assert g.attrs["wall_s"] == 1.5
        for name, trailing in SHAPES.items():
            d = g[name]
            assert d.shape == (T, *trailing) and d.dtype == np.float64, name
            assert d.compression == "gzip" and d.shuffle and d.chunks is not None, name
        assert np.array_equal(g["cost"][()], result.cost_J)
        assert set(g["timing"]) == set(TIMING_PARTS)
        for part in TIMING_PARTS:
            assert g["timing"][part].shape == (T,) and g["timing"][part].dtype == np.float64
        assert g["events/empty"].shape == (T,) and g["events/empty"].dtype.kind == "i"
        assert np.array_equal(g["metrics/rmse_y"][()], metrics["rmse_y"])
        assert g["metrics/empty_events"][()] == 0
        assert np.array_equal(g["extras/rho_hat"][()], np.ones((T, 6)))


def test_table1_is_a_compound_dataset(tmp_path: Path) -> None:
    path = tmp_path / "sweep.h5"
    rows = [
        dict(estimator=e, cost=c, output=k, mean=1e-3, std=1e-4, n=5, paper=p)
        for e in ("ubf", "win")
        for c in ("incf", "stcf")
        for k, p in ((1, 1.01e-3), (2, 0.94e-3), (3, float("nan")))
    ]
    with Archive(path, "a") as a:
        a.write_table("table1", rows, attrs={"metric": "rmse_y", "unit": "m, rad"})
        a.write_table("table1", rows[:2])  # replaces
        a.write_table("table1", rows, attrs={"metric": "rmse_y"})
    with h5py.File(path, "r") as f:
        data = f["tables/table1"][()]
        assert data.dtype == TABLE1_DTYPE and data.shape == (12,)
        assert data["estimator"][0] == b"ubf" and data["output"][1] == 2
        assert f["tables/table1"].attrs["metric"] == "rmse_y"
    table = archive.read_table(path)
    assert table.rows[0] == rows[0] and table.rows[1] == rows[1]
    assert np.isnan(table.rows[2]["paper"]) and table.attrs["metric"] == "rmse_y"
    with Archive(path, "a") as a, pytest.raises(ValueError, match="columns"):
        a.write_table("table1", [{"estimator": "ubf"}])


# --- multi-run archive --------------------------------------------------------------------------


def test_archive_appends_lists_and_refuses_duplicates(tmp_path: Path) -> None:
    path = tmp_path / "sweep.h5"
    ids = []
    with archive.open_archive(path) as a:
        for seed in range(3):
            ids.append(a.add_run(make_result(seed=seed), config=make_config(seed), metrics={}))
        failed = make_result(seed=9, status="failed")
        ids.append(a.add_run(failed, config=make_config(9, "win"), metrics={}))
        with pytest.raises(ArchiveError, match=r"already exists.*replace=True"):
            a.add_run(make_result(seed=0), config=make_config(0), metrics={})
        replacement = make_result(seed=0, wall_s=7.0)
        assert a.add_run(replacement, config=make_config(0), metrics={}, replace=True) == ids[0]
    infos = list_runs(path)
    assert [i.run_id for i in infos] == sorted(ids)
    assert [i.run_id for i in infos if i.failed] == [ids[3]]
    assert archive.completed_ids(path) == set(ids)
    assert archive.completed_ids(path, include_failed=False) == set(ids[:3])
    assert_results_equal(load_run(path, ids[0]).result, replacement)
    assert_results_equal(load_run(path, ids[3]).result, failed)
    assert save_run(path, make_result(seed=4), config=make_config(4), metrics={}) not in ids


def test_run_without_status_is_invisible_and_rewritten(tmp_path: Path) -> None:
    path = tmp_path / "sweep.h5"
    with Archive(path, "a") as a:
        done = a.add_run(make_result(seed=1), config=make_config(1), metrics={})
    half = run_id(canonical_json(make_config(2)))
    with h5py.File(path, "r+") as f:  # what a writer killed mid-run leaves behind
        g = f["runs"].create_group(half)
        g.create_dataset("t", data=np.zeros(3))
    assert archive.completed_ids(path) == {done}
    assert [i.run_id for i in list_runs(path)] == [done]
    with pytest.raises(ArchiveError, match=r"incomplete.*redoes it"):
        load_run(path, half)
    with pytest.raises(ArchiveError, match="no run 'ffff"):
        load_run(path, "ffffffffffffffff")
    result = make_result(seed=2)
    with Archive(path, "a") as a:
        assert a.add_run(result, config=make_config(2), metrics={"m": 1.0}) == half
        assert a.completed_ids() == {done, half}
    stored = load_run(path, half)
    assert_results_equal(stored.result, result) and stored.metrics == {"m": 1.0}


def test_torn_group_is_invisible_and_compact_recovers(tmp_path: Path) -> None:
    """A group whose object header a kill inside a flush left garbage: skipped, then dropped."""
    path = tmp_path / "sweep.h5"
    with Archive(path, "a") as a:
        done = a.add_run(make_result(seed=1), config=make_config(1), metrics={"m": 2.0})
        a.write_table("other", [{"k": "a", "v": 1.5}])
    torn = run_id(canonical_json(make_config(2)))
    with h5py.File(path, "r+") as f:
        addr = h5py.h5o.get_info(f["runs"].create_group(torn).id).addr
    with path.open("r+b") as fh:
        fh.seek(addr)
        fh.write(b"\xab" * 64)
    assert archive.completed_ids(path) == {done}
    with pytest.raises(ArchiveError, match="incomplete"):
        load_run(path, torn)
    with Archive(path, "a") as a, pytest.raises(ArchiveError, match="compact"):
        a.add_run(make_result(seed=2), config=make_config(2), metrics={})
    clean = tmp_path / "clean.h5"
    assert archive.compact(path, clean) == [done]
    with h5py.File(clean, "r") as f:
        assert list(f["runs"]) == [done] and f.attrs["format"] == "ubfmpc-results"
    assert load_run(clean, done).metrics == {"m": 2.0}
    assert archive.read_table(clean, "other").rows == [{"k": "a", "v": 1.5}]
    assert save_run(clean, make_result(seed=2), config=make_config(2), metrics={}) == torn


def test_failed_write_leaves_no_partial_group(tmp_path: Path, monkeypatch: Any) -> None:
    path = tmp_path / "sweep.h5"
    with Archive(path, "a") as a:
        a.add_run(make_result(seed=1), config=make_config(1), metrics={})
        monkeypatch.setattr(archive.store, "_commit_status", _raise)
        with pytest.raises(RuntimeError, match="disk full"):
            a.add_run(make_result(seed=2), config=make_config(2), metrics={})
        assert list(a._file["runs"]) == [run_id(canonical_json(make_config(1)))]


def _raise(*args: Any) -> None:
    raise RuntimeError("disk full")


def test_invalid_results_are_rejected_before_writing(tmp_path: Path) -> None:
    path = tmp_path / "sweep.h5"
    with Archive(path, "a") as a:
        with pytest.raises(ValueError, match=r"result\.x: expected shape \(T, 6\)"):
            a.add_run(make_result(x=np.zeros((8, 5))), config=make_config(), metrics={})
        with pytest.raises(ValueError, match="T = 8"):
            a.add_run(make_result(u=np.zeros((7, 4))), config=make_config(), metrics={})
        with pytest.raises(ValueError, match=r"result\.status"):
            a.add_run(make_result(status="running"), config=make_config(), metrics={})
        with pytest.raises(ValueError, match="config"):
            a.add_run(make_result(), config={"x": float("inf")}, metrics={})
        assert a.completed_ids() == set() and list(a._file["runs"]) == []


# --- single-run file ----------------------------------------------------------------------------


def test_single_run_write_is_atomic(tmp_path: Path, monkeypatch: Any) -> None:
    path = tmp_path / "run.h5"
    seen: list[bool] = []
    original = archive.store._commit_status

    def spy(group: Any, status: str) -> None:
        seen.append(path.exists())  # the final name must not exist while the file is written
        original(group, status)

    monkeypatch.setattr(archive.store, "_commit_status", spy)
    write_single_run(path, make_result(), config=make_config(), metrics={})
    assert seen == [False] and sorted(os.listdir(tmp_path)) == ["run.h5"]

    before = path.read_bytes()
    calls = {"n": 0}
    create = h5py.Group.create_dataset

    def failing(self: Any, *args: Any, **kw: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 5:
            raise OSError("disk full")
        return create(self, *args, **kw)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with pytest.raises(OSError, match="disk full"):
        write_single_run(path, make_result(seed=1), config=make_config(1), metrics={})
    assert sorted(os.listdir(tmp_path)) == ["run.h5"] and path.read_bytes() == before

    other = tmp_path / "new.h5"
    calls["n"] = 0
    with pytest.raises(OSError, match="disk full"):
        write_single_run(other, make_result(seed=1), config=make_config(1), metrics={})
    assert sorted(os.listdir(tmp_path)) == ["run.h5"]


# --- crash safety -------------------------------------------------------------------------------

WRITER = textwrap.dedent(
    """
    import sys
    import numpy as np
    from ubfmpc.archive import Archive
    from ubfmpc.loop import TIMING_PARTS, RunResult
    from ubfmpc.plants import PKM, PlantInfo

    ROBOT = PlantInfo.of(PKM(), "pkm4rrr")
    T = 400
    rng = np.random.default_rng(0)
    with Archive(sys.argv[1], "a") as a:
        done = a.completed_ids()
        seed = 0
        while True:
            config = {"name": "kill", "seed": seed}
            seed += 1
            r = lambda *s: rng.standard_normal((T, *s))
            result = RunResult(
                name="kill", estimator="ubf", cost="stcf", seed=seed, config_yaml="x: 1\\n",
                plant=ROBOT,
                t=np.arange(T) * 0.01, w=r(3), x=r(6), y=r(3), x_hat=r(6), x_lo=r(6),
                x_hi=r(6), u=r(4), A=r(6, 6), B=r(6, 4), cost_J=r(),
                timing={p: r() for p in TIMING_PARTS}, events_empty=np.zeros(T, int),
                extras={"rho_hat": r(6)}, steps=T,
            )
            rid = a.add_run(result, config=config, metrics={"rmse_y": r()[:3]}, replace=True)
            print(rid, flush=True)
    """
)


@pytest.mark.slow
def test_sigkill_leaves_a_readable_archive(tmp_path: Path) -> None:
    path = tmp_path / "sweep.h5"
    acknowledged: set[str] = set()
    for delay in (0.0, 0.013, 0.029, 0.047):  # land the kill at different points of a run
        proc = subprocess.Popen(
            [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True
        )
        assert proc.stdout is not None
        for _ in range(3):
            line = proc.stdout.readline()
            assert line, "the writer died before writing three runs"
            acknowledged.add(line.strip())
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        rest, _ = proc.communicate()
        acknowledged.update(rest.split())
        assert proc.returncode == -signal.SIGKILL

        infos = list_runs(path)
        listed = {i.run_id for i in infos}
        assert acknowledged <= listed  # every run the writer reported as written survived
        with Archive(path) as a:
            for rid in listed:
                stored = a.load_run(rid)
                assert stored.result.status == "complete" and stored.result.x.shape == (400, 6)


# --- reader errors ------------------------------------------------------------------------------


def test_reader_errors_name_file_problem_and_way_out(tmp_path: Path) -> None:
    missing = tmp_path / "nope.h5"
    with pytest.raises(ArchiveError, match=r"nope\.h5: no such file"):
        list_runs(missing)

    junk = tmp_path / "junk.h5"
    junk.write_bytes(b"this is not hdf5\n" * 100)
    with pytest.raises(ArchiveError, match=r"junk\.h5: not an HDF5 file"):
        load_run(junk, "0" * 16)
    with pytest.raises(ArchiveError, match="not an HDF5 file"):
        Archive(junk, "a")  # never overwritten by a writer either

    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["data"] = np.arange(3)
    with pytest.raises(ArchiveError, match=r"foreign\.h5: an HDF5 file of another program"):
        list_runs(foreign)
    with h5py.File(foreign, "a") as f:
        f.attrs["format"] = "something-else"
    with pytest.raises(ArchiveError, match="format = 'something-else'"):
        Archive(foreign, "a")

    good = tmp_path / "good.h5"
    rid = write_single_run(good, make_result(T=20), config=make_config(), metrics={})
    newer = tmp_path / "newer.h5"
    shutil.copy(good, newer)
    with h5py.File(newer, "a") as f:
        f.attrs["format_version"] = 2
    with pytest.raises(
        ArchiveError, match=r"newer ubfmpc \(format_version 2 > 1\); upgrade ubfmpc"
    ):
        load_run(newer, rid)

    truncated = tmp_path / "truncated.h5"
    data = good.read_bytes()
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(ArchiveError, match=r"truncated\.h5: truncated HDF5 file.*copy it again"):
        load_run(truncated, rid)

    with Archive(good) as a, pytest.raises(ArchiveError, match="read-only"):
        a.add_run(make_result(), config=make_config(), metrics={})


def test_a_table_write_is_all_or_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Regression: a disk that filled while `report` wrote /tables/table1 left a torn table
    (and, with libhdf5's own failure, an archive nobody could report). A table is now written
    under a staging name and renamed over the old one: a failure leaves the previous table,
    and no write starts without room for it."""
    path = tmp_path / "t.h5"
    rows = [{"estimator": "ubf", "cost": "incf", "output": 1, "mean": 1.0, "std": 0.1, "n": 2,
             "paper": 1.01}]  # fmt: skip
    with Archive(path, "a") as a:
        a.write_table("table1", rows)
    real = h5py.Group.create_dataset

    def failing(self, name, *args, **kwargs):
        if name.startswith(".table1"):
            raise OSError(28, "No space left on device")
        return real(self, name, *args, **kwargs)

    monkeypatch.setattr(h5py.Group, "create_dataset", failing)
    with Archive(path, "a") as a, pytest.raises(OSError, match="No space"):
        a.write_table("table1", [{**rows[0], "mean": 2.0}])
    monkeypatch.undo()
    assert archive.read_table(path).rows[0]["mean"] == 1.0  # the previous table, whole
    from ubfmpc.archive import store

    nearly_full = os.statvfs_result((4096, 4096, 100, 10, 10, 0, 0, 0, 0, 255))  # 40 KiB free
    monkeypatch.setattr(store.os, "statvfs", lambda d: nearly_full)
    with Archive(path, "a") as a, pytest.raises(OSError, match="KiB free"):
        a.write_table("table1", [{**rows[0], "mean": 3.0}])
    monkeypatch.undo()
    assert archive.read_table(path).rows[0]["mean"] == 1.0
    with h5py.File(path) as f:
        assert list(f["tables"]) == ["table1"]  # no staging dataset left behind


def test_a_killed_writers_temporary_file_is_removed_by_the_next_run(tmp_path: Path) -> None:
    """Regression: a SIGKILL during `run`'s write left `.NAME.h5.tmp-PID` for good."""
    from ubfmpc.atomic import remove_stale_temporaries

    path = tmp_path / "r.h5"
    dead = subprocess.Popen(["true"])
    dead.wait()
    stale = tmp_path / f".r.h5.tmp-{dead.pid}"
    stale.write_bytes(b"half a run")
    alive = tmp_path / f".r.h5.tmp-{os.getpid()}"  # a live writer's file stays
    alive.write_bytes(b"being written")
    assert remove_stale_temporaries(path) == [stale]
    assert not stale.exists() and alive.exists()


@pytest.mark.parametrize(
    ("damage", "reason"),
    [
        (lambda g: _replace(g, "metrics/rmse_y", np.zeros(5)), "metric rmse_y has shape (5,)"),
        (lambda g: _replace(g, "metrics/empty_events", np.array([b"x"])), "not a number"),
        (lambda g: g.attrs.__setitem__("seed", 1.5), "seed is"),
        (lambda g: g.attrs.__setitem__("seed", "7"), "seed is"),
    ],
)
def test_a_damaged_run_is_listed_as_damaged_with_its_reason(tmp_path: Path, damage, reason) -> None:
    path = tmp_path / "d.h5"
    with Archive(path, "a") as a:
        good = a.add_run(make_result(seed=1), config=make_config(1), metrics=make_metrics())
        bad = a.add_run(make_result(seed=2), config=make_config(2), metrics=make_metrics())
    with h5py.File(path, "a") as f:
        damage(f[f"runs/{bad}"])
    runs = {r.run_id: r for r in archive.list_runs(path)}
    assert runs[good].status == "complete"
    assert runs[bad].status == "damaged" and reason in runs[bad].error


def test_reshaped_trajectories_make_a_run_unloadable_not_wrong(tmp_path: Path) -> None:
    path = tmp_path / "d.h5"
    with Archive(path, "a") as a:
        rid = a.add_run(make_result(), config=make_config(), metrics=make_metrics())
    with h5py.File(path, "a") as f:
        _replace(f[f"runs/{rid}"], "x", np.zeros((10, 5)))
    with pytest.raises(ArchiveError, match=r"damaged \(x has shape \(10, 5\)"):
        archive.load_run(path, rid)


def make_metrics() -> dict[str, Any]:
    return {"rmse_y": np.ones(3), "empty_events": 0}


def _replace(group, name: str, value) -> None:
    del group[name]
    group.create_dataset(name, data=value)
