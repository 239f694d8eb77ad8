"""The validated config as the numeric objects of the closed loop (the one place this happens):
the estimator's common settings and its own options, the MPC settings, the loop's setup."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..discretize import discretizer
from ..estimators import ESTIMATORS, make_estimator
from ..estimators.base import EstimatorSettings
from ..loop import LoopSetup
from ..mpc import MPCSettings, make_mpc
from .schema import Config, build_plant, reference_of, resolved_dict
from .yaml_text import to_yaml


def _diag(v: float | list[float], n: int) -> np.ndarray:
    return np.full(n, float(v)) if isinstance(v, int | float) else np.asarray(v, dtype=float)


def estimator_settings(cfg: Config, C: np.ndarray | None = None) -> EstimatorSettings:
    """Estimator settings; the prior box is centred on ``estimator.prior_center``, by default
    the true initial state ``plant.x0``. ``C`` (ny, n) is the plant's (built when not given)."""
    est = cfg.estimator
    if C is None:
        C = build_plant(cfg)[1].C
    centre = np.asarray(cfg.plant.x0 if est.prior_center is None else est.prior_center, dtype=float)
    half = np.asarray(est.prior_halfwidth, dtype=float)
    return EstimatorSettings(
        rho=np.asarray(est.rho, dtype=float),
        r=np.asarray(est.r, dtype=float),
        prior_lo=centre - half,
        prior_hi=centre + half,
        C=np.array(C, dtype=float),
    )


def estimator_options(cfg: Config) -> Any:
    """The chosen estimator's own options (its ``Options``) from ``estimator.<kind>``."""
    cls = ESTIMATORS[cfg.estimator.kind].Options
    section = getattr(cfg.estimator, cfg.estimator.kind, None)
    return cls() if section is None else cls(**section.model_dump())


def mpc_settings(cfg: Config, ny: int | None = None, nu: int | None = None) -> MPCSettings:
    """MPC weights (diagonals, inside the norms); StCF sets Q_Δy = 0 (paper Sec. IV-B).

    ``ny``, ``nu``: the plant's sizes (taken from the plant when not given)."""
    if ny is None or nu is None:
        info = build_plant(cfg)[1]
        ny, nu = info.ny, info.nu
    c = cfg.controller
    q_dy = _diag(c.q_dy, ny) if c.cost == "incf" else np.zeros(ny)
    return MPCSettings(
        horizon=c.horizon,
        q_yw=_diag(c.q_yw, ny),
        q_dy=q_dy,
        q_u=_diag(c.q_u, nu),
        q_du=_diag(c.q_du, nu) if np.any(c.q_du) else None,
        constraints=c.constraint_values(),
        solver=c.solver,
        robust=c.robust,
        rho=None if c.robust == "none" else np.asarray(cfg.estimator.rho, dtype=float),
        kf_sigma=c.kf_sigma,
    )


def resolved_yaml(cfg: Config) -> str:
    """The fully resolved config as YAML, keys in schema order."""
    return to_yaml(resolved_dict(cfg))


def loop_setup(cfg: Config) -> LoopSetup:
    """The config as the numeric objects of the closed loop (the one place this happens)."""
    plant, info = build_plant(cfg)
    p, u_prev = cfg.plant, cfg.controller.u_prev
    return LoopSetup(
        plant=plant,
        info=info,
        reference=reference_of(cfg),
        discretize=discretizer(cfg.model.discretization),
        mpc=make_mpc(mpc_settings(cfg, info.ny, info.nu), info.C, info.nu),
        estimator=make_estimator(
            cfg.estimator.kind, estimator_settings(cfg, info.C), estimator_options(cfg)
        ),
        Ts=cfg.sampling_period,
        x0=np.asarray(p.x0, dtype=float),
        noise_bound=np.asarray(cfg.sensor.noise_bound, dtype=float),
        process_noise=None if p.process_noise is None else np.asarray(p.process_noise),
        integrator=p.integrator.method,
        substeps=p.integrator.substeps,
        name=cfg.name,
        estimator_kind=cfg.estimator.kind,
        cost=cfg.controller.cost,
        seed=cfg.seed,
        config_yaml=resolved_yaml(cfg),
        config=resolved_dict(cfg),
        u_prev=None if u_prev is None else np.asarray(u_prev, dtype=float),
    )
