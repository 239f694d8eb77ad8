"""The guarantee of ``controller.robust: tube`` (docs/constraints.md, "What is guaranteed"),
tested on the true plant: a linear plant on the ``discrete`` integrator (the model is the plant),
the true bounds ρ and r known to the UBF (whose box then encloses the state), a hard output limit
where the reference holds. Over 50 seeds the true output never crosses the limit with ``tube``
at a step whose problem was feasible, while the same runs with ``robust: none`` do cross it (so
the test is not vacuous)."""

from __future__ import annotations

import numpy as np
import pytest

import ubfmpc

LIMIT = 0.1  # [m], the reference's final value
SEEDS = range(50)


def double_integrator(robust: str, solver: str = "auto") -> dict:
    """ẍ = u measured in position, stepped by its own discrete model, a hard output limit
    p ≤ LIMIT at the value the reference holds, ρ and r the true bounds."""
    rho, r = [1.0e-6, 1.0e-5], [1.0e-3]
    return {
        "name": f"di-{robust}",
        "sampling_period": 0.01,
        "plant": {
            "model": "lti",
            "params": {"A": [[0, 1], [0, 0]], "B": [[0], [1]], "C": [[1, 0]]},
            "x0": [0.0, 0.0],
            "integrator": {"method": "discrete"},
            "process_noise": rho,
        },
        "sensor": {"noise_bound": r},
        "reference": {
            "points": [[0.0], [LIMIT]],
            "segment_time": 1.0,
            "dwell": 1.5,
            "lead_in": 0.2,
            "tail": 0.5,
        },
        "estimator": {"kind": "ubf", "rho": rho, "r": r, "prior_halfwidth": [1.0e-3, 1.0e-4]},
        "controller": {
            "horizon": 10,
            "cost": "incf",
            "q_yw": 1.0,
            "q_dy": 3.0,
            "q_u": 1.0e-3,
            "solver": solver,
            "robust": robust,
            "constraints": [{"kind": "output", "upper": [LIMIT]}],
        },
    }


def worst_crossing(run: ubfmpc.Run) -> tuple[float, int]:
    """The largest p − LIMIT of the true plant at steps after a feasible problem, and the number
    of steps that fell back."""
    result = run.result
    p = result.x[:, 0]
    infeasible = result.events_infeasible.astype(bool)
    # x_{k+1} answers the problem of step k
    feasible_next = np.concatenate([[True], ~infeasible[:-1]])
    return float(np.max(p[feasible_next] - LIMIT)), int(infeasible.sum())


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["qr", "riccati"])
def test_tube_keeps_the_true_output_within_its_limit_and_none_does_not(solver):
    crossed_none, crossed_tube, fallbacks = 0, [], 0
    for seed in SEEDS:
        tube = ubfmpc.run(double_integrator("tube", solver), seed=seed)
        none = ubfmpc.run(double_integrator("none", solver), seed=seed)
        assert tube.status == none.status == "complete", (tube.error, none.error)
        worst, fell_back = worst_crossing(tube)
        crossed_tube.append(worst)
        fallbacks += fell_back
        crossed_none += worst_crossing(none)[0] > 0.0
    print(f"{solver}: none crossed in {crossed_none}/{len(SEEDS)} seeds; tube's largest "
          f"p − limit {max(crossed_tube):.3g} m; tube fell back at {fallbacks} steps")  # fmt: skip
    assert max(crossed_tube) <= 1e-9  # the QP's primal tolerance, far below ρ = 1e-6
    assert crossed_none >= len(SEEDS) // 2


WALL = {
    "reference": {"points": [[0, 0, 0], [0.08, 0.05, 0.10], [0.08, -0.06, -0.10]]},
    "plant": {"integrator": {"method": "discrete"}, "process_noise": [1.0e-6] * 6},
    "controller": {
        "constraints": [{"kind": "output", "upper": [0.08, float("inf"), float("inf")]}]
    },
}


@pytest.mark.slow
def test_the_robot_on_the_discrete_plant_keeps_a_wall_with_tube():
    """The robot's first two segments, the second along the wall x_TCP ≤ 0.08 m where the
    reference runs, on the discrete plant with process noise within ρ, UBF: ``tube`` never lets
    the true tool point cross the wall at a feasible step over 6 seeds; ``none`` crosses in
    most of them (the corridor study, configs/studies/corridor.yaml, runs 10 seeds of each)."""
    crossed_none = 0
    for seed in range(6):
        runs = {
            robust: ubfmpc.run(
                "configs/exp1.yaml", set={**WALL, "controller.robust": robust}, seed=seed
            )
            for robust in ("none", "tube")
        }
        for run in runs.values():
            assert run.status == "complete", run.error
        x_tcp = runs["tube"].result.x[:, 0]
        infeasible = runs["tube"].result.events_infeasible.astype(bool)
        feasible_next = np.concatenate([[True], ~infeasible[:-1]])
        assert np.max(x_tcp[feasible_next]) <= 0.08 + 1e-12, seed
        crossed_none += bool(runs["none"].metrics["constraint_violated_steps"][0])
    assert crossed_none >= 4
