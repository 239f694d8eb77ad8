"""Smoke tests of the ``make bench`` harness on tiny repetition counts.

These check that the helpers run and produce well-formed records — never how fast anything is
(speed targets are printed by ``benchmarks/bench.py``, not asserted).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import bench
import bench_closed_loop
import bench_estimators
import bench_model
import bench_mpc
from bench_harness import median_time, record_closed_loop

# A short Experiment I: two turning points, so the recording run takes a fraction of a second.
SHORT = (
    "reference.points=[[0, 0, 0], [0.02, 0.01, 0.02]]",
    "reference.segment_time=0.3",
    "reference.lead_in=0.05",
    "reference.tail=0.05",
    "reference.dwell=0.0",
)


@pytest.fixture(scope="module")
def rec():
    return record_closed_loop(overrides=SHORT)


def test_median_time_counts_calls_and_orders_percentiles() -> None:
    calls: list[int] = []
    t = median_time(calls.append, reps=5, warmup=2)
    assert calls == [-2, -1, 0, 1, 2, 3, 4]  # warm-up indices are negative
    assert t.reps == 5
    assert 0 <= t.p10_s <= t.median_s <= t.p90_s
    with pytest.raises(ValueError):
        median_time(calls.append, reps=0)


def test_recording_is_consistent(rec) -> None:
    K = rec.steps
    assert K > 10
    assert rec.A.shape == (K, 6, 6) and rec.B.shape == (K, 6, 4)
    assert rec.u.shape == (K, 4) and rec.y_next.shape == (K, 3)
    assert rec.W.shape == (K, rec.cfg.controller.horizon, 3)


def test_component_benchmarks_run_on_tiny_counts(rec) -> None:
    model = bench_model.run(rec, reps=3, warmup=1)
    assert set(model) == {"model_update", "linear_like", "zoh", "rk4_plant_step"}
    mpc = bench_mpc.run(rec, reps=3, reps_osqp=3, warmup=1)
    assert mpc.checks["solutions_agree"]  # the three solvers answer the same problem
    assert set(mpc.ratios) >= {"mpc_over_osqp_loop", "mpc_fixed_over_osqp_q_only"}
    est = bench_estimators.run(rec, reps=3, warmup=1, reps_win=2)
    assert set(est) == set(bench_estimators.CASES)
    assert all(v.timing.reps >= 2 for v in est.values())


def test_closed_loop_figures_from_a_run_result(rec) -> None:
    fig = bench_closed_loop.closed_loop_figures(rec.result, rec.Ts)
    assert fig["steps"] == rec.result.n_steps
    assert 0 < fig["step_median_s"] < float("inf")
    assert 0 < fig["real_time_factor"] < float("inf")


def test_table_verdicts_and_outputs(tmp_path: Path) -> None:
    figures = {"mpc_step_s": 40e-6, "est_ubf_paper_s": 25e-6, "loop_ubf_incf_rtf": 50.0}
    rows = {r["key"]: r for r in bench.table_rows(figures)}
    assert rows["mpc_step_s"]["verdict"] == "PASS"
    assert rows["est_ubf_paper_s"]["verdict"] == "MISS"
    assert rows["loop_ubf_incf_rtf"]["verdict"] == "PASS"  # a ≥ target
    assert rows["model_update_s"]["verdict"] == "not run"
    assert rows["mpc_step_s"]["value"] == "40.00 µs"
    results = {
        "started_utc": "2026-01-01T00:00:00+00:00",
        "reps": bench.QUICK.__dict__,
        "machine": {k: "?" for k in ("cpu", "cores", "os", "python", "numpy", "scipy", "numba")}
        | {"osqp": "?", "highspy": "?", "blas": {"blas": "openblas"}},
        "sections": {"x": {"load_before": (1.0, 1, 1), "load_after": (2.0, 1, 1)}},
        "figures": figures,
    }
    j, md = tmp_path / "bench.json", tmp_path / "benchmarks.md"
    bench.write_outputs(results, j, md)
    assert json.loads(j.read_text())["figures"] == figures
    text = md.read_text()
    assert text.startswith("# Benchmarks")
    assert "| MPC step (prediction + QR solve) | 40.00 µs | ≤ 60.00 µs | PASS |" in text
    assert "1.00 … 2.00" in text
    assert bench.main(["--render", str(j), "--md", str(md)]) == 0  # re-render, no measuring
    assert md.read_text() == text


@pytest.mark.slow
def test_help_startup_subprocess() -> None:
    import bench_cli

    t = bench_cli.help_startup(reps=1, warmup=0)
    assert t.median_s > 0
