"""The closed loop of DESIGN §1 (paper Sec. III-C, Fig. 1) and the record of one run.

``RunResult`` is a value: arrays and the resolved configuration, consumed by ``metrics``,
``archive`` and the plots. Nothing here does IO.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime

import numpy as np

from .config import (
    Config,
    estimator_settings,
    mpc_settings,
    pkm_params,
    reference_of,
    resolved_yaml,
)
from .discretize import discretizer, rk4
from .estimators import EmptyIntersectionError, make_estimator
from .mpc import MPC
from .pkm import C_OUT, N_ARMS, PKM, KinematicsError

TIMING_PARTS = ("model", "controller", "plant", "estimator")


@dataclass
class RunResult:
    """Everything one closed-loop run records (DESIGN §5), k = 0 … T−1.

    Attributes
    ----------
    name, estimator, cost : str
        Experiment name (config ``name``), estimator kind (``ubf``, ``win``, ``kf``), cost
        (``stcf`` or ``incf``).
    seed : int
        The seed of the run's ``numpy.random.Generator``.
    config_yaml : str
        The fully resolved configuration as YAML (provenance). The run identity is the hash of
        the canonical JSON of the same resolved config (``archive.run_id``), not of this text.
    t : (T,) s            w : (T, 3) reference        x : (T, 6) true state
    y : (T, 3) measured   x_hat, x_lo, x_hi : (T, 6) estimate and its box
    u : (T, 4) N·m        A : (T, 6, 6), B : (T, 6, 4) the discrete model step k's MPC used
    cost_J : (T,) J_k = ‖c_z‖² (archived as the dataset ``cost``)
    timing : dict part → (T,) s, parts ``TIMING_PARTS``
    events_empty : (T,) int, UBF empty intersections or WIN infeasible LPs at step k
    extras : dict name → array, optional additional trajectories (e.g. WIN ``rho_hat`` (T, 6),
        ``r_hat`` (T, 3)); archived under the run group beside the required datasets.
    status : ``"complete"`` or ``"failed"``; ``error`` says why a failed run stopped, starting
        with ``"step k: "``; ``steps`` is the number of samples recorded, k + 1 for a run that
        failed at step k (its rows 0 … k hold x, y and x̂; later rows are NaN except x_{k+1},
        y_{k+1} when the estimator failed on them), T for a complete run.
    started_utc, finished_utc : ISO 8601 strings; wall_s : float, wall-clock seconds.
    """

    name: str
    estimator: str
    cost: str
    seed: int
    config_yaml: str
    t: np.ndarray
    w: np.ndarray
    x: np.ndarray
    y: np.ndarray
    x_hat: np.ndarray
    x_lo: np.ndarray
    x_hi: np.ndarray
    u: np.ndarray
    A: np.ndarray
    B: np.ndarray
    cost_J: np.ndarray
    timing: dict[str, np.ndarray]
    events_empty: np.ndarray
    extras: dict[str, np.ndarray] = field(default_factory=dict)
    status: str = "complete"
    error: str = ""
    steps: int = 0
    started_utc: str = ""
    finished_utc: str = ""
    wall_s: float = 0.0

    @property
    def n_steps(self) -> int:
        """T, the number of time samples."""
        return int(self.t.shape[0])


class NumericalFaultError(RuntimeError):
    """A run cannot go on: non-finite numbers, a diverging plant or a failed solver."""


#: Divergence guard: the largest plausible speed of the platform, |ẋ|, |ẏ| [m/s] and |ψ̇|
#: [rad/s]. The workspace spans ≈ 0.3 m and the paper's moves take seconds (≈ 0.1 m/s, 0.1 rad/s),
#: so a true state or an estimate beyond these bounds (100× the typical speeds) is a diverging
#: loop, stopped as a numerical fault before it turns into overflow or a kinematic singularity.
VELOCITY_BOUND = np.array([10.0, 10.0, 100.0])


def _finite(name: str, value: np.ndarray | float, k: int) -> None:
    if not np.all(np.isfinite(value)):
        raise NumericalFaultError(f"{name} became non-finite at step {k}")


def _bounded(name: str, x: np.ndarray, k: int) -> None:
    """``x`` (6,) finite and its velocity within :data:`VELOCITY_BOUND`, else a fault."""
    _finite(name, x, k)
    too_fast = np.abs(x[3:]) > VELOCITY_BOUND
    if np.any(too_fast):
        i = int(np.flatnonzero(too_fast)[0])
        raise NumericalFaultError(
            f"{name} diverged at step {k}: |velocity {('ẋ', 'ẏ', 'ψ̇')[i]}| = {abs(x[3 + i]):.3g} "
            f"> {VELOCITY_BOUND[i]:g} (the divergence guard, experiment.VELOCITY_BOUND)"
        )


#: Faults that end a run as "failed" (the loop's numerics, never a bug of the caller's input):
#: kinematics (workspace, singularity), UBF empty intersections under ``on_empty: raise``, our
#: own checks, LAPACK, and solver failures — HiGHS LPs raise RuntimeError, numba kernels
#: ArithmeticError (ZeroDivisionError) — NumericalFaultError is itself a RuntimeError.
_RUN_FAULTS = (
    KinematicsError,
    EmptyIntersectionError,
    np.linalg.LinAlgError,
    RuntimeError,
    ArithmeticError,
)


def run_experiment(
    cfg: Config,
    progress: Callable[[int], None] | None = None,
    *,
    state_feedback: bool = False,
) -> RunResult:
    """Simulate one closed-loop experiment (DESIGN §1; paper Sec. III-C, Fig. 1).

    At each step k = 0 … T−1:

    1. ``x̂_k`` is the estimate after measuring ``y_k`` (k = 0: the prior centre);
    2. model update: ``A_k, B_k`` = discretised ``A_c(x̂_k), B_c(x̂_k)`` (eq. 30);
    3. control: ``u_k`` by the MPC from ``x̂_k`` with ``A_k, B_k`` frozen, preview ``w_{k+1…k+N}``;
    4. plant: ``x_{k+1}`` from ``x_k`` with ``u_k`` held (RK4 of eq. 29, or the linear-like
       discrete model at the true state), plus optional bounded process noise;
    5. measure: ``y_{k+1} = C x_{k+1} + n_{k+1}``, ``n ~ U(−r_true, r_true)``;
    6. estimate: ``x̂_{k+1}`` from ``u_k``, ``A_k, B_k`` and ``y_{k+1}``.

    The run's ``numpy.random.Generator`` (seeded by ``cfg.seed``) is the only source of
    randomness; per step it draws the process noise (if any), then the measurement noise.
    A numerical fault (the estimate or the plant leaving the workspace or reaching a singular
    pose, non-finite numbers, a velocity beyond :data:`VELOCITY_BOUND`, a solver failure, an
    empty intersection under ``on_empty: raise``) ends the run with ``status = "failed"`` and
    ``error = "step k: <part of the loop>: <exception>: <reason>"``; the arrays keep what was
    computed (NaN after).

    ``progress(k)`` is called after each completed step. ``state_feedback=True`` hands the
    controller and the model update the true state instead of the estimate (exact state
    feedback: a reference for tests and a bound on what output feedback can reach); the
    estimator still runs and is recorded.
    """
    started = datetime.now(UTC)
    wall0 = time.perf_counter()
    Ts = cfg.sampling_period
    robot = PKM(pkm_params(cfg))
    ref = reference_of(cfg)
    disc = discretizer(cfg.model.discretization)
    mpc = MPC(mpc_settings(cfg), C_OUT, N_ARMS)
    estimator = make_estimator(cfg.estimator.kind, estimator_settings(cfg))
    rng = np.random.default_rng(cfg.seed)
    r_true = np.asarray(cfg.sensor.noise_bound, dtype=float)
    w_bound = None if cfg.plant.process_noise is None else np.asarray(cfg.plant.process_noise)
    substeps = cfg.plant.integrator.substeps
    linear_plant = cfg.plant.integrator.method == "discrete"
    N = cfg.controller.horizon

    T = ref.t.shape[0]
    nan = np.nan
    x = np.full((T, 6), nan)
    y = np.full((T, 3), nan)
    x_hat = np.full((T, 6), nan)
    x_lo = np.full((T, 6), nan)
    x_hi = np.full((T, 6), nan)
    u = np.full((T, N_ARMS), nan)
    A_rec = np.full((T, 6, 6), nan)
    B_rec = np.full((T, 6, N_ARMS), nan)
    cost = np.full(T, nan)
    timing = {part: np.zeros(T) for part in TIMING_PARTS}
    events = np.zeros(T, dtype=np.int64)
    rho_hat = np.full((T, 6), nan)
    r_hat = np.full((T, 3), nan)
    has_bounds = False

    x_k = np.asarray(cfg.plant.x0, dtype=float)
    x[0] = x_k
    y[0] = C_OUT @ x_k + rng.uniform(-r_true, r_true)
    est = estimator.initial()
    status, error, k = "complete", "", 0
    clock = time.perf_counter
    stage = "the estimator"  # which part of the loop a fault comes from (its message)
    try:
        for k in range(T):
            x_hat[k], x_lo[k], x_hi[k] = est.x_hat, est.x_lo, est.x_hi
            if est.rho_hat is not None and est.r_hat is not None:
                rho_hat[k], r_hat[k] = est.rho_hat, est.r_hat
                has_bounds = True
            _bounded("the state estimate", est.x_hat, k)
            _finite("the estimate's box x_lo", est.x_lo, k)
            _finite("the estimate's box x_hi", est.x_hi, k)

            x_ctrl = x_k if state_feedback else est.x_hat
            what = "true state" if state_feedback else "estimate"
            stage = f"the model update at the {what}"
            t0 = clock()
            A_k, B_k = disc(*robot.linear_like(x_ctrl), Ts)  # step 2, eq. 30
            _finite("the discrete model A_k", A_k, k)
            _finite("the discrete model B_k", B_k, k)
            stage = "the MPC"
            t1 = clock()
            sol = mpc.solve(A_k, B_k, x_ctrl, ref.preview(k, N))  # step 3, eq. 24–28
            t2 = clock()
            A_rec[k], B_rec[k], u[k], cost[k] = A_k, B_k, sol.u, sol.J
            timing["model"][k], timing["controller"][k] = t1 - t0, t2 - t1
            _finite("the control input", sol.u, k)
            _finite("the MPC cost J", sol.J, k)
            if k == T - 1:
                break

            stage = "the plant"
            if linear_plant:  # step 4: the model itself at the true state (no mismatch)
                # under state feedback step 2 already evaluated the model at x_k
                A_true, B_true = (A_k, B_k) if state_feedback else disc(*robot.linear_like(x_k), Ts)
                x_next = A_true @ x_k + B_true @ sol.u
            else:
                x_next = rk4(robot, x_k, sol.u, Ts, substeps)
            if w_bound is not None:
                x_next = x_next + rng.uniform(-w_bound, w_bound)
            _bounded("the plant state", x_next, k + 1)
            robot.check_pose(x_next[:3])
            y_next = C_OUT @ x_next + rng.uniform(-r_true, r_true)  # step 5
            x[k + 1], y[k + 1] = x_next, y_next  # recorded before the estimator may fail
            stage = "the estimator"
            t3 = clock()
            est = estimator.step(sol.u, A_k, B_k, y_next)  # step 6
            t4 = clock()
            timing["plant"][k], timing["estimator"][k] = t3 - t2, t4 - t3  # plant: steps 4–5
            x_k = x_next
            events[k + 1] = est.events
            if progress is not None:
                progress(k)
    except SystemError as exc:  # a signal handler raised inside a numba kernel: an interrupt
        interrupt = exc.__cause__ or exc.__context__
        if isinstance(interrupt, KeyboardInterrupt):  # Ctrl-C, or the CLI's SIGTERM subclass
            raise interrupt from None
        raise
    except _RUN_FAULTS as exc:
        status = "failed"
        error = f"step {k}: {stage}: {type(exc).__name__}: {exc}"
    steps = k + 1  # samples 0 … k hold x_k, y_k and x̂_k (all T for a complete run)
    finished = datetime.now(UTC)
    extras = {"rho_hat": rho_hat, "r_hat": r_hat} if has_bounds else {}
    return RunResult(
        name=cfg.name,
        estimator=cfg.estimator.kind,
        cost=cfg.controller.cost,
        seed=cfg.seed,
        config_yaml=resolved_yaml(cfg),
        t=ref.t.copy(),
        w=ref.w.copy(),
        x=x,
        y=y,
        x_hat=x_hat,
        x_lo=x_lo,
        x_hi=x_hi,
        u=u,
        A=A_rec,
        B=B_rec,
        cost_J=cost,
        timing=timing,
        events_empty=events,
        extras=extras,
        status=status,
        error=error,
        steps=steps,
        started_utc=started.isoformat(),
        finished_utc=finished.isoformat(),
        wall_s=time.perf_counter() - wall0,
    )
