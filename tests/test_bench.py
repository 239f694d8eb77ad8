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
import bench_constrained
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


def test_constrained_benchmark_runs_and_its_solvers_agree(rec, monkeypatch) -> None:
    monkeypatch.setattr(bench_constrained, "HORIZONS", (10, 40))
    monkeypatch.setattr(bench_constrained, "BLOCKS", 1)
    monkeypatch.setattr(bench_constrained, "BLOCK", 3)
    monkeypatch.setattr(bench_constrained, "passes", lambda N: 1)
    r = bench_constrained.run(rec)
    for case in bench_constrained.CASES:
        for N in (10, 40):
            keys = {key.format(N=N) for _, key, _ in bench_constrained.matrix(case)}
            assert keys <= set(r.figures), keys - set(r.figures)
            peers = ("riccati", "daqp", "osqp", "clarabel")
            off = {n: r.figures[f"cmpc_{case}_{n}_n{N}_diff"] for n in peers}
            # the same problem: both paths and DAQP alone answer it (the corridor in DAQP's
            # soft form to O(1/KAPPA)); OSQP converges on the hard box. On this short run the
            # corridor cannot be kept and the ℓ1 optimum is flat: costs agree to 1e-11, moves
            # to ≈ 4e-5
            tol = 1e-7 if case == "box" else 1e-4
            assert off["riccati"] < tol and off["daqp"] < tol
            if case == "box":
                assert off["osqp"] < 1e-6
            assert off["clarabel"] < 1e-2
        assert r.figures[f"cmpc_{case}_torque_n10"] > 0  # the box binds at some step
        assert r.figures[f"ratio_cmpc_{case}_riccati_n40_over_n10"] > 0
    row_keys = {row["key"] for row in bench_constrained.ROWS if "n80" not in row["key"]}
    assert {k for k in row_keys if "n20" not in k} <= set(r.figures)


def test_constrained_rows_judge_the_solver_auto_picks() -> None:
    rows = {r.key: r for r in bench.ROWS if r.section == "mpc constrained"}
    for N in bench_constrained.HORIZONS:
        auto = bench_constrained._auto(N)
        other = next(s for s in bench_constrained.SOLVERS if s != auto)
        assert rows[f"ratio_cmpc_corridor_{auto}_daqp_n{N}"].target == (2.0 if N == 10 else 1.0)
        assert rows[f"ratio_cmpc_corridor_{other}_daqp_n{N}"].target is None
    assert rows["ratio_cmpc_corridor_riccati_n40_over_n10"].target == 6.0
    # the step times are shown; what is judged is their ratio to baselines of the same run
    riccati = [r for r in bench.ROWS if r.key.startswith("mpc_riccati_n")]
    assert len(riccati) == len(bench_mpc.HORIZONS) and all(r.op is None for r in riccati)
    ratios = {r.key: r for r in bench.ROWS if r.key.startswith("ratio_riccati_daqp_n")}
    assert all(ratios[f"ratio_riccati_daqp_n{N}"].op == "<=" for N in bench_mpc.DAQP_TARGETS)


def test_constrained_tables_in_the_markdown(tmp_path: Path) -> None:
    figures = {"cmpc_corridor_qr_n10_s": 350e-6, "cmpc_corridor_torque_n10": 0.5,
               "ratio_cmpc_corridor_qr_daqp_n10": 4.5}  # fmt: skip
    tables = bench.constrained_tables(figures)
    assert set(tables) == set(bench_constrained.CASES)
    first = tables["corridor"][0]
    assert first[1:] == ["350.0 µs", "—", "—", "—"]  # one column per horizon
    shares = next(row for row in tables["corridor"] if row[0].startswith("steps with the torque"))
    assert shares[1] == "50 %"
    rows = {r["key"]: r for r in bench.table_rows(figures)}
    assert rows["ratio_cmpc_corridor_qr_daqp_n10"]["verdict"] == "MISS"  # 4.5 > 2
    text = "\n".join(bench.constrained_markdown({"figures": figures}))
    assert "| figure | N = 10 | N = 20 | N = 40 | N = 80 |" in text
    assert "| qr: condensed QP, DAQP on R₁ | 350.0 µs | — | — | — |" in text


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
