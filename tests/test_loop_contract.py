"""What the closed loop hands the controller: the estimate record (x̂ and its set) and u_{k−1}."""

import dataclasses

import numpy as np

from helpers import EXP2, SHORT
from ubfmpc.config import load_config, loop_setup
from ubfmpc.loop import simulate
from ubfmpc.sets import Box, Ellipsoid


class Spy:
    """An MPC that records what each call receives, and answers as the wrapped one."""

    def __init__(self, mpc):
        self.mpc, self.calls = mpc, []
        self.N, self.settings = mpc.N, mpc.settings
        self.solver_name, self.SUPPORTS = mpc.solver_name, mpc.SUPPORTS

    def solve(self, A, B, estimate, W, u_prev=None):
        self.calls.append((estimate, None if u_prev is None else u_prev.copy()))
        return self.mpc.solve(A, B, estimate, W, u_prev)


def _spied_run(kind: str, state_feedback: bool = False):
    cfg = load_config(EXP2, [*SHORT, f"estimator.kind={kind}"])
    setup = loop_setup(cfg)
    spy = Spy(setup.mpc)
    result = simulate(
        dataclasses.replace(setup, mpc=spy), np.random.default_rng(0), state_feedback=state_feedback
    )
    return spy.calls, result


def test_the_controller_sees_the_estimate_and_the_previous_input():
    for kind, kind_of_set in (("ubf", Box), ("kf", Ellipsoid)):
        calls, r = _spied_run(kind)
        assert len(calls) == r.steps
        for k, (estimate, u_prev) in enumerate(calls):
            assert isinstance(estimate.set, kind_of_set) or k == 0  # k = 0: the prior box
            np.testing.assert_array_equal(estimate.x_hat, r.x_hat[k])
            np.testing.assert_array_equal(estimate.x_lo, r.x_lo[k])
            np.testing.assert_array_equal(estimate.x_hi, r.x_hi[k])
            # u_{−1} = 0, then the input applied one step earlier
            np.testing.assert_array_equal(u_prev, np.zeros(r.u.shape[1]) if k == 0 else r.u[k - 1])


def test_under_state_feedback_the_controller_sees_the_true_state_as_a_point():
    calls, r = _spied_run("ubf", state_feedback=True)
    for k, (estimate, _) in enumerate(calls):
        np.testing.assert_array_equal(estimate.x_hat, r.x[k])
        np.testing.assert_array_equal(estimate.set.hull().lo, r.x[k])
        np.testing.assert_array_equal(estimate.set.hull().hi, r.x[k])
