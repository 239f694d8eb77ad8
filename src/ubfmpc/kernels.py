"""The numba-compiled kernels: whether the on-disk cache already holds them, and warming it.

The robot's model, the RK4 plant, the matrix exponential, the UBF's interval steps, the WIN's
dual simplex, the zonotope filter's step, the Riccati MPC and its stage-wise interior point (the
constrained steps) are compiled with ``numba.njit(cache=True)``. The first run on a machine
compiles them (≈ 50 s, 30 s of it the dual simplex); later processes load them from
``__pycache__`` beside the sources. The command line says so before a run with a cold cache,
and ``make`` warms the cache at setup (``python -m ubfmpc.kernels``), so no first run sits
silently at step 0.
"""

from __future__ import annotations

import inspect
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: What the command line says before a run whose kernels are not cached yet.
COLD_CACHE_NOTE = "compiling the numerical kernels (first run on this machine only, ≈ 50 s)"


def _kernels() -> list[Any]:
    """The kernels every robot run needs (numba dispatchers)."""
    from . import discretize
    from .estimators import ubf, win_lp, zono
    from .mpc import stagewise_qp
    from .plants import pkm4rrr

    return [
        pkm4rrr.linear_like_kernel,
        pkm4rrr.derivative_kernel,
        pkm4rrr._rk4,
        discretize._zoh,
        ubf._time_update,
        win_lp._solve_step,
        zono.zono_step,
        stagewise_qp._ipm,
    ]


def _index_file(kernel: Any) -> Path:
    """Where numba's cache keeps the index of ``kernel``: ``__pycache__/<module>.<name>-<line>.
    py<version>.nbi`` beside its source (or under ``NUMBA_CACHE_DIR``)."""
    func: Callable[..., Any] = kernel.py_func
    source = Path(inspect.getfile(func))
    line = inspect.getsourcelines(func)[1]
    tag = f"py{sys.version_info.major}{sys.version_info.minor}"
    name = f"{source.stem}.{func.__qualname__}-{line}.{tag}.nbi"
    root = os.environ.get("NUMBA_CACHE_DIR")
    if root:
        return Path(root) / name  # numba nests it further; treated as cold when absent here
    return source.parent / "__pycache__" / name


def cache_is_warm() -> bool:
    """True when every kernel of :func:`_kernels` has a cache index newer than its source."""
    for kernel in _kernels():
        index = _index_file(kernel)
        source = Path(inspect.getfile(kernel.py_func))
        if not index.is_file() or index.stat().st_mtime < source.stat().st_mtime:
            return False
    return True


def warm() -> float:
    """Compile (or load) the kernels by one short closed-loop run of each estimator and a long
    horizon (the Riccati MPC); returns the seconds it took."""
    from .config import apply_overrides, validate_config
    from .experiment import run_experiment

    started = time.perf_counter()
    short = ["reference.points=[[0,0,0],[0.01,0,0]]", "reference.segment_time=0.1",
             "reference.lead_in=0.02", "reference.tail=0.02", "reference.dwell=0.0"]  # fmt: skip
    for extra in (
        ["estimator.kind=ubf"],
        ["estimator.kind=kf", "controller.horizon=12"],
        ["estimator.kind=win", "estimator.win.window=3"],
        ["estimator.kind=zono"],
    ):
        run_experiment(validate_config(apply_overrides({}, [*short, *extra]), "<warm-up>"))
    _warm_stagewise_qp()
    return time.perf_counter() - started


def _warm_stagewise_qp() -> None:
    """One constrained Riccati step on a small double integrator (every constraint type, hard
    and soft, and a fallback): compiles the stage-wise interior point's kernels."""
    import numpy as np

    from .estimators import Estimate
    from .mpc import MPCSettings, RiccatiMPC
    from .mpc.constraints import InputBox, InputRate, OutputBound, Soft, StateBound

    A, B, C = np.array([[1.0, 0.1], [0.0, 1.0]]), np.array([[0.005], [0.1]]), np.eye(1, 2)
    one = np.ones(1)
    constraints = (InputBox(-one, one), InputRate(-0.5 * one, 0.5 * one),
                   StateBound(np.full(2, -np.inf), np.zeros(2)),
                   OutputBound(-0.1 * one, 0.1 * one, relative=True, soft=Soft(10.0)))  # fmt: skip
    mpc = RiccatiMPC(MPCSettings(3, np.ones(1), np.ones(1), np.ones(1), constraints), C, 1)
    mpc.solve(A, B, Estimate.point(np.array([1.0, 0.0])), np.zeros((3, 1)), np.zeros(1))


if __name__ == "__main__":
    if cache_is_warm():
        print("ubfmpc: the numerical kernels are compiled already")
    else:
        print(f"ubfmpc: {COLD_CACHE_NOTE} …", flush=True)
        print(f"ubfmpc: kernels compiled in {warm():.0f} s")
