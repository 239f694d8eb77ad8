"""The robot's trajectories are bit-identical to those of ubfmpc 0.1 (before the plant contract).

The hashes were recorded with the code of commit f5ab940 (the last before the loop took its
plant through the contract) on the same numpy/scipy/numba wheels; they cover x, y, u, x̂, the box,
the archived models A, B and the cost J of short Experiment II runs: every estimator, the joint
UBF update, and the linear-like discrete plant with process noise (which draws from the run's
generator before the measurement noise does).
"""

import hashlib

import pytest

from ubfmpc.config import load_config
from ubfmpc.experiment import run_experiment
from ubfmpc.loop import RunResult

SHORT = ["reference.hold=0.5", "reference.segment_time=0.6", "reference.lead_in=0.1", "seed=5"]
DISCRETE = [
    "plant.integrator.method=discrete",
    "plant.process_noise=[1e-7,1e-7,1e-7,1e-6,1e-6,1e-6]",
]
RECORDED = {
    ("ubf", "paper"): "66b69aa8a8fcb272b5258b12db7e5c2f4c030c32a90d34d8cec9e658624c579a",
    ("ubf", "joint"): "a887ccfafa213d253f9f8a573eac967a851a8858507fba5533010a884cce9bd4",
    ("ubf", "discrete"): "95726e729b0240f18fc748b7eae8ad4df9ea94267f8d6370e7dcb5806e1d42b6",
    ("win", "paper"): "34d2f39d974761a73bfcb451a4ffd046d1a81247b0b7ea663b8ea728d2baaedd",
    ("win", "discrete"): "47ede95c720603eeea2d08c92f439195e0ee5a8f26428c6711d0f86b2fcb6e6f",
    ("kf", "paper"): "7bae7c396f27f46f27d688e5efd4cfa8c41aff510e1e3e4f849ca91350a1f082",
    ("kf", "discrete"): "9ff3dc7ee655175d57ddac4e2b48d6a16f6b09bb8b2ca59805ca27ca896df3c8",
}
VARIANTS = {"paper": [], "joint": ["estimator.ubf.update=joint"], "discrete": DISCRETE}
HIGHS = ["estimator.win.solver=highs"]
"""WIN's runs of 0.1 used HiGHS (the default LP solver then); its hashes pin that path."""


def _digest(r: RunResult) -> str:
    h = hashlib.sha256()
    for a in (r.x, r.y, r.u, r.x_hat, r.x_lo, r.x_hi, r.A, r.B, r.cost_J):
        h.update(a.tobytes())
    return h.hexdigest()


@pytest.mark.slow
@pytest.mark.parametrize(("estimator", "variant"), list(RECORDED))
def test_robot_runs_are_bit_identical_to_the_recorded_ones(estimator: str, variant: str) -> None:
    cfg = load_config(
        "configs/exp2.yaml",
        [*SHORT, f"estimator.kind={estimator}", *VARIANTS[variant], *HIGHS],
    )
    assert _digest(run_experiment(cfg)) == RECORDED[(estimator, variant)]
