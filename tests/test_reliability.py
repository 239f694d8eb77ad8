"""Bad input, numerical faults, interruptions and output trouble never cost a user results.

Every test drives the real commands: typer's CliRunner where speed matters (the property tests),
real `ubfmpc` processes (``python -m ubfmpc.cli``) where signals, locks and exit codes matter.
"""

from __future__ import annotations

import contextlib
import errno
import os
import random
import re
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from helpers import (
    EXP2,
    SHORT,
    finished_while_writing,
    only_archive,
    sets,
    signal_group,
    start,
    ubfmpc,
    wait_for_text,
)
from ubfmpc.archive import Archive, list_runs, load_run, write_single_run
from ubfmpc.cli import app
from ubfmpc.config import load_config, reference_of, resolved_dict
from ubfmpc.experiment import run_experiment
from ubfmpc.loop import RunResult
from ubfmpc.metrics import compute_metrics

runner = CliRunner()
BASE: dict[str, Any] = yaml.safe_load(EXP2.read_text())
PROPERTY = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# =============================================================================== bad configs
def _flow(value: Any) -> str:
    """``value`` as a one-line YAML flow value (``.nan``, ``.inf`` as YAML spells them)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=10**6)
    return text.removesuffix("\n").removesuffix("\n...").strip()


def _label(path: list[str | int]) -> str:
    """The key as error messages spell it: ``reference.points[2]``."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else p)
    return out


POSITIVE = [
    ["sampling_period"],
    ["reference", "segment_time"],
    *(["plant", "params", k] for k in ("b", "r_p", "l1", "l2", "m1", "m2", "mp", "N_g")),
]
NON_NEGATIVE = [["reference", k] for k in ("dwell", "lead_in", "tail", "hold")] + [
    ["plant", "params", "J_m"],
    ["plant", "params", "b_v"],
]
INTEGERS = [
    ["controller", "horizon"],
    ["plant", "integrator", "substeps"],
    ["estimator", "win", "window"],
    ["seed"],
]
#: vector fields: path → (length, elements must be > 0, a scalar is allowed)
VECTORS: dict[tuple[str, ...], tuple[int, bool, bool]] = {
    ("estimator", "rho"): (6, True, False),
    ("estimator", "r"): (3, True, False),
    ("estimator", "prior_halfwidth"): (6, True, False),
    ("plant", "x0"): (6, False, False),
    ("plant", "process_noise"): (6, True, False),
    ("sensor", "noise_bound"): (3, False, False),
    ("controller", "q_yw"): (3, False, True),
    ("controller", "q_dy"): (3, False, True),
    ("controller", "q_u"): (4, False, True),
    ("controller", "u_max"): (4, True, True),
}
ENUMS = [
    ["estimator", "kind"],
    ["controller", "cost"],
    ["model", "discretization"],
    ["estimator", "ubf", "update"],
    ["estimator", "ubf", "on_empty"],
    ["plant", "integrator", "method"],
]
SECTIONS = [
    [],
    ["plant"],
    ["plant", "params"],
    ["reference"],
    ["estimator"],
    ["estimator", "ubf"],
    ["controller"],
    ["sensor"],
    ["model"],
]
SCHEMA_WORDS = {
    "name",
    "seed",
    "plant",
    "params",
    "x0",
    "sensor",
    "reference",
    "points",
    "model",
    "estimator",
    "controller",
    "win",
    "ubf",
    "kind",
    "rho",
    "r",
    "b",
    "hold",
}

finite = st.floats(-1e3, 1e3, allow_nan=False)
non_finite = st.sampled_from([float("nan"), float("inf"), float("-inf")])
wrong_type = st.sampled_from(["abc", {"a": 1}, "1 m", [[1.0]]])


@st.composite
def breakage(draw: st.DrawFn) -> tuple[list[str | int], Any, str]:
    """One broken key: (path, value, the key the error must name)."""
    kind = draw(
        st.sampled_from(
            [
                "type",
                "nan",
                "bound",
                "length",
                "unknown",
                "enum",
                "reach",
                "singular",
                "stop_at",
                "x0",
            ]
        )
    )
    if kind == "type":
        path: list[str | int] = list(
            draw(
                st.sampled_from(
                    POSITIVE + NON_NEGATIVE + INTEGERS + [list(k) for k in VECTORS] + [["name"]]
                )
            )
        )
        value = draw(st.sampled_from([{"a": 1}, ""]) if path == ["name"] else wrong_type)
        if path in INTEGERS:
            value = draw(st.sampled_from(["abc", {"a": 1}, 1.5, [1]]))
        return path, value, _label(path)
    if kind == "nan":
        if draw(st.booleans()):
            path = list(draw(st.sampled_from(POSITIVE + NON_NEGATIVE + INTEGERS)))
            return path, draw(non_finite), _label(path)
        key = draw(st.sampled_from(sorted(VECTORS)))
        n = VECTORS[key][0]
        vec: list[float] = [1e-3] * n
        vec[draw(st.integers(0, n - 1))] = draw(non_finite)
        return list(key), vec, _label(list(key))
    if kind == "bound":
        choice = draw(st.integers(0, 2))
        if choice == 0:
            path = list(draw(st.sampled_from(POSITIVE + INTEGERS[:3])))
            return path, draw(st.sampled_from([0, 0.0, -1, -1e-9, -5.5])), _label(path)
        if choice == 1:
            path = list(draw(st.sampled_from([*NON_NEGATIVE, ["seed"]])))
            return path, draw(st.sampled_from([-1, -1e-3, -100])), _label(path)
        key = draw(
            st.sampled_from(
                [k for k, (_, pos, _) in VECTORS.items() if pos] + [("sensor", "noise_bound")]
            )
        )
        n = VECTORS[key][0]
        vec = [1e-3] * n
        vec[draw(st.integers(0, n - 1))] = draw(st.sampled_from([0.0, -1e-3, -2.0]))
        if key == ("sensor", "noise_bound"):
            vec = [abs(v) for v in vec]
            vec[0] = -1e-3
        return list(key), vec, _label(list(key))
    if kind == "length":
        if draw(st.booleans()):
            i = draw(st.integers(0, 5))
            n = draw(st.sampled_from([0, 1, 2, 4, 5]))
            return ["reference", "points", i], [0.0] * n, f"reference.points[{i}]"
        key = draw(st.sampled_from(sorted(VECTORS)))
        n, _, scalar = VECTORS[key]
        wrong = draw(st.integers(0, 8).filter(lambda m: m != n and not (scalar and m == 0)))
        return list(key), [1.0] * wrong, _label(list(key))
    if kind == "unknown":
        section = list(draw(st.sampled_from(SECTIONS)))
        word = draw(st.from_regex(r"[a-z][a-z_]{2,10}", fullmatch=True))
        node = BASE
        for part in section:
            node = node[part]
        word = word if word not in node and word not in SCHEMA_WORDS else f"{word}_x"
        return [*section, word], draw(st.sampled_from([1, "x", [1, 2]])), _label([*section, word])
    if kind == "enum":
        path = list(draw(st.sampled_from(ENUMS)))
        return path, draw(st.sampled_from(["pf", "UBF", "rk45", "", "1"])), _label(path)
    if kind in ("reach", "singular"):
        i = draw(st.integers(1, 5))
        if kind == "singular":
            point = [-0.1242, -0.1242, 0.0]
        else:
            x = draw(st.floats(0.45, 5.0)) * draw(st.sampled_from([-1, 1]))
            point = [x, draw(st.floats(-0.05, 0.05)), draw(st.floats(-0.1, 0.1))]
        return ["reference", "points", i], point, f"reference.points[{i}]"
    if kind == "stop_at":
        return (
            ["reference", "stop_at"],
            draw(st.sampled_from([0, -1, 6, 7, 100])),
            "reference.stop_at",
        )
    x = draw(st.floats(0.45, 3.0)) * draw(st.sampled_from([-1, 1]))
    return ["plant", "x0"], [x, 0, 0, 0, 0, 0], "plant.x0"


def _set_path(data: Any, path: list[str | int], value: Any) -> None:
    node = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value


def _command(which: str, cfg: Path, out: Path) -> list[str]:
    if which == "validate":
        return ["validate", str(cfg)]
    if which == "run":
        return ["run", str(cfg), "--out", str(out)]
    return [
        "sweep",
        str(cfg),
        "--estimators",
        "ubf",
        "--costs",
        "incf",
        "--seeds",
        "0",
        "--out",
        str(out / "sweep.h5"),
    ]


def _assert_refused(result: Any, out: Path, key: str | None) -> list[str]:
    """Status 2, only one-line ``error:`` messages (naming ``key``), no traceback, no files."""
    assert result.exit_code == 2, (result.exit_code, result.output, result.exception)
    assert result.exception is None or isinstance(result.exception, SystemExit)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert lines and all(line.startswith("error: ") for line in lines), lines
    assert "Traceback" not in result.output
    if key is not None:
        assert any(f": {key}: " in line for line in lines), (key, lines)
    assert list(out.iterdir()) == [], "a refused command wrote files"
    return lines


@contextlib.contextmanager
def _scratch() -> Iterator[Path]:
    with tempfile.TemporaryDirectory() as d:
        (Path(d) / "out").mkdir()
        yield Path(d)


@PROPERTY
@given(
    broken=breakage(),
    how=st.sampled_from(["file", "set"]),
    which=st.sampled_from(["validate", "run", "sweep"]),
)
def test_a_broken_config_is_refused_with_one_line_naming_the_key(
    broken: tuple[list[str | int], Any, str], how: str, which: str
) -> None:
    path, value, key = broken
    # a sweep sets these three itself (--estimators, --costs, --seeds): not broken there
    assume(
        which != "sweep" or path not in (["estimator", "kind"], ["controller", "cost"], ["seed"])
    )
    with _scratch() as d:
        out = d / "out"
        if how == "file":
            data = yaml.safe_load(yaml.safe_dump(BASE))
            _set_path(data, path, value)
            cfg = d / "c.yaml"
            cfg.write_text(yaml.safe_dump(data))
            args = _command(which, cfg, out)
        else:
            dotted = ".".join(str(p) for p in path)
            args = [*_command(which, EXP2, out), "--set", f"{dotted}={_flow(value)}"]
        lines = _assert_refused(runner.invoke(app, args), out, key)
        assert len(lines) == 1, lines  # one broken key, one problem, one line
        if which == "validate":
            assert runner.invoke(app, args).stdout == ""


@PROPERTY
@given(
    content=st.one_of(
        st.sampled_from(
            [
                b"",
                b"   \n",
                b"# only a comment\n",
                b"- 1\n- 2\n",
                b"a: [1, 2\n",
                b"\xff\xfe\x00\x81",
                b"\x89HDF\r\n\x1a\n\x00\x00",
                b"42",
                b"~",
            ]
        ),
        st.binary(max_size=64),
        st.text(max_size=40).map(lambda s: s.encode("utf-8")),
    ),
    which=st.sampled_from(["validate", "run", "sweep"]),
)
def test_an_empty_or_non_yaml_file_is_refused(content: bytes, which: str) -> None:
    with _scratch() as d:
        cfg = d / "c.yaml"
        cfg.write_bytes(content)
        result = runner.invoke(app, _command(which, cfg, d / "out"))
        lines = _assert_refused(result, d / "out", None)
        assert all(str(cfg) in line for line in lines), lines


@PROPERTY
@given(
    data=st.fixed_dictionaries(
        {},
        optional={
            "configs": st.one_of(st.integers(), st.lists(st.integers()), st.just("exp2.yaml")),
            "estimators": st.one_of(
                st.integers(), st.just("ubf"), st.lists(st.integers(), min_size=1)
            ),
            "costs": st.one_of(st.just(["pid"]), st.just({"a": 1}), st.just([])),
            "seeds": st.one_of(
                st.just("x:y"), st.just([-1]), st.just({"a": 1}), st.just([1.5]), st.just(True)
            ),
            "grid": st.one_of(
                st.just({"controller.horizon": [0]}),
                st.just([1]),
                st.just({"controller.horizon": 5}),
            ),
            "set": st.one_of(st.just(5), st.just(["controller.horizon"]), st.just([{"a": 1}])),
            "out": st.one_of(st.just(5), st.just([1])),
            "colour": st.just(1),
        },
    )
    .filter(bool)  # at least one broken key
    .map(lambda d: {"configs": ["exp2.yaml"], **d}),
)
def test_a_broken_sweep_file_is_refused(data: dict[str, Any]) -> None:
    with _scratch() as d:
        shutil.copy(EXP2, d / "exp2.yaml")
        sweep = d / "sweep.yaml"
        sweep.write_text(yaml.safe_dump(data))
        result = runner.invoke(app, ["sweep", str(sweep), "--out", str(d / "out" / "s.h5")])
        _assert_refused(result, d / "out", None)


@pytest.mark.parametrize(
    ("command", "override", "key"),
    [
        ("validate", "estimator.rho=[1, 1, 1, 1, 1]", "estimator.rho"),
        ("run", "sampling_period=-0.01", "sampling_period"),
        ("sweep", "reference.points.2=[0.9, 0, 0]", "reference.points[2]"),
    ],
)
def test_real_processes_refuse_broken_configs(
    tmp_path: Path, command: str, override: str, key: str
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    args = [*_command(command, EXP2, out), "--set", override]
    proc = subprocess.run(ubfmpc(*args), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: ") and f": {key}: " in lines[0], lines
    assert list(out.iterdir()) == []


# =============================================================================== numerical faults
def _run(*overrides: str) -> RunResult:
    return run_experiment(load_config(EXP2, [*SHORT, *overrides]))


def _assert_failed(result: RunResult, stage: str, reason: str) -> None:
    """A failed run that says at which step, in which part of the loop and why."""
    assert result.status == "failed", result.error
    match = re.match(r"step (\d+): ([^:]+): (\w+): (.+)", result.error)
    assert match, result.error
    k = int(match.group(1))
    assert result.steps == k + 1  # samples 0 … k recorded
    assert match.group(2) == stage, result.error
    assert reason in result.error, result.error
    assert np.all(np.isfinite(result.x[: k + 1])) and np.all(np.isnan(result.x[k + 2 :]))
    if stage == "the estimator":  # the measurement it failed on is kept
        assert np.all(np.isfinite(result.x[k + 1])) and np.all(np.isfinite(result.y[k + 1]))


def test_the_plant_leaving_the_workspace_fails_the_run() -> None:
    # velocity kicks of up to 0.5 m/s per step: the robot is thrown out of its workspace
    result = _run("plant.process_noise=[1e-9, 1e-9, 1e-9, 0.5, 0.5, 0.5]")
    _assert_failed(result, "the plant", "KinematicsError")
    assert 0 < result.steps < result.n_steps - 1


def test_a_singular_pose_of_the_plant_fails_the_run() -> None:
    result = _run("plant.x0=[0, 0, 0, 5, 0, 0]")  # starts at 5 m/s towards the edge
    _assert_failed(result, "the plant", "singular")


def test_an_estimate_outside_the_workspace_fails_the_run() -> None:
    # WIN fits the bounds to data 300× noisier than the model says: its estimate wanders off
    result = _run("sensor.noise_bound=[0.3, 0.3, 0.3]", "estimator.kind=win")
    _assert_failed(result, "the model update at the estimate", "KinematicsError")


def test_a_diverging_but_finite_plant_is_stopped_by_the_guard(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from ubfmpc.plants.pkm4rrr import PKM

    real_step = PKM.step

    def exploding(robot: Any, x: np.ndarray, u: np.ndarray, Ts: float, n: int) -> np.ndarray:
        x_next = real_step(robot, x, u, Ts, n)
        return x_next * [1, 1, 1, 1e4, 1, 1] if x[0] > 1e-3 else x_next  # pose stays in place

    monkeypatch.setattr(PKM, "step", exploding)
    result = _run()
    _assert_failed(result, "the plant", "diverged")
    assert "state_bound" in result.error and np.all(np.isfinite(result.x[: result.steps]))


def test_a_failing_ubf_lp_fails_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    import ubfmpc.estimators.ubf as ubf

    def broken(*args: Any) -> float:
        raise RuntimeError("inflation LP failed: HiGHS time limit reached")

    monkeypatch.setattr(ubf, "min_inflation", broken)
    result = _run("estimator.r=[1e-9, 1e-9, 1e-9]")  # empty intersections → the inflation LP
    _assert_failed(result, "the estimator", "inflation LP failed")


def test_a_tiny_rho_with_on_empty_raise_fails_the_run() -> None:
    result = _run(
        "estimator.rho=[1e-12, 1e-12, 1e-12, 1e-12, 1e-12, 1e-12]",
        "estimator.r=[1e-9, 1e-9, 1e-9]",
        "estimator.ubf.on_empty=raise",
    )
    _assert_failed(result, "the estimator", "EmptyIntersectionError")


def test_a_non_finite_mpc_solution_fails_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    import ubfmpc.mpc as mpc

    real = mpc.MPC.solve
    calls = {"n": 0}

    def nan_at_step_5(self: Any, *args: Any) -> Any:
        calls["n"] += 1
        sol = real(self, *args)
        return mpc.MPCSolution(u=sol.u * np.nan, U=sol.U, J=sol.J) if calls["n"] == 6 else sol

    monkeypatch.setattr(mpc.MPC, "solve", nan_at_step_5)
    result = _run()
    _assert_failed(result, "the MPC", "the control input became non-finite at step 5")
    assert result.steps == 6  # samples 0 … 5: the MPC failed at step 5


def test_a_failing_bounded_solver_fails_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    from ubfmpc.mpc import condensed_qp

    class Broken:  # a DAQP whose plans are not finite
        def setup(self, H, f, A, *args):
            self.n, self.m, self.settings = H.shape[0], A.shape[0], {}

        def update(self, **kwargs):
            pass

        def solve(self):
            return np.full(self.n, np.nan), 0.0, 1, {"iterations": 1, "lam": np.zeros(self.m)}

    monkeypatch.setattr(condensed_qp.daqp, "Model", Broken)
    # the bound is active, so the condensed QP runs (solver: qr; auto would take the Riccati)
    result = _run("controller.u_max=1e-3", "controller.solver=qr")
    _assert_failed(result, "the MPC", "non-finite")


def test_a_failing_interior_point_fails_the_run(monkeypatch: pytest.MonkeyPatch) -> None:
    from ubfmpc.mpc import stagewise_qp

    def broken(self, A, B, x_hat, W, u_prev, lo, hi, rows=None, U0=None, max_iter=100, mats=None):
        shape = (self.N, self.rows.m)
        return stagewise_qp.StagewiseResult(np.full(self.N * self.nu, np.nan), np.nan,
                                            np.zeros(shape), np.zeros(shape, bool), "optimal",
                                            1, 0.0)  # fmt: skip

    monkeypatch.setattr(stagewise_qp.StagewiseQP, "solve", broken)
    result = _run("controller.u_max=1e-3")  # input boxes alone: auto takes the interior point
    assert result.mpc_solver == "riccati"
    _assert_failed(result, "the MPC", "non-finite")


def test_cli_run_of_a_faulty_config_archives_the_failure(tmp_path: Path) -> None:
    bad = ["--set", "plant.process_noise=[1e-9, 1e-9, 1e-9, 0.5, 0.5, 0.5]"]
    result = runner.invoke(app, ["run", str(EXP2), "--out", str(tmp_path), *sets(SHORT), *bad])
    assert result.exit_code == 1, result.output
    assert "the run failed at step" in result.stderr and "the plant" in result.stderr
    (info,) = list_runs(only_archive(tmp_path))
    assert info.failed and re.match(r"step \d+: the plant: KinematicsError", info.error)
    assert len(list(tmp_path.glob("*.png"))) == 5  # figures of a failed run show what happened


def test_a_sweep_archives_faulty_runs_and_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every kind of fault in one sweep: each is archived as failed, the others complete."""
    import ubfmpc.mpc as mpc
    from ubfmpc.sweep import SweepSpec, expand, run_sweep

    real = mpc.MPC.solve

    def nan_for_horizon_7(self: Any, *args: Any) -> Any:
        sol = real(self, *args)
        return mpc.MPCSolution(u=sol.u * np.nan, U=sol.U, J=sol.J) if self.N == 7 else sol

    monkeypatch.setattr(mpc.MPC, "solve", nan_for_horizon_7)
    faults = [
        ["plant.process_noise=[1e-9, 1e-9, 1e-9, 0.5, 0.5, 0.5]"],
        ["plant.x0=[0, 0, 0, 5, 0, 0]"],
        ["estimator.r=[1e-9, 1e-9, 1e-9]", "estimator.ubf.on_empty=raise"],
        ["controller.horizon=7"],
        [],  # a good run between the faulty ones
    ]
    tasks = [
        t
        for extra in faults
        for t in expand(
            SweepSpec(
                configs=[EXP2],
                estimators=["ubf"],
                costs=["stcf"],
                seeds=[0],
                overrides=[*SHORT, *extra],
            )
        )
    ]
    summary = run_sweep(tasks, tmp_path / "s.h5")
    assert len(summary.failed) == 4 and len(summary.completed) == 1
    runs = {r.run_id: r for r in list_runs(tmp_path / "s.h5")}
    assert len(runs) == 5
    errors = sorted(runs[t.run_id].error.split(": ")[1] for t, _ in summary.failed)
    assert errors == ["the MPC", "the estimator", "the plant", "the plant"]


# =============================================================================== interruptions
def _no_traceback(text: str) -> None:
    assert "Traceback" not in text and "KeyboardInterrupt" not in text, text


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_run_writes_nothing(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "out"
    out.mkdir()
    cmd = ubfmpc("run", str(EXP2), "--out", str(out), *sets(["reference.hold=1000"]))
    proc = start(cmd, tmp_path / "err.txt")
    try:
        wait_for_text(tmp_path / "err.txt", "running exp2", proc)  # 100 000 steps: minutes
        signal_group(proc, signum)  # Ctrl-C in a terminal signals the whole group
        rc = proc.wait(timeout=60)
    finally:
        signal_group(proc, signal.SIGKILL)
    err = (tmp_path / "err.txt").read_text()
    assert rc == 128 + signum, err
    assert "nothing was written" in err and err.count("interrupted") == 1, err
    _no_traceback(err)
    assert list(out.iterdir()) == []


GRID = ["--estimators", "ubf", "--seeds", "0:15"]  # × stcf, incf: 30 runs of ≈ 0.2 s
N_GRID = 30
LONGER = ["reference.hold=1.0", "reference.segment_time=1.0"]


def _sweep_cmd(out: Path, jobs: int) -> list[str]:
    return ubfmpc("sweep", str(EXP2), *GRID, "--out", str(out), "--jobs", str(jobs), *sets(LONGER))


def _check_archive(out: Path) -> set[str]:
    """Every listed run loads, is complete, and appears once; returns the run ids."""
    infos = list_runs(out)
    ids = [i.run_id for i in infos]
    assert len(ids) == len(set(ids))
    assert len({(i.cost, i.seed) for i in infos}) == len(infos)  # no grid point twice
    for info in infos:
        stored = load_run(out, info.run_id)
        r = stored.result
        assert r.status == "complete" and r.steps == r.n_steps, (info.run_id, r.status, r.error)
        assert np.all(np.isfinite(stored.result.x))
    return set(ids)


@pytest.mark.slow
def test_a_sweep_killed_again_and_again_keeps_its_runs_and_resumes(tmp_path: Path) -> None:
    out = tmp_path / "sweep.h5"
    rng = random.Random(20200707)
    kills = [signal.SIGKILL, signal.SIGTERM, signal.SIGINT, signal.SIGINT, signal.SIGKILL]
    rng.shuffle(kills)
    done: set[str] = set()
    for i, signum in enumerate(kills):
        log = tmp_path / f"err{i}.txt"
        proc = start(_sweep_cmd(out, jobs=1 + i % 2), log)
        try:
            wait_for_text(log, "to run", proc)  # the archive is locked and open
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=rng.uniform(0.2, 1.5))
            signal_group(proc, signum)
            rc = proc.wait(timeout=60)
        finally:
            signal_group(proc, signal.SIGKILL)
        err = log.read_text()
        now = _check_archive(out)
        assert done <= now  # nothing finished is ever lost
        if rc == 0:  # finished before the signal came
            assert len(now) == N_GRID
        elif signum == signal.SIGKILL:
            assert rc == -signal.SIGKILL
        else:
            assert rc == 128 + signum, err
            _no_traceback(err)
            match = re.search(
                r"interrupted(?: \(SIGTERM\))? after (\d+) of (\d+) runs; rerun the "
                r"same command to resume",
                err,
            )
            assert match, err
            assert len(now) == len(done) + int(match.group(1))
            assert int(match.group(2)) == N_GRID - len(done)
            assert not out.with_name("sweep.h5.lock").exists()
        done = now
    final = subprocess.run(_sweep_cmd(out, jobs=2), capture_output=True, text=True, timeout=300)
    assert final.returncode == 0, final.stderr
    _no_traceback(final.stderr)
    assert (
        f"{N_GRID} runs — {len(done)} already done, {N_GRID - len(done)} computed, 0 failed"
        in final.stderr
    )
    assert len(_check_archive(out)) == N_GRID
    assert not out.with_name("sweep.h5.lock").exists()


@pytest.mark.slow
def test_a_second_sweep_is_refused_and_a_stale_lock_is_taken_over(tmp_path: Path) -> None:
    out = tmp_path / "sweep.h5"
    log = tmp_path / "err.txt"

    # a first sweep long enough (≈ 60 runs) to still be writing while the checks run, even on
    # a loaded machine; the rerun below computes only what it left
    def many(jobs: int) -> list[str]:
        return ubfmpc("sweep", str(EXP2), "--estimators", "ubf", "--seeds", "0:30",
                      "--out", str(out), "--jobs", str(jobs), *sets(LONGER))  # fmt: skip

    first = start(many(1), log)
    try:
        wait_for_text(log, "to run", first)
        second = subprocess.run(many(1), capture_output=True, text=True, timeout=120)
        assert second.returncode == 2
        assert f"being written by another ubfmpc sweep (pid {first.pid})" in second.stderr
        _no_traceback(second.stderr)
        # the archive is locked by libhdf5 while the sweep writes: readers are told so
        show = runner.invoke(app, ["show", str(out)])
        assert show.exit_code == 2 and "locked by another process" in show.stderr
        assert finished_while_writing(out) < 60  # polling past the lock still works
        signal_group(first, signal.SIGKILL)  # a power cut: the lock file stays behind
        first.wait(timeout=60)
    finally:
        signal_group(first, signal.SIGKILL)
    assert out.with_name("sweep.h5.lock").exists()
    kept = _check_archive(out)
    rerun = subprocess.run(many(2), capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{len(kept)} already done, {60 - len(kept)} computed" in rerun.stderr
    assert not out.with_name("sweep.h5.lock").exists()


# =============================================================================== bad archive files
@pytest.fixture(scope="module")
def archive_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A one-run archive written as `ubfmpc run` writes it."""
    cfg = load_config(EXP2, SHORT)
    result = run_experiment(cfg)
    metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    path = tmp_path_factory.mktemp("archive") / "run.h5"
    write_single_run(path, result, config=resolved_dict(cfg), metrics=metrics)
    return path


BAD_FILES = {
    "missing": "no such file",
    "text": "not an HDF5 file",
    "foreign": "an HDF5 file of another program",
    "truncated": "truncated HDF5 file",
    "newer": "written by a newer ubfmpc (format_version 2 > 1)",
}


def _bad_file(kind: str, good: Path, path: Path) -> Path:
    if kind == "text":
        path.write_text("run,rmse\n1,0.001\n")
    elif kind == "foreign":
        with h5py.File(path, "w") as f:
            f["data"] = np.arange(3)
            f.attrs["format"] = "someone-else"
    elif kind == "truncated":  # a copy cut short, as by a full disk or a broken transfer
        path.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif kind == "newer":
        shutil.copy(good, path)
        with h5py.File(path, "a") as f:
            f.attrs["format_version"] = np.int64(2)
    return path


@pytest.mark.parametrize("command", ["show", "report"])
@pytest.mark.parametrize("kind", sorted(BAD_FILES))
def test_show_and_report_refuse_bad_files(
    tmp_path: Path, archive_file: Path, command: str, kind: str
) -> None:
    path = _bad_file(kind, archive_file, tmp_path / "x.h5")
    before = sorted(tmp_path.iterdir())
    args = [command, str(path)] + (["--out", str(tmp_path / "rep")] if command == "report" else [])
    result = runner.invoke(app, args)
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.exit_code == 2, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert len(lines) == 1 and lines[0].startswith("error: ") and str(path) in lines[0], lines
    assert BAD_FILES[kind] in lines[0], lines
    assert sorted(tmp_path.iterdir()) == before  # no report directory, no files


def test_report_of_a_truncated_archive_in_a_real_process(
    tmp_path: Path, archive_file: Path
) -> None:
    path = _bad_file("truncated", archive_file, tmp_path / "cut.h5")
    proc = subprocess.run(ubfmpc("report", str(path)), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "truncated HDF5 file" in proc.stderr and str(path) in proc.stderr
    _no_traceback(proc.stderr + proc.stdout)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.h5"]


# =============================================================================== output trouble
@contextlib.contextmanager
def _mounted(path: Path, options: str) -> Iterator[Path]:
    """A tmpfs at ``path`` (root only; skips the test where mounting is impossible)."""
    path.mkdir(exist_ok=True)
    if shutil.which("mount") is None or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    done = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


@pytest.fixture
def read_only_dir(tmp_path: Path) -> Iterator[Path]:
    """A directory nobody may write to: chmod for a normal user, a read-only mount for root."""
    path = tmp_path / "ro"
    if os.geteuid() != 0:
        path.mkdir()
        path.chmod(0o555)
        yield path
        path.chmod(0o755)
        return
    with _mounted(path, "ro,size=64k") as mounted:
        yield mounted


def _enospc_for(suffix: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Make ``os.replace`` and ``os.link`` onto a file ending in ``suffix`` (the publishing
    steps of atomic writes) fail as on a full disk."""
    for name in ("replace", "link"):
        real = getattr(os, name)

        def fail(src: Any, dst: Any, *args: Any, real: Any = real, **kwargs: Any) -> None:
            if str(dst).endswith(suffix):
                raise OSError(errno.ENOSPC, "No space left on device", str(dst))
            real(src, dst, *args, **kwargs)

        monkeypatch.setattr(os, name, fail)


def _run_args(out: Path) -> list[str]:
    return ["run", str(EXP2), "--out", str(out), *sets(SHORT)]


@pytest.mark.parametrize("sub", ["", "new/dir"])
def test_run_into_a_read_only_directory_is_refused(read_only_dir: Path, sub: str) -> None:
    result = runner.invoke(app, _run_args(read_only_dir / sub))  # `new/dir`: cannot be created
    assert result.exit_code == 2 and "is not writable" in result.stderr, result.output
    assert list(read_only_dir.iterdir()) == []


def test_sweep_into_a_read_only_directory_is_refused(read_only_dir: Path) -> None:
    result = runner.invoke(
        app,
        [
            "sweep",
            str(EXP2),
            "--estimators",
            "ubf",
            "--seeds",
            "0",
            "--out",
            str(read_only_dir / "s.h5"),
            *sets(SHORT),
        ],
    )
    assert result.exit_code == 2 and "is not writable" in result.stderr, result.output
    assert result.exception is None or isinstance(result.exception, SystemExit)
    assert list(read_only_dir.iterdir()) == []


def test_run_with_a_full_disk_for_the_archive_writes_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _enospc_for(".h5", monkeypatch)
    result = runner.invoke(app, _run_args(tmp_path))
    assert result.exit_code == 2, result.output
    assert "No space left on device" in result.stderr and "nothing was written" in result.stderr
    assert list(tmp_path.iterdir()) == []  # the temporary archive is gone too


def test_run_with_a_full_disk_for_the_figures_keeps_the_archive(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    _enospc_for("-estimate.png", monkeypatch)
    result = runner.invoke(app, _run_args(tmp_path))
    assert result.exit_code == 2, result.output
    assert "could not write the figures" in result.stderr and "is complete" in result.stderr
    archive = only_archive(tmp_path)
    (info,) = list_runs(archive)
    assert info.status == "complete"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary files
    assert not (tmp_path / f"{archive.stem}-estimate.png").exists()


def test_run_on_a_really_full_disk_writes_nothing(tmp_path: Path) -> None:
    with _mounted(tmp_path / "tiny", "size=256k") as tiny:
        proc = subprocess.run(ubfmpc(*_run_args(tiny)), capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        assert "No space left on device" in proc.stderr and "nothing was written" in proc.stderr
        _no_traceback(proc.stderr)
        assert list(tiny.iterdir()) == []


def test_a_sweep_stops_at_a_full_disk_and_keeps_its_runs(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    real, calls = Archive.add_run, []

    def add_run(self: Archive, *args: Any, **kwargs: Any) -> str:
        calls.append(1)
        if len(calls) > 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *args, **kwargs)

    monkeypatch.setattr(Archive, "add_run", add_run)
    out = tmp_path / "s.h5"
    args = ["sweep", str(EXP2), "--estimators", "ubf", "--seeds", "0:3", "--out", str(out)]
    result = runner.invoke(app, [*args, *sets(SHORT)])
    assert result.exit_code == 2, result.output
    assert len(calls) == 3  # it stops at the first failed write, it does not try every run
    (line,) = [line for line in result.stderr.splitlines() if line.startswith("error:")]
    assert "No space left on device" in line and "after 2 of 6 runs" in line
    assert "rerun the same command to resume" in line
    assert len(_check_archive(out)) == 2
    assert not out.with_name("s.h5.lock").exists()


@pytest.mark.slow
def test_a_sweep_on_a_really_full_disk_stops_cleanly(tmp_path: Path) -> None:
    with _mounted(tmp_path / "tiny", "size=1500k") as tiny:
        out = tiny / "s.h5"
        cmd = ubfmpc(
            "sweep",
            str(EXP2),
            "--estimators",
            "ubf",
            "--seeds",
            "0:10",
            "--out",
            str(out),
            *sets(SHORT),
        )
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 2, proc.stderr  # not a crash of libhdf5 (negative status)
        assert "No space left on device" in proc.stderr
        assert "rerun the same command to resume" in proc.stderr
        _no_traceback(proc.stderr)
        kept = _check_archive(out)
        assert 1 <= len(kept) < 20
        assert sorted(p.name for p in tiny.iterdir()) == ["s.h5"]  # no lock, no temporary file


@pytest.fixture(scope="module")
def sweep_archive(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("sweep") / "sweep.h5"
    args = ["sweep", str(EXP2), "--seeds", "0", "--out", str(out), *sets(SHORT)]
    assert runner.invoke(app, args).exit_code == 0
    return out


def test_report_with_a_full_disk_leaves_no_partial_file(
    tmp_path: Path, sweep_archive: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    archive = tmp_path / "sweep.h5"
    shutil.copy(sweep_archive, archive)
    _enospc_for(".md", monkeypatch)
    result = runner.invoke(app, ["report", str(archive), "--out", str(tmp_path / "rep")])
    assert result.exit_code == 2, result.output
    assert "could not write the report" in result.stderr and "No space left" in result.stderr
    assert result.exception is None or isinstance(result.exception, SystemExit)
    leftovers = [p.name for p in (tmp_path / "rep").iterdir() if p.name.startswith(".")]
    assert leftovers == []  # every file is complete or absent
    assert list_runs(archive)  # the archive is still readable


# =============================================================================== determinism
def _arrays(path: Path) -> dict[str, dict[str, np.ndarray]]:
    out = {}
    with Archive(path, "r") as a:
        for rid in a.run_ids():
            r = a.load_run(rid).result
            keys = ("x", "y", "x_hat", "x_lo", "x_hi", "u", "A", "B", "cost_J")
            out[rid] = {k: getattr(r, k) for k in keys} | {
                f"extras/{k}": v for k, v in r.extras.items()
            }
    return out


@pytest.mark.slow
def test_the_sweep_command_is_bit_identical_across_executors(tmp_path: Path) -> None:
    pytest.importorskip("dask.distributed")
    grid = ["--estimators", "ubf,win", "--costs", "stcf,incf", "--seeds", "0:2", *sets(SHORT)]
    variants = {
        "jobs1": ["--jobs", "1"],
        "jobs2": ["--jobs", "2"],
        "dask": ["--jobs", "2", "--dask", "local"],
    }
    for name, extra in variants.items():
        cmd = ubfmpc("sweep", str(EXP2), *grid, *extra, "--out", str(tmp_path / f"{name}.h5"))
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, proc.stderr
    ref = _arrays(tmp_path / "jobs1.h5")
    assert len(ref) == 8
    for name in ("jobs2", "dask"):
        other = _arrays(tmp_path / f"{name}.h5")
        assert other.keys() == ref.keys()
        for rid, arrays in ref.items():
            assert arrays.keys() == other[rid].keys()
            for key, arr in arrays.items():
                assert np.array_equal(arr, other[rid][key], equal_nan=True), (name, rid, key)


def _children(pid: int) -> set[int]:
    """The live processes whose parent is ``pid`` (read from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid and fields[0] != "Z":
            out.add(int(stat.parent.name))
    return out


def _is_worker(pid: int) -> bool:
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def _alive(pid: int) -> bool:
    """``pid`` exists and is not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads /proc (Linux)")
def test_workers_die_with_a_killed_parallel_sweep(tmp_path: Path) -> None:
    """Regression: a SIGKILL of a `--jobs 2` sweep left its workers alive for good (parent pid
    1, blocked on a pipe, ≈220 MB each). They now die with the driver (a parent-death signal)."""
    cmd = ubfmpc("sweep", str(EXP2), "--seeds", "0:20", "--jobs", "2",
                 "--out", str(tmp_path / "s.h5"), *sets(SHORT))  # fmt: skip
    proc = start(cmd, tmp_path / "err.txt")
    try:
        deadline = time.monotonic() + 120
        workers: set[int] = set()
        while time.monotonic() < deadline and len(workers) < 2:
            time.sleep(0.2)
            workers = {c for c in _children(proc.pid) if _is_worker(c)}
        assert len(workers) >= 2, "the workers never started"
        time.sleep(1.0)  # let them get to work
        proc.kill()
        proc.wait(timeout=30)
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.2)
        alive = [w for w in workers if _alive(w)]
        assert alive == [], f"workers {alive} outlived their killed sweep"
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.slow
def test_a_step_of_millions_of_substeps_stops_within_a_second(tmp_path: Path) -> None:
    """Ctrl-C and SIGTERM must stop a run whatever it does: the robot's RK4 kernel integrates
    in chunks, so even one step of 2·10⁷ sub-steps is interruptible."""
    short = ["reference.points=[[0,0,0],[0.001,0,0]]", "reference.segment_time=0.02",
             "reference.lead_in=0.01", "reference.tail=0.01", "reference.dwell=0",
             "plant.integrator.substeps=20000000"]  # fmt: skip
    out = tmp_path / "out"
    out.mkdir()
    proc = start(ubfmpc("run", str(EXP2).replace("exp2", "exp1"), "--out", str(out),
                        "--no-plot", *sets(short)), tmp_path / "err.txt")  # fmt: skip
    try:
        wait_for_text(tmp_path / "err.txt", "running", proc)
        time.sleep(2.0)  # deep inside the first step's sub-steps
        assert proc.poll() is None, "the run ended before it could be interrupted"
        sent = time.monotonic()
        signal_group(proc, signal.SIGTERM)
        proc.wait(timeout=30)
        assert time.monotonic() - sent < 1.5
        assert proc.returncode == 143
    finally:
        if proc.poll() is None:
            proc.kill()
    assert list(out.iterdir()) == []


# =============================================================================== hostile classes
def _bomb(fan: int, levels: int) -> str:
    lines = [f"a0: &a0 [{', '.join(['x'] * fan)}]"]
    for i in range(1, levels):
        lines.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * fan)}]")
    return "\n".join(lines) + "\n"


@PROPERTY
@given(
    text=st.one_of(
        st.builds(_bomb, st.integers(8, 12), st.integers(6, 9)),  # ≥ 8⁶ expanded values
        st.integers(65, 400).map(lambda d: "a: " + "[" * d + "]" * d + "\n"),
        st.integers(65, 200).map(lambda d: "a: " + "{b: " * d + "1" + "}" * d + "\n"),
        st.sampled_from(["name", "seed", "sampling_period"]).flatmap(
            lambda k: st.integers(1, 5).map(lambda gap: f"{k}: 1\n" + "# x\n" * gap + f"{k}: 2\n")
        ),
    ),
    which=st.sampled_from(["validate", "run", "sweep"]),
)
def test_hostile_yaml_shapes_are_refused_in_one_line(text: str, which: str) -> None:
    with _scratch() as d:
        cfg = d / "c.yaml"
        cfg.write_text(text)
        started = time.monotonic()
        lines = _assert_refused(
            runner.invoke(app, _command(which, cfg, d / "out")), d / "out", None
        )
        assert len(lines) == 1 and len(lines[0]) < 400, lines
        assert time.monotonic() - started < 10  # cheap: nothing expanded


@PROPERTY
@given(
    name=st.one_of(
        st.text(min_size=65, max_size=120, alphabet="abc"),
        st.builds(lambda a, b: a + "/" + b, st.text("ab", min_size=1), st.text("ab", max_size=3)),
        st.sampled_from(["..", ".hidden", "-dash", "a\x00b", "a b", "ä", "", "../escaped"]),
    ),
    which=st.sampled_from(["validate", "run", "sweep"]),
)
def test_names_that_would_escape_or_break_a_file_name_are_refused(name: str, which: str) -> None:
    with _scratch() as d:
        cfg = d / "c.yaml"
        cfg.write_text(yaml.safe_dump({**yaml.safe_load(EXP2.read_text()), "name": name}))
        lines = _assert_refused(runner.invoke(app, _command(which, cfg, d / "out")), d / "out",
                                "name")  # fmt: skip
        assert len(lines) == 1


@PROPERTY
@given(
    key=st.sampled_from(
        [
            "seed",
            "controller.horizon",
            "estimator.win.window",
            "plant.integrator.substeps",
            "sampling_period",
            "reference.hold",
        ]
    ),
    value=st.one_of(
        st.booleans(),
        st.integers(0, 99).map(lambda i: f'"{i}"'),
        st.sampled_from(['"1e-3"', '"0.5"', "[1]", "{a: 1}"]),
    ),
)
def test_booleans_and_quoted_numbers_are_not_numbers(key: str, value: Any) -> None:
    with _scratch() as d:
        shown = str(value).lower() if isinstance(value, bool) else value
        args = ["validate", str(EXP2), "--set", f"{key}={shown}"]
        _assert_refused(runner.invoke(app, args), d / "out", key)


@PROPERTY
@given(
    metric=st.sampled_from(["rmse_y", "du_rms", "enclosure_rate", "empty_events"]),
    bad=st.one_of(
        st.integers(1, 9).map(lambda n: np.zeros(n + 6)),
        st.just(np.array([b"text"])),
    ),
)
def test_a_damaged_run_is_listed_and_excluded_never_dropped(
    metric: str, bad: np.ndarray, archive_file: Path
) -> None:
    with _scratch() as d:
        path = d / "a.h5"
        shutil.copy(archive_file, path)
        with h5py.File(path, "a") as f:
            rid = next(iter(f["runs"]))
            del f[f"runs/{rid}/metrics/{metric}"]
            f[f"runs/{rid}"].create_dataset(f"metrics/{metric}", data=bad)
        (run,) = list_runs(path)
        assert run.status == "damaged" and metric in run.error
        shown = runner.invoke(app, ["show", str(path)])
        assert shown.exit_code == 0 and "damaged" in shown.stdout
        rep = runner.invoke(app, ["report", str(path), "--out", str(d / "rep")])
        assert rep.exit_code == 2 and "none complete" in rep.stderr  # its one run is excluded
