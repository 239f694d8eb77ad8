"""Per-step time of the estimators on recorded PKM data (not a test).

The data are a real closed-loop run (configs/exp1.yaml, UBF & InCF; see
``bench_harness.record_closed_loop``): step k feeds ``u_k``, the discrete model ``A_k, B_k`` the
MPC used and ``y_{k+1}``, exactly what ``run_experiment`` hands its estimator, with the config's
ρ, r and prior. The sequence is replayed from the start (``initial()``) whenever it runs out, so
one sample in K (K ≈ 1200) includes a reset and the WIN samples include its short growing-window
phase; the median is insensitive to both.

Run: ``.venv/bin/python benchmarks/bench_estimators.py``; :func:`run` returns the timings.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from bench_harness import Recording, Timing, median_time, record_closed_loop
from ubfmpc.config import estimator_settings
from ubfmpc.estimators import make_estimator

CASES: dict[str, tuple[str, dict[str, object]]] = {
    "ubf_paper": ("ubf", {"ubf_update": "paper"}),
    "ubf_joint": ("ubf", {"ubf_update": "joint"}),
    "win_m20": ("win", {"win_window": 20}),
    "kf": ("kf", {}),
}


@dataclass(frozen=True)
class EstimatorBench:
    """The step timing of one estimator on the replay and its empty/infeasible events."""

    timing: Timing
    events: int


def time_case(
    rec: Recording, kind: str, overrides: dict[str, object], reps: int, warmup: int
) -> EstimatorBench:
    """Median step time of one estimator on the replayed recording, and its event count."""
    settings = replace(estimator_settings(rec.cfg), **overrides)  # type: ignore[arg-type]
    est = make_estimator(kind, settings)
    K = rec.steps
    u, A, B, y = rec.u, rec.A, rec.B, rec.y_next
    events = [0]

    def step(i: int) -> object:
        k = (i + warmup) % K
        if k == 0:
            est.initial()
        e = est.step(u[k], A[k], B[k], y[k])
        events[0] += e.events
        return e

    est.initial()
    timing = median_time(step, reps, warmup)
    return EstimatorBench(timing, events[0])


def run(
    rec: Recording | None = None, reps: int = 2000, warmup: int = 100, reps_win: int | None = None
) -> dict[str, EstimatorBench]:
    """Timing and events of every case of :data:`CASES`; ``reps_win`` for the (slow) WIN case."""
    rec = rec if rec is not None else record_closed_loop()
    out: dict[str, EstimatorBench] = {}
    for name, (kind, kw) in CASES.items():
        n = reps_win if (kind == "win" and reps_win is not None) else reps
        out[name] = time_case(rec, kind, kw, n, min(warmup, n))
    return out


def main() -> None:
    for name, r in run().items():
        tm = r.timing
        print(
            f"{name:<10} median {tm.median_us:9.1f} µs  p90 {tm.p90_s * 1e6:9.1f} µs  "
            f"events {r.events}"
        )


if __name__ == "__main__":
    main()
