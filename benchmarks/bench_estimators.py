"""Per-step time of the estimators on a robot-like problem (not a test).

6 states, 3 outputs, 4 inputs: A = [[I, Ts I], [0, I]] + a small perturbation (a new one each
step, as the closed loop's state-dependent model), Ts = 0.01, ρ = 1e-6, r = 1e-3, C = [I₃ 0].
Each estimator is run on the same simulated data; after a warm-up the median of many steps,
timed one by one with ``time.perf_counter_ns``, is reported.

Run: ``.venv/bin/python benchmarks/bench_estimators.py``; ``run()`` returns the numbers.
"""

from __future__ import annotations

import time

import numpy as np

from ubfmpc.estimators import EstimatorSettings, make_estimator

TARGETS_US = {"ubf paper": 20.0, "ubf joint": 1000.0, "win M=20": 3000.0, "kf": None}
CASES = {
    "ubf paper": ("ubf", {"ubf_update": "paper"}),
    "ubf joint": ("ubf", {"ubf_update": "joint"}),
    "win M=20": ("win", {"win_window": 20}),
    "kf": ("kf", {}),
}


def robot_like_data(steps: int, seed: int = 0, Ts: float = 0.01):
    """Settings kwargs and a list of (u_prev, A, B, y) for the 6/3/4 problem."""
    rng = np.random.default_rng(seed)
    n, ny, nu = 6, 3, 4
    eye = np.eye(3)
    A0 = np.block([[eye, Ts * eye], [0 * eye, eye]])
    B0 = np.vstack((np.zeros((3, nu)), Ts * rng.normal(size=(3, nu))))
    rho, r = np.full(n, 1e-6), np.full(ny, 1e-3)
    hw = np.r_[np.full(3, 1e-3), np.full(3, 1e-6)]
    base = {"rho": rho, "r": r, "prior_lo": -hw, "prior_hi": hw, "C": np.eye(ny, n)}
    x = rng.uniform(-hw, hw)
    data = []
    for k in range(steps):
        A = A0 + 1e-6 * rng.normal(size=(n, n))
        B = B0 * (1 + 1e-3 * rng.normal(size=B0.shape))
        u = 0.1 * np.sin(0.05 * k + np.arange(nu))
        x = A @ x + B @ u + rng.uniform(-rho, rho)
        data.append((u, A, B, x[:ny] + rng.uniform(-r, r)))
    return base, data


def time_case(kind: str, kw: dict, steps: int, warmup: int) -> dict[str, float]:
    base, data = robot_like_data(steps + warmup)
    est = make_estimator(kind, EstimatorSettings(**base, **kw))
    est.initial()
    times = np.empty(steps)
    events = 0
    for i, d in enumerate(data):
        t0 = time.perf_counter_ns()
        e = est.step(*d)
        t1 = time.perf_counter_ns()
        events += e.events
        if i >= warmup:
            times[i - warmup] = (t1 - t0) / 1e3
    return {
        "median_us": float(np.median(times)),
        "p90_us": float(np.percentile(times, 90)),
        "events": float(events),
    }


def run(steps: int = 2000, warmup: int = 200) -> dict[str, dict[str, float]]:
    """Median/p90 per-step time [µs] and event count of every case; also prints a table."""
    results = {name: time_case(kind, kw, steps, warmup) for name, (kind, kw) in CASES.items()}
    print(f"{'estimator':<12}{'median µs':>12}{'p90 µs':>10}{'target µs':>11}{'events':>8}  ok")
    for name, res in results.items():
        target = TARGETS_US[name]
        ok = "—" if target is None else ("yes" if res["median_us"] <= target else "NO")
        tgt = "—" if target is None else f"{target:.0f}"
        print(
            f"{name:<12}{res['median_us']:>12.1f}{res['p90_us']:>10.1f}{tgt:>11}"
            f"{res['events']:>8.0f}  {ok}"
        )
    return results


if __name__ == "__main__":
    run()
