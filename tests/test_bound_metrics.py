"""The figures of merit that judge the estimators' bounds against the data: ``model_error_max``
(the disturbance of eq. 1 the true plant showed) and ``r_hat_ratio`` (WIN's noise-bound estimate
over the true bound), on runs whose true disturbance and noise bounds are known.

References: on the ``discrete`` plant the model is exact, so x_{k+1} − A_k x_k − B_k u_k is the
simulated process noise, uniform within ``plant.process_noise``: its largest value over ~300
steps lies within a few per cent of the bound and never beyond. WIN fits one scale θ of the
declared bounds (docs/estimators.md §3.3), so declaring both bounds k times larger divides θ* by
k and leaves r̂ = θ* r̄ unchanged; and with the declared shape equal to the true one, the true
trajectory is feasible at the true scale, so r̂ ≤ the true bound.
"""

from __future__ import annotations

import numpy as np
import pytest

import ubfmpc

RHO = [2.0e-6, 2.0e-5]  # the simulated process-noise bound [m, m/s]
NOISE = 1.0e-3  # the simulated measurement-noise bound [m]


def _run(estimator: dict) -> ubfmpc.Run:
    cfg = ubfmpc.config_of(
        "configs/double-integrator.yaml",
        set={
            "plant": {"integrator": {"method": "discrete"}, "process_noise": RHO},
            "reference": {"tail": 0.3, "dwell": 0.2},
            "estimator": estimator,
        },
    )
    run = ubfmpc.run(cfg)
    assert run.status == "complete"
    return run


def test_the_model_error_is_the_simulated_process_noise_on_the_discrete_plant():
    m = _run({"kind": "ubf", "rho": RHO}).metrics
    err = np.asarray(m["model_error_max"])
    assert np.all(err <= np.array(RHO) * (1 + 1e-9))
    assert np.all(err >= 0.95 * np.array(RHO))


@pytest.mark.parametrize("kind", ["ubf", "kf"])
def test_only_win_has_a_bound_estimate(kind):
    assert "r_hat_ratio" not in _run({"kind": kind, "rho": RHO}).metrics


def test_win_recovers_the_noise_bound_whatever_common_scale_it_is_told():
    ratios = []
    for k in (0.5, 1.0, 4.0):
        est = {"kind": "win", "rho": [k * v for v in RHO], "r": [k * NOISE]}
        ratios.append(float(np.asarray(_run(est).metrics["r_hat_ratio"])[0]))
    assert max(ratios) <= 1.0 + 1e-6  # the true trajectory is feasible at the true scale
    assert min(ratios) > 0.7
    np.testing.assert_allclose(ratios, ratios[1], rtol=1e-5)  # r̂ = θ* r̄ does not see k
