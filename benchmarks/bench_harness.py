"""The one timing harness every benchmark uses, the machine record, and the PKM data they replay.

* :func:`median_time` — median (and p90) wall time of ``fn(i)`` over ``reps`` calls after
  ``warmup`` calls, each call timed on its own with ``time.perf_counter_ns``. Every figure of
  ``make bench`` comes from it, in-process kernels and subprocesses alike.
* :func:`machine_info` — CPU model, cores, Python/numpy/scipy/numba/OSQP/HiGHS versions, BLAS.
* :func:`record_closed_loop` — a real closed-loop run (``run_experiment`` on a config) whose
  recorded ``A_k, B_k, u_k, y_k, x̂_k`` and reference previews the component benchmarks replay,
  so that the MPC and the estimators see the PKM problem at the paper's settings, not a toy.

Not a test; ``tests/test_bench.py`` runs these helpers on tiny repetition counts.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXP1 = ROOT / "configs" / "exp1.yaml"


@dataclass(frozen=True)
class Timing:
    """Statistics of one timed call, in seconds: median, 10th and 90th percentile, and reps."""

    median_s: float
    p10_s: float
    p90_s: float
    reps: int

    @property
    def median_us(self) -> float:
        """The median in µs."""
        return self.median_s * 1e6

    def as_dict(self) -> dict[str, float | int]:
        """JSON-ready record."""
        return {
            "median_s": self.median_s,
            "p10_s": self.p10_s,
            "p90_s": self.p90_s,
            "reps": self.reps,
        }


def median_time(fn: Callable[[int], object], reps: int, warmup: int = 0) -> Timing:
    """Time ``fn(i)`` for i = 0 … reps−1 after ``warmup`` untimed calls ``fn(−warmup … −1)``.

    Each call is timed on its own with ``time.perf_counter_ns``; the median is robust to the
    occasional preemption on a shared machine. ``fn`` receives the call index so it can walk
    through recorded data (negative indices during the warm-up).
    """
    if reps < 1:
        raise ValueError(f"reps must be ≥ 1, got {reps}")
    for i in range(-warmup, 0):
        fn(i)
    ns = np.empty(reps)
    clock = time.perf_counter_ns
    for i in range(reps):
        t0 = clock()
        fn(i)
        ns[i] = clock() - t0
    s = ns * 1e-9
    return Timing(
        median_s=float(np.median(s)),
        p10_s=float(np.percentile(s, 10)),
        p90_s=float(np.percentile(s, 90)),
        reps=reps,
    )


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_info() -> dict[str, object]:
    """The machine and the numerical stack the figures were measured on."""
    import highspy
    import numba
    import osqp
    import scipy

    blas: dict[str, object] = {}
    try:
        config: Any = np.show_config(mode="dicts")
        deps: dict[str, dict[str, str]] = config["Build Dependencies"]
        blas = {k: deps[k].get("name", "") + " " + deps[k].get("version", "") for k in deps}
        blas["openblas configuration"] = deps["blas"].get("openblas configuration", "")
    except (KeyError, TypeError, AttributeError):
        pass
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "machine": platform.machine(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "osqp": getattr(osqp, "__version__", "?"),
        "highspy": _version("highspy", highspy),
        "blas": blas,
        "blas_threads_env": {
            k: os.environ[k]
            for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
            if k in os.environ
        },
    }


def _version(dist: str, module: object) -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(dist)
    except PackageNotFoundError:
        return str(getattr(module, "__version__", "?"))


def load_average() -> tuple[float, float, float]:
    """The 1, 5 and 15 minute load averages (0 where the OS has none)."""
    try:
        return os.getloadavg()
    except OSError:
        return (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Recording:
    """One recorded closed-loop run to replay, steps k = 0 … K−1 (K = T − 1).

    ``A[k], B[k]`` (the discrete model step k's MPC used), ``u[k]``, ``y_next[k] = y_{k+1}``,
    ``x_hat[k]``, ``W[k]`` (the preview w_{k+1…k+N}), the true state ``x[k]``, and the settings.
    """

    config_path: Path
    Ts: float
    A: np.ndarray  # (K, 6, 6)
    B: np.ndarray  # (K, 6, 4)
    u: np.ndarray  # (K, 4)
    y_next: np.ndarray  # (K, 3)
    x_hat: np.ndarray  # (K, 6)
    x: np.ndarray  # (K, 6)
    W: np.ndarray  # (K, N, 3)
    cfg: object  # the validated ubfmpc.config.Config
    result: object  # the RunResult

    @property
    def steps(self) -> int:
        """K, the number of replayable steps."""
        return int(self.A.shape[0])


def load(config_path: Path = EXP1, overrides: tuple[str, ...] = ()):
    """The validated config of ``config_path`` with ``--set``-style overrides."""
    from ubfmpc.config import load_config

    return load_config(config_path, list(overrides))


def record_closed_loop(config_path: Path = EXP1, overrides: tuple[str, ...] = ()) -> Recording:
    """Run ``run_experiment`` on the config; keep what a replay needs (:class:`Recording`)."""
    from ubfmpc.config import reference_of
    from ubfmpc.experiment import run_experiment

    cfg = load(config_path, overrides)
    res = run_experiment(cfg)
    if res.status != "complete":
        raise RuntimeError(f"the recording run failed: {res.error}")
    ref = reference_of(cfg)
    N = cfg.controller.horizon
    K = res.n_steps - 1
    W = np.stack([ref.preview(k, N) for k in range(K)])
    return Recording(
        config_path=config_path,
        Ts=cfg.sampling_period,
        A=res.A[:K].copy(),
        B=res.B[:K].copy(),
        u=res.u[:K].copy(),
        y_next=res.y[1 : K + 1].copy(),
        x_hat=res.x_hat[:K].copy(),
        x=res.x[:K].copy(),
        W=W,
        cfg=cfg,
        result=res,
    )
