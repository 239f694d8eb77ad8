"""The closed loop of DESIGN §1 (paper Sec. III-C, Fig. 1) and the record of one run.

``RunResult`` is a value: arrays and the resolved configuration, consumed by ``metrics``,
``archive`` and the plots. Nothing here does IO.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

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
        The fully resolved configuration as YAML (provenance; the run identity hashes it).
    t : (T,) s            w : (T, 3) reference        x : (T, 6) true state
    y : (T, 3) measured   x_hat, x_lo, x_hi : (T, 6) estimate and its box
    u : (T, 4) N·m        A : (T, 6, 6), B : (T, 6, 4) the discrete model step k's MPC used
    cost : (T,) J_k = ‖c_z‖²
    timing : dict part → (T,) s, parts ``TIMING_PARTS``
    events_empty : (T,) int, UBF empty intersections or WIN infeasible LPs at step k
    extras : dict name → array, optional additional trajectories (e.g. WIN ``rho_hat`` (T, 6),
        ``r_hat`` (T, 3)); archived under the run group beside the required datasets.
    status : ``"complete"`` or ``"failed"``; ``error`` says why a failed run stopped; ``steps``
        is the number of steps completed (T for a complete run).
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
