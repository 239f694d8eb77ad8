"""Per-step time of the estimators on recorded PKM data (not a test).

The data are a real closed-loop run (configs/exp1.yaml, UBF & InCF; see
``bench_harness.record_closed_loop``): step k feeds ``u_k``, the discrete model ``A_k, B_k`` the
MPC used and ``y_{k+1}``, exactly what ``run_experiment`` hands its estimator, with the config's
ρ, r and prior. The sequence is replayed from the start (``initial()``) whenever it runs out, so
one sample in K (K ≈ 1200) includes a reset and the WIN samples include its short growing-window
phase; the median is insensitive to both.

WIN scaling (:func:`run_win_scaling`): the WIN step for each LP solver (``solver``) at the
window lengths ``WIN_WINDOWS``, on the same replay; per solver the growth factor
median(M = 80) / median(M = 5) (target ≤ 16 = 80/5: no worse than linear) and per M the ratio
dual / HiGHS measured in the same run. Target: the dual solver ≤ 1 ms per step at M = 20.

Run: ``.venv/bin/python benchmarks/bench_estimators.py``; :func:`run` returns the timings.
"""

from __future__ import annotations

from dataclasses import dataclass

from bench_harness import Recording, Timing, median_time, record_closed_loop
from ubfmpc.config import estimator_settings
from ubfmpc.estimators import ESTIMATORS, WINOptions, make_estimator
from ubfmpc.options import choices

#: The LP solvers of WIN.
WIN_SOLVERS = choices(WINOptions, "solver")

CASES: dict[str, tuple[str, dict[str, object]]] = {  # kind, its options
    "ubf_paper": ("ubf", {"update": "paper"}),
    "ubf_joint": ("ubf", {"update": "joint"}),
    "win_m20": ("win", {"window": 20}),
    "kf": ("kf", {}),
}


WIN_WINDOWS = (5, 10, 20, 40, 80)
WIN_TARGET_S = 1e-3
"""The dual solver's target at M = 20, seconds per step."""
WIN_GROWTH_TARGET = WIN_WINDOWS[-1] / WIN_WINDOWS[0]
"""median(M = 80) / median(M = 5) of a step cost linear in M."""


@dataclass(frozen=True)
class EstimatorBench:
    """The step timing of one estimator on the replay and its empty/infeasible events."""

    timing: Timing
    events: int


def time_case(
    rec: Recording, kind: str, options: dict[str, object], reps: int, warmup: int
) -> EstimatorBench:
    """Median step time of one estimator (its ``options``) on the replayed recording, and its
    event count."""
    est = make_estimator(kind, estimator_settings(rec.cfg), ESTIMATORS[kind].Options(**options))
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


@dataclass(frozen=True)
class WinScaling:
    """WIN's median step time and events per solver and window length M (seconds)."""

    median_s: dict[str, dict[int, float]]
    events: dict[str, dict[int, int]]

    @property
    def growth(self) -> dict[str, float]:
        """Per solver: median at the largest M / median at the smallest."""
        return {sv: per[max(per)] / per[min(per)] for sv, per in self.median_s.items()}

    @property
    def dual_over_highs(self) -> dict[int, float]:
        """Per M: the dual solver's median / HiGHS's, measured in the same run."""
        return {M: t / self.median_s["highs"][M] for M, t in self.median_s["dual"].items()}

    def as_dict(self) -> dict[str, object]:
        """JSON-ready record."""
        return {
            "median_s": self.median_s,
            "events": self.events,
            "growth": self.growth,
            "dual_over_highs": self.dual_over_highs,
        }


def run_win_scaling(
    rec: Recording, reps: int, warmup: int, windows: tuple[int, ...] = WIN_WINDOWS
) -> WinScaling:
    """WIN for every solver of ``WIN_SOLVERS`` at every window length of ``windows``."""
    med: dict[str, dict[int, float]] = {}
    events: dict[str, dict[int, int]] = {}
    for solver in WIN_SOLVERS:
        med[solver], events[solver] = {}, {}
        for M in windows:
            b = time_case(rec, "win", {"window": M, "solver": solver}, reps, warmup)
            med[solver][M] = b.timing.median_s
            events[solver][M] = b.events
    return WinScaling(med, events)


def main() -> None:
    rec = record_closed_loop()
    for name, r in run(rec).items():
        tm = r.timing
        print(
            f"{name:<10} median {tm.median_us:9.1f} µs  p90 {tm.p90_s * 1e6:9.1f} µs  "
            f"events {r.events}"
        )
    sc = run_win_scaling(rec, reps=200, warmup=max(WIN_WINDOWS) + 20)  # past the window fill
    med, growth, ratio = sc.median_s, sc.growth, sc.dual_over_highs
    for solver in WIN_SOLVERS:
        for M, t in med[solver].items():
            line = f"win {solver:<5} M = {M:<3} median {t * 1e6:9.1f} µs"
            if solver == "dual":
                line += f"  dual/highs {ratio[M]:.2f}"
                line += f"  (target ≤ {WIN_TARGET_S * 1e6:.0f} µs)" if M == 20 else ""
            print(line)
        g = growth[solver]
        print(f"win {solver:<5} growth M = 5 → 80: {g:.1f}× (target ≤ {WIN_GROWTH_TARGET:.0f}×)")


if __name__ == "__main__":
    main()
