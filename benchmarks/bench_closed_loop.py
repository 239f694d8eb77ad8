"""The whole closed-loop step, from ``RunResult.timing`` of real runs (not a test).

``run_experiment`` times each step's four parts (model update, controller, plant, estimator)
with ``time.perf_counter``. For a run of Experiment I (configs/exp1.yaml, InCF) with a given
estimator this reports

- ``step_median_s``: the median over k of the sum of the four parts (the figure the real-time
  targets refer to), and the median of each part;
- ``step_mean_s``: the mean of the same sums (above the median when the machine preempts);
- ``wall_per_step_s``: ``RunResult.wall_s / steps`` — everything ``run_experiment`` does,
  including set-up, recording and the checks between the timed parts;
- ``real_time_factor``: ``Ts / step_median_s``.

The last step (k = T−1: model and controller only) is left out of the medians.
"""

from __future__ import annotations

import numpy as np

from bench_harness import EXP1, load
from ubfmpc.experiment import run_experiment
from ubfmpc.loop import TIMING_PARTS

CASES = {"ubf_incf": ("ubf", "incf"), "win_incf": ("win", "incf")}


def closed_loop_figures(result: object, Ts: float) -> dict[str, float]:
    """The step figures of one finished ``RunResult``."""
    steps = int(result.steps)  # type: ignore[attr-defined]
    timing = result.timing  # type: ignore[attr-defined]
    n = max(min(steps, int(result.n_steps) - 1), 1)  # type: ignore[attr-defined]
    parts = {p: np.asarray(timing[p][:n]) for p in TIMING_PARTS}
    total = sum(parts.values())
    med = float(np.median(total))
    out = {f"{p}_median_s": float(np.median(v)) for p, v in parts.items()}
    out.update(
        step_median_s=med,
        step_mean_s=float(np.mean(total)),
        step_p99_s=float(np.percentile(total, 99)),
        wall_per_step_s=float(result.wall_s) / n,  # type: ignore[attr-defined]
        real_time_factor=Ts / med if med > 0 else float("inf"),
        steps=float(steps),
        wall_s=float(result.wall_s),  # type: ignore[attr-defined]
    )
    return out


def run(overrides: tuple[str, ...] = (), cases: dict[str, tuple[str, str]] | None = None):
    """``{case: figures}`` for UBF & InCF and WIN & InCF on Experiment I."""
    out: dict[str, dict[str, float]] = {}
    for name, (kind, cost) in (cases or CASES).items():
        cfg = load(EXP1, (f"estimator.kind={kind}", f"controller.cost={cost}", *overrides))
        res = run_experiment(cfg)
        if res.status != "complete":
            raise RuntimeError(f"{name}: the run failed: {res.error}")
        out[name] = closed_loop_figures(res, cfg.sampling_period)
    return out


def threads_under_load(horizon: int = 40, loaders: int = 2) -> dict[str, float]:
    """The controller's median step (condensed QR at N = ``horizon``, UBF & InCF, Exp. I)
    with the run's own single-threaded BLAS against two BLAS threads (what a user gets with
    ``OPENBLAS_NUM_THREADS=2``), while ``loaders`` busy processes load the cores — a 2-job
    sweep's neighbours."""
    import os
    import subprocess
    import sys

    from threadpoolctl import threadpool_limits

    cfg = load(EXP1, (f"controller.horizon={horizon}", "controller.solver=qr"))
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(loaders)]
    try:
        one = run_experiment(cfg)
        os.environ["OPENBLAS_NUM_THREADS"] = "2"  # the user's setting: the run leaves it alone
        try:
            with threadpool_limits(limits=2, user_api="blas"):
                two = run_experiment(cfg)
        finally:
            del os.environ["OPENBLAS_NUM_THREADS"]
    finally:
        for p in busy:
            p.kill()
            p.wait()
    med = {k: float(np.median(r.timing["controller"][: r.steps - 1])) for k, r in
           (("one", one), ("two", two))}  # fmt: skip
    return {"one_thread_s": med["one"], "two_threads_s": med["two"],
            "ratio": med["one"] / med["two"]}  # fmt: skip


if __name__ == "__main__":
    for name, fig in run().items():
        print(name, {k: round(v, 6) for k, v in fig.items()})
