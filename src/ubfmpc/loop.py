"""The closed loop of the paper's Fig. 1 (Sec. III-C): numeric objects in, a :class:`RunResult` out.

:func:`simulate` takes a :class:`LoopSetup` — the plant, the reference, the discretisation,
the MPC, the estimator, the noise bounds — and a ``numpy.random.Generator``; it never sees a
config file, does no IO and draws from no other random source. ``RunResult`` is a value:
arrays, the plant's names and ``C``, and the resolved configuration as text, consumed by
``metrics``, ``archive`` and the plots.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from typing import Any

import numpy as np

from .estimators import EmptyIntersectionError, Estimate, Estimator
from .mpc import Constraint, MPCSolver
from .plants import PLANT_ERRORS, PlantInfo, default_state_bound, describe, state_bound, stepper
from .plants.base import DEFAULT_BOUND_FACTOR
from .reference import Reference

TIMING_PARTS = ("model", "controller", "plant", "estimator")


@dataclass
class RunResult:
    """Everything one closed-loop run records (docs/archive.md), k = 0 … T−1.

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
    config : dict
        The same resolved configuration as data, for whoever needs a setting of the run (the
        figures, the report); empty when the run was set up by hand.
    plant : PlantInfo
        The plant's name, state/input/output names and units and ``C`` (ny, n): the sizes
        n, nu, ny of the arrays below.
    t : (T,) s            w : (T, ny) reference       x : (T, n) true state
    y : (T, ny) measured  x_hat, x_lo, x_hi : (T, n) estimate and its box
    u : (T, nu)           A : (T, n, n), B : (T, n, nu) the discrete model step k's MPC used
    cost_J : (T,) J_k = ‖c_z‖² (archived as the dataset ``cost``)
    timing : dict part → (T,) s, parts ``TIMING_PARTS``
    events_empty : (T,) int, UBF empty intersections or WIN infeasible LPs at step k
    events_infeasible : (T,) int, 1 where step k's hard constraints were infeasible and the MPC
        fell back to the soft problem (:meth:`~ubfmpc.mpc.constraints.StageRows.fallback`);
        None for a run archived before it was recorded (read as none).
    constraints : the MPC's constraints (``settings.constraints``, :mod:`ubfmpc.mpc.constraints`)
        in their order; empty without. ``u_prev`` (nu,): the input taken as applied before the
        first step, u_{−1} (None: zero).
    active : (T, len(constraints)) bool, constraint c active on some row and stage of step k's
        plan; iterations : (T,) int, the constrained solver's iterations at step k;
        unconverged : (T,) bool, step k's interior point stopped at its iteration cap and the
        condensed QP solved the step (``MPCSolution.converged``). All None without
        constraints (unconverged also for a run archived before it was recorded).
    extras : dict name → array, optional additional trajectories (e.g. WIN ``rho_hat`` (T, n),
        ``r_hat`` (T, ny)); archived under the run group beside the required datasets.
    status : ``"complete"`` or ``"failed"``; ``error`` says why a failed run stopped, starting
        with ``"step k: "``; ``steps`` is the number of samples recorded, k + 1 for a run that
        failed at step k (its rows 0 … k hold x, y and x̂; later rows are NaN except x_{k+1},
        y_{k+1} when the estimator failed on them), T for a complete run.
    mpc_solver : the MPC solver that ran (``"qr"`` or ``"riccati"``; ``""`` if unknown).
    warnings : what the data say against the run's assumptions (:mod:`ubfmpc.health`), one
        line each; set after the run (:func:`ubfmpc.health.with_warnings`).
    started_utc, finished_utc : ISO 8601 strings; wall_s : float, wall-clock seconds.
    """

    name: str
    estimator: str
    cost: str
    seed: int
    config_yaml: str
    plant: PlantInfo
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
    events_infeasible: np.ndarray | None = None
    constraints: tuple[Constraint, ...] = ()
    u_prev: np.ndarray | None = None
    active: np.ndarray | None = None
    iterations: np.ndarray | None = None
    unconverged: np.ndarray | None = None
    status: str = "complete"
    error: str = ""
    steps: int = 0
    mpc_solver: str = ""
    warnings: tuple[str, ...] = ()
    started_utc: str = ""
    finished_utc: str = ""
    wall_s: float = 0.0
    config: dict[str, Any] = field(default_factory=dict)

    @property
    def n_steps(self) -> int:
        """T, the number of time samples."""
        return int(self.t.shape[0])


class NumericalFaultError(RuntimeError):
    """A run cannot go on: non-finite numbers, a diverging plant or a failed solver."""


def _finite(name: str, value: np.ndarray | float, k: int) -> None:
    if not np.all(np.isfinite(value)):
        raise NumericalFaultError(f"{name} became non-finite at step {k}")


def _bounded(name: str, x: np.ndarray, k: int, bound: np.ndarray, info: PlantInfo, of: str) -> None:
    """``x`` (n,) finite and within the divergence bound ``|x_i| ≤ bound_i`` (``of``: whose)."""
    _finite(name, x, k)
    beyond = np.abs(x) > bound
    if np.any(beyond):
        i = int(np.flatnonzero(beyond)[0])
        raise NumericalFaultError(
            f"{name} diverged at step {k}: |{info.state_names[i]}| = {abs(x[i]):.3g} "
            f"> {bound[i]:g} ({of})"
        )


def _divergence_bound(setup: LoopSetup) -> tuple[np.ndarray, str]:
    """The run's divergence bound (n,) and what it is: the plant's ``state_bound``, else the
    default (:func:`~ubfmpc.plants.base.default_state_bound`)."""
    own = state_bound(setup.plant)
    if own is not None:
        return own, f"the plant's divergence bound, state_bound of {setup.info.name}"
    bound = default_state_bound(setup.reference.w, np.asarray(setup.x0, dtype=float))
    return bound, (
        f"the default divergence bound of a plant without state_bound: {DEFAULT_BOUND_FACTOR:g} "
        "× the largest |value| of the reference and x0, at least 1"
    )


def _model_form(plant: Any, x: np.ndarray, n: int, nu: int) -> tuple[np.ndarray, np.ndarray]:
    """``plant.linear_like(x)`` checked: real arrays of shapes (n, n) and (n, nu)."""
    form = plant.linear_like(x)
    if not isinstance(form, tuple | list) or len(form) != 2:
        raise TypeError(f"linear_like(x) must return (A_c, B_c), got {form!r:.60}")
    A_c, B_c = (np.asarray(m) for m in form)
    for name, M, shape in (("A_c", A_c, (n, n)), ("B_c", B_c, (n, nu))):
        if M.shape != shape or M.dtype.kind not in "biuf":
            raise TypeError(
                f"linear_like(x) must return a real {shape} {name}, got {M.dtype} {M.shape}"
            )
    return A_c, B_c


def _next_state(value: Any, n: int) -> np.ndarray:
    """The plant's next state checked: a real array of shape (n,), as floats."""
    x = np.asarray(value)
    if x.shape != (n,) or x.dtype.kind not in "biuf":
        raise TypeError(
            f"the plant's next state must be a real ({n},) array, got {x.dtype} {x.shape}"
        )
    return x.astype(float, copy=False)


#: Faults that end a run as "failed" (the loop's numerics, never a bug of the caller's input):
#: the plant's domain (``check`` raises ValueError: the robot's workspace and singularities),
#: UBF empty intersections under ``on_empty: raise``, our own checks, LAPACK, and solver
#: failures — HiGHS LPs raise RuntimeError, numba kernels ArithmeticError (ZeroDivisionError)
#: — NumericalFaultError is itself a RuntimeError.
_RUN_FAULTS = (
    ValueError,
    EmptyIntersectionError,
    np.linalg.LinAlgError,
    RuntimeError,
    ArithmeticError,
)


@dataclass(frozen=True)
class LoopSetup:
    """Everything the closed loop needs, as numeric objects (built from a config by
    :func:`ubfmpc.config.loop_setup`, or by hand from Python).

    Attributes
    ----------
    plant : a plant of the contract (:mod:`ubfmpc.plants.base`); info : its PlantInfo.
    reference : the sampled reference ``w`` (T, ny) and its preview.
    discretize : ``(A_c, B_c, Ts) → (A_k, B_k)``, ZOH or Euler (paper eq. 30).
    mpc : the controller (``solve(A, B, estimate, W, u_prev) → MPCSolution``, paper
        eq. 13–28; its ``solver_name`` is recorded with the run).
    u_prev : (nu,) the input taken as applied before the first step, u_{−1} (None: zero).
    estimator : the state estimator (``initial()``, ``step(u, A, B, y)``).
    Ts : sampling period [s].
    x0 : (n,) the true initial state.
    noise_bound : (ny,) r of the simulated measurement noise ``n ~ U(−r, r)`` (0: none).
    process_noise : (n,) bound of uniform noise added to the true state each step, or None.
    integrator : ``"rk4"`` (the plant's nonlinear model, eq. 29) or ``"discrete"``
        (x_{k+1} = A_k x_k + B_k u_k with the A_k, B_k the MPC and the estimator get at step k:
        the model is the plant, no mismatch at all — the mode in which the set estimators'
        enclosure is a guarantee).
    substeps : RK4 sub-steps per sampling period.
    name, estimator_kind, cost, seed, config_yaml, config : what the run record says of itself
        (``config`` the resolved config as data, ``config_yaml`` its text).
    """

    plant: Any
    info: PlantInfo
    reference: Reference
    discretize: Callable[[np.ndarray, np.ndarray, float], tuple[np.ndarray, np.ndarray]]
    mpc: MPCSolver
    estimator: Estimator
    Ts: float
    x0: np.ndarray
    noise_bound: np.ndarray
    process_noise: np.ndarray | None = None
    integrator: str = "rk4"
    substeps: int = 10
    name: str = "run"
    estimator_kind: str = ""
    cost: str = ""
    seed: int = 0
    config_yaml: str = ""
    config: dict[str, Any] = field(default_factory=dict)
    u_prev: np.ndarray | None = None


def raise_interrupt(exc: BaseException) -> None:
    """Re-raise the interrupt behind ``exc`` if it is one: a signal handler that raises inside a
    numba kernel (Ctrl-C, or the CLI's SIGTERM subclass of KeyboardInterrupt) surfaces as a
    ``SystemError`` whose cause is the interrupt; otherwise return."""
    interrupt = exc.__cause__ or exc.__context__
    if isinstance(exc, SystemError) and isinstance(interrupt, KeyboardInterrupt):
        raise interrupt from None


def simulate(
    setup: LoopSetup,
    rng: np.random.Generator,
    progress: Callable[[int], None] | None = None,
    *,
    state_feedback: bool = False,
) -> RunResult:
    """Simulate one closed-loop experiment (paper Sec. III-C, Fig. 1).

    At each step k = 0 … T−1:

    1. ``x̂_k`` is the estimate after measuring ``y_k`` (k = 0: the prior centre);
    2. model update: ``A_k, B_k`` = discretised ``A_c(x̂_k), B_c(x̂_k)`` (eq. 30);
    3. control: ``u_k`` by the MPC from the estimate at k (x̂_k and its set) and u_{k−1}, with
       ``A_k, B_k`` frozen, preview ``w_{k+1…k+N}``;
    4. plant: ``x_{k+1}`` from ``x_k`` with ``u_k`` held (RK4 of eq. 29, or
       ``A_k x_k + B_k u_k`` with the very ``A_k, B_k`` of step 2), plus optional bounded
       process noise;
    5. measure: ``y_{k+1} = C x_{k+1} + n_{k+1}``, ``n ~ U(−r_true, r_true)``;
    6. estimate: ``x̂_{k+1}`` from ``u_k``, ``A_k, B_k`` and ``y_{k+1}``.

    ``rng`` is the only source of randomness: it draws the noise of ``y_0``, then per step the
    process noise (if any) and the measurement noise. A numerical fault (the estimate or the
    plant leaving the plant's domain, non-finite numbers, a state beyond the divergence bound —
    the plant's ``state_bound``, else :func:`~ubfmpc.plants.base.default_state_bound` — a
    solver failure, an empty intersection under ``on_empty: raise``) and any error of the
    plant's own code (or a ``sys.exit`` in it; never Ctrl-C) end the run with ``status =
    "failed"`` and ``error = "step k: <part of the loop>: <exception>: <reason>"``; the arrays
    keep what was computed (NaN after).

    ``progress(k)`` is called after each completed step. ``state_feedback=True`` hands the
    controller and the model update the true state instead of the estimate (exact state
    feedback: a reference for tests and a bound on what output feedback can reach); the
    estimator still runs and is recorded.
    """
    started = datetime.now(UTC)
    wall0 = time.perf_counter()
    plant, info, ref = setup.plant, setup.info, setup.reference
    Ts, disc, mpc, estimator = setup.Ts, setup.discretize, setup.mpc, setup.estimator
    C = info.C
    n, nu, ny = info.n, info.nu, info.ny
    r_true = np.asarray(setup.noise_bound, dtype=float)
    w_bound = setup.process_noise
    substeps = setup.substeps
    linear_plant = setup.integrator == "discrete"
    integrate = stepper(plant)
    check = getattr(plant, "check", None)
    N = mpc.N

    T = ref.t.shape[0]
    nan = np.nan
    x = np.full((T, n), nan)
    y = np.full((T, ny), nan)
    x_hat = np.full((T, n), nan)
    x_lo = np.full((T, n), nan)
    x_hi = np.full((T, n), nan)
    u = np.full((T, nu), nan)
    A_rec = np.full((T, n, n), nan)
    B_rec = np.full((T, n, nu), nan)
    cost = np.full(T, nan)
    timing = {part: np.zeros(T) for part in TIMING_PARTS}
    events = np.zeros(T, dtype=np.int64)
    infeasible = np.zeros(T, dtype=np.int64)
    constraints = tuple(mpc.settings.constraints)
    active = np.zeros((T, len(constraints)), dtype=bool)
    iterations = np.zeros(T, dtype=np.int64)
    unconverged = np.zeros(T, dtype=bool)
    rho_hat = np.full((T, n), nan)
    r_hat = np.full((T, ny), nan)
    has_bounds = False
    recorded: dict[str, np.ndarray] = {}  # the estimator's extras, (T, …) each

    x_k = np.array(setup.x0, dtype=float)
    x[0] = x_k
    y[0] = C @ x_k + rng.uniform(-r_true, r_true)
    est = estimator.initial()
    u_prev = np.zeros(nu) if setup.u_prev is None else np.asarray(setup.u_prev, dtype=float)
    status, error, k = "complete", "", 0
    clock = time.perf_counter
    # which part of the loop a fault comes from (its message), and whether that part runs the
    # plant's code, where any error or sys.exit of the plant's ends the run as failed
    stage, plant_code = "the plant's state_bound", True
    caller_error: BaseException | None = None  # raised by ``progress``
    try:
        bound, bound_of = _divergence_bound(setup)
        for k in range(T):
            stage, plant_code = "the estimator", False
            box = est.set.hull()  # once a step: a zonotope's or an ellipsoid's hull is work
            x_hat[k], x_lo[k], x_hi[k] = est.x_hat, box.lo, box.hi
            if est.rho_hat is not None and est.r_hat is not None:
                rho_hat[k], r_hat[k] = est.rho_hat, est.r_hat
                has_bounds = True
            for name, value in est.extras.items():
                if name not in recorded:
                    recorded[name] = np.full((T, *np.shape(value)), nan)
                recorded[name][k] = value
            _bounded("the state estimate", est.x_hat, k, bound, info, bound_of)
            _finite("the estimate's box x_lo", box.lo, k)
            _finite("the estimate's box x_hi", box.hi, k)

            seen = Estimate.point(x_k) if state_feedback else est
            x_ctrl = seen.x_hat
            what = "true state" if state_feedback else "estimate"
            stage, plant_code = f"the model update at the {what}", True
            t0 = clock()
            A_c, B_c = _model_form(plant, x_ctrl, n, nu)
            A_k, B_k = disc(A_c, B_c, Ts)  # step 2, eq. 30
            _finite("the discrete model A_k", A_k, k)
            _finite("the discrete model B_k", B_k, k)
            stage, plant_code = "the MPC", False
            t1 = clock()
            sol = mpc.solve(A_k, B_k, seen, ref.preview(k, N), u_prev)  # step 3, eq. 24–28
            t2 = clock()
            A_rec[k], B_rec[k], u[k], cost[k] = A_k, B_k, sol.u, sol.J
            infeasible[k], iterations[k] = sol.infeasible, sol.iterations
            unconverged[k] = not sol.converged
            if sol.active.size:  # (none from a solver that does not report it)
                active[k] = sol.active
            timing["model"][k], timing["controller"][k] = t1 - t0, t2 - t1
            _finite("the control input", sol.u, k)
            _finite("the MPC cost J", sol.J, k)
            if k == T - 1:
                break

            stage, plant_code = "the plant", True
            if linear_plant:  # step 4: the very model the MPC and the estimator use (no mismatch)
                x_next = A_k @ x_k + B_k @ sol.u
            else:
                x_next = _next_state(integrate(x_k, sol.u, Ts, substeps), n)
            if w_bound is not None:
                x_next = x_next + rng.uniform(-w_bound, w_bound)
            _bounded("the plant state", x_next, k + 1, bound, info, bound_of)
            if check is not None:
                check(x_next)
            y_next = C @ x_next + rng.uniform(-r_true, r_true)  # step 5
            x[k + 1], y[k + 1] = x_next, y_next  # recorded before the estimator may fail
            stage, plant_code = "the estimator", False
            t3 = clock()
            est = estimator.step(sol.u, A_k, B_k, y_next)  # step 6
            t4 = clock()
            timing["plant"][k], timing["estimator"][k] = t3 - t2, t4 - t3  # plant: steps 4–5
            x_k, u_prev = x_next, sol.u
            events[k + 1] = est.events
            if progress is not None:
                try:
                    progress(k)
                except BaseException as exc:  # the caller's, not the run's: re-raised below
                    caller_error = exc
                    break
    except SystemError as exc:  # a signal handler raised inside a numba kernel: an interrupt
        raise_interrupt(exc)
        raise
    except _RUN_FAULTS as exc:
        status = "failed"
        error = f"step {k}: {stage}: {type(exc).__name__}: {exc}"
    except PLANT_ERRORS as exc:  # anything else the plant's code raised, or its sys.exit
        if not plant_code:
            raise
        status = "failed"
        error = f"step {k}: {stage}: {describe(exc)}"
    if caller_error is not None:
        raise caller_error
    steps = k + 1  # samples 0 … k hold x_k, y_k and x̂_k (all T for a complete run)
    finished = datetime.now(UTC)
    extras = {"rho_hat": rho_hat, "r_hat": r_hat} if has_bounds else {}
    extras.update(recorded)
    return RunResult(
        name=setup.name,
        estimator=setup.estimator_kind,
        cost=setup.cost,
        seed=setup.seed,
        config_yaml=setup.config_yaml,
        config=setup.config,
        plant=info,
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
        events_infeasible=infeasible,
        constraints=constraints,
        u_prev=None if setup.u_prev is None else np.array(setup.u_prev, dtype=float),
        active=active if constraints else None,
        iterations=iterations if constraints else None,
        unconverged=unconverged if constraints else None,
        status=status,
        error=error,
        steps=steps,
        mpc_solver=mpc.solver_name,
        started_utc=started.isoformat(),
        finished_utc=finished.isoformat(),
        wall_s=time.perf_counter() - wall0,
    )
