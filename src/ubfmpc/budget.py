"""A resource budget, checked before anything runs: samples, memory and plant work of a run.

Configs that validate can still ask for the impossible — a sampling period of a nanosecond
(10¹⁰ samples), a horizon in the thousands (gigabytes of MPC matrices), 10⁹ RK4 sub-steps a
step. :func:`budget_problems` estimates each from the config alone and names the key, the
estimate and the limit, so ``run`` and ``sweep`` refuse with exit 2 instead of exhausting the
machine. Limits are options (``--max-samples``, ``--max-memory``); the defaults suit a
workstation (half the RAM shared by the parallel workers).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from .config import Config
from .mpc.constraints import Constraint, stage_rows

#: Default limit of samples T of one run (10⁷: ≈ 28 hours of the paper's robot at Ts = 10 ms).
MAX_SAMPLES = 10_000_000
#: Default limit of RK4 sub-steps of one run (samples × substeps): ≈ 10 minutes of the robot.
MAX_SUBSTEPS = 200_000_000
#: Default limit of the sweep's runs (the grid is counted before it is expanded).
MAX_RUNS = 100_000
#: Limit of the condensed QR's floating-point work in one run (≈ an hour at a few GFLOP/s).
MAX_MPC_FLOPS = 10**13


def physical_memory() -> int:
    """Bytes of RAM of this machine (8 GiB if it cannot be read)."""
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 << 30


@dataclass(frozen=True)
class Budget:
    """The limits of one run: samples, bytes of memory (per worker) and RK4 sub-steps."""

    max_samples: int = MAX_SAMPLES
    max_memory: int = 0  # 0: half the machine's RAM, shared by the workers
    max_substeps: int = MAX_SUBSTEPS
    workers: int = 1

    def memory_limit(self) -> int:
        """Bytes one run may take."""
        return self.max_memory or physical_memory() // (2 * max(self.workers, 1))


@dataclass(frozen=True)
class Estimate:
    """What one run will take: samples T, bytes of memory, RK4 sub-steps, the floating-point
    work of the condensed QR (0 when the Riccati solver runs), and the size of each step's
    constrained QP: its variables (inputs and slacks) and constraint rows (0 without
    constraints)."""

    samples: int
    memory: int
    substeps: int
    mpc_flops: float
    qp_variables: int = 0
    qp_rows: int = 0


def qp_size(
    constraints: tuple[Constraint, ...], N: int, n: int, nu: int, ny: int
) -> tuple[int, int]:
    """(variables, rows) of the largest constrained QP a step may solve over the horizon N: the
    N·nu inputs and a slack per stage for every row that is soft or that the fallback softens
    (every hard row but an input box's), and N·m two-sided rows; (0, 0) without constraints."""
    if not constraints:
        return 0, 0
    rows = stage_rows(constraints, np.zeros((ny, n)), nu)
    kinds = np.array([rows.kinds[s] for s in rows.source], dtype=object)
    slacks = int(np.count_nonzero(~rows.hard | (kinds != "input")))
    return N * (nu + slacks), N * rows.m


def duration(cfg: Config) -> float:
    """The reference's duration [s], as :func:`ubfmpc.reference.build_reference` lays it out."""
    r = cfg.reference
    points = len(r.points or [])
    last = points - 1 if r.stop_at is None else int(r.stop_at)
    if r.stop_at is None:
        return r.lead_in + last * (r.segment_time + r.dwell) + r.tail
    return r.lead_in + last * (r.segment_time + r.dwell) - (r.dwell if last else 0) + r.hold


def estimate(cfg: Config, n: int, nu: int, ny: int) -> Estimate:
    """The samples, memory and RK4 sub-steps of a run of ``cfg`` on a plant of sizes n, nu, ny.

    Memory: the recorded arrays — x, x̂, the box, the WIN bounds (5n), y, w, r̂ (3ny), u (nu),
    A (n²), B (n·nu), the cost, four timings and the events (6) — in float64, twice (the run's
    and the archive writer's copies), plus the MPC's stacked system when the condensed QR runs,
    N(2ny + nu) × (N nu + 1) float64, N nu rows more with ``q_du`` (the Riccati solver's is
    linear in N, negligible).

    Constraints (:func:`qp_size`): on the condensed path the QP's rows over the inputs,
    N m × N nu, and its Hessian, (N nu)², in float64, and per step at least the work of building
    the rows (2 N m · N nu · n) and one factorisation of the Hessian ((N nu)³ / 3); the
    structured path's is linear in N and counted as none.
    """
    from .config import mpc_settings
    from .mpc import solver_for

    samples = int(duration(cfg) / cfg.sampling_period) + 1
    per_sample = 8 * (5 * n + 3 * ny + nu + n * n + n * nu + 6)
    N = cfg.controller.horizon
    settings = mpc_settings(cfg, ny, nu)
    qr = solver_for(settings) == "qr"
    rate = settings.q_du is not None  # the N nu rows of the input increments
    rows, cols = N * (2 * ny + nu + (nu if rate else 0)), N * nu + 1
    mpc = 8 * rows * cols if qr else 0
    flops = 2.0 * rows * cols**2 * samples if qr else 0.0  # Householder QR, each step
    variables, qp_rows = qp_size(settings.constraints, N, n, nu, ny)
    if qr and qp_rows:
        mpc += 8 * (qp_rows * N * nu + (N * nu) ** 2)
        flops += samples * (2.0 * qp_rows * N * nu * n + (N * nu) ** 3 / 3.0)
    substeps = samples * cfg.plant.integrator.substeps
    return Estimate(samples, 2 * samples * per_sample + mpc, substeps, flops, variables, qp_rows)


def _si(x: float) -> str:
    return f"{x:.3g}"


def budget_problems(cfg: Config, n: int, nu: int, ny: int, budget: Budget) -> list[str]:
    """One line per limit the run would exceed, naming the key, the estimate and the way out."""
    e = estimate(cfg, n, nu, ny)
    out = []
    if e.samples > budget.max_samples:
        out.append(
            f"reference: {_si(e.samples)} samples at sampling_period = {cfg.sampling_period:g} s "
            f"over {duration(cfg):g} s, over the limit of {_si(budget.max_samples)}; raise "
            "--max-samples or lengthen the period"
        )
    if e.substeps > budget.max_substeps:
        out.append(
            f"plant.integrator.substeps: {_si(e.substeps)} RK4 sub-steps "
            f"({cfg.plant.integrator.substeps} per sample), over the limit of "
            f"{_si(budget.max_substeps)}; use fewer sub-steps"
        )
    if e.mpc_flops > MAX_MPC_FLOPS:
        out.append(
            f"controller.horizon: N = {cfg.controller.horizon} with the condensed QR costs "
            f"≈ {e.mpc_flops:.2g} flops over the run, over the limit of {MAX_MPC_FLOPS:.0e}; "
            "use controller.solver: riccati (linear in N) or a shorter horizon"
        )
    limit = budget.memory_limit()
    if e.memory > limit:
        out.append(
            f"controller.horizon / reference: a run needs ≈ {e.memory / 2**30:.3g} GiB "
            f"(N = {cfg.controller.horizon}, {_si(e.samples)} samples), over the limit of "
            f"{limit / 2**30:.3g} GiB per run; raise --max-memory, shorten the horizon or the run"
        )
    return out
