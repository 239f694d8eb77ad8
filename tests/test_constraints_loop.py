"""Constraints in the closed loop: what each step's MPCSolution says (infeasible, active,
iterations) is recorded and archived, a run that fell back carries a warning and exits 0, and
the figures of merit judge the TRUE plant (applied inputs, the true state, C x — not the
estimate, not the measurement) by the constraints' own rows (StageRows.values/violation).

Tests marked ``needs_qp`` run constraints that only the constrained solvers keep (issue 19's
condensed QP and structured IPM); they are skipped until those solvers support them.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from typer.testing import CliRunner

from helpers import EXP2, SHORT
from ubfmpc import load, metrics_table
from ubfmpc.archive import load_result, write_single_run
from ubfmpc.cli import app
from ubfmpc.config import load_config, loop_setup, reference_of
from ubfmpc.estimators import Estimate
from ubfmpc.health import run_warnings
from ubfmpc.loop import TIMING_PARTS, RunResult, simulate
from ubfmpc.metrics import component_names, compute_metrics, constraint_metrics, true_rows
from ubfmpc.mpc import MPC
from ubfmpc.mpc.constraints import InputBox, InputRate, OutputBound, Soft, StateBound
from ubfmpc.plants.base import PlantInfo

needs_qp = pytest.mark.skipif(
    OutputBound not in MPC.SUPPORTS,
    reason="needs the constrained condensed solver (issue 19: output constraints on qr)",
)

TORQUE = [*SHORT, "controller.u_max=0.15"]  # binds on the short Exp. II's fast segment


class Flagging:
    """An MPC that answers as the wrapped one, but says step k's hard problem was infeasible
    for k in ``infeasible`` and its solver unconverged for k in ``capped``, flags constraint c
    active at steps with k % (c + 2) == 0, and reports k iterations at step k."""

    def __init__(self, mpc, infeasible, capped=()):
        self.mpc, self.infeasible, self.capped, self.k = mpc, set(infeasible), set(capped), 0
        self.N, self.settings = mpc.N, mpc.settings
        self.solver_name, self.SUPPORTS = mpc.solver_name, mpc.SUPPORTS

    def solve(self, A, B, estimate, W, u_prev=None):
        sol = self.mpc.solve(A, B, estimate, W, u_prev)
        count = len(self.settings.constraints)
        active = np.array([self.k % (c + 2) == 0 for c in range(count)], dtype=bool)
        flagged = dataclasses.replace(
            sol,
            infeasible=self.k in self.infeasible,
            active=active,
            iterations=self.k,
            converged=self.k not in self.capped,
        )
        self.k += 1
        return flagged


def _flagged_run(infeasible=(), overrides=TORQUE, capped=()) -> RunResult:
    cfg = load_config(EXP2, overrides)
    setup = loop_setup(cfg)
    mpc = Flagging(setup.mpc, infeasible, capped)
    return simulate(dataclasses.replace(setup, mpc=mpc), np.random.default_rng(0))


def test_each_steps_solution_is_recorded_per_step() -> None:
    r = _flagged_run(infeasible=(3, 7, 8))
    T = r.n_steps
    assert r.status == "complete"
    np.testing.assert_array_equal(np.flatnonzero(r.events_infeasible), [3, 7, 8])
    assert r.events_infeasible.shape == (T,) and r.events_infeasible.dtype == np.int64
    assert r.active.shape == (T, 1) and r.active.dtype == bool
    np.testing.assert_array_equal(r.active[:, 0], np.arange(T) % 2 == 0)
    np.testing.assert_array_equal(r.iterations, np.arange(T))
    assert r.unconverged.shape == (T,) and not r.unconverged.any()
    (box,) = r.constraints
    assert isinstance(box, InputBox) and float(box.upper) == 0.15


def test_a_run_without_constraints_records_no_constraint_data() -> None:
    r = _flagged_run(overrides=SHORT)
    assert r.constraints == () and r.active is None and r.iterations is None
    assert r.unconverged is None
    assert not r.events_infeasible.any()
    assert constraint_metrics(r) == {}
    assert not any(m.startswith(("constraint", "infeasible")) for m in compute_metrics(r, 0.01))


def test_the_constraint_records_round_trip_through_the_archive(tmp_path: Path) -> None:
    r = dataclasses.replace(
        _flagged_run(infeasible=(2,), capped=(4, 5)),
        constraints=(
            InputBox(np.array(-0.5), np.array(0.5)),
            OutputBound(np.array([-1.0, -np.inf, -2.0]), np.array([1.0, np.inf, 2.0]),
                        Soft(1e3, 2.0), relative=True),
            InputRate(np.array([-0.1]), np.array([np.inf])),
            StateBound(np.array([-3.0]), np.array([3.0])),
        ),
        u_prev=np.array([0.1, -0.2, 0.3, -0.4]),
    )  # fmt: skip
    r = dataclasses.replace(r, active=np.tile(r.active, (1, 4)))
    path = tmp_path / "run.h5"
    rid = write_single_run(path, r, config={"name": "x"}, metrics={})
    with h5py.File(path, "r") as f:
        g = f["runs"][rid]
        assert g["events/infeasible"].dtype == np.int64
        assert g["constraints/active"].dtype == np.uint8
        assert g["constraints/unconverged"].dtype == np.uint8
        assert g["constraints/active"].shape == (r.n_steps, 4)
        items = json.loads(g.attrs["constraints"])
        assert items[1] == {"kind": "output", "lower": [-1.0, None, -2.0],
                            "upper": [1.0, None, 2.0], "relative": True,
                            "soft": {"weight": 1e3, "quadratic": 2.0}}  # fmt: skip
    back = load_result(path, rid)
    for name in ("events_infeasible", "active", "iterations", "unconverged", "u_prev"):
        np.testing.assert_array_equal(getattr(back, name), getattr(r, name), err_msg=name)
    assert back.active.dtype == bool and back.unconverged.dtype == bool
    np.testing.assert_array_equal(np.flatnonzero(back.unconverged), [4, 5])
    for a, b in zip(back.constraints, r.constraints, strict=True):  # scalars come back as (1,)
        assert type(a) is type(b) and a.soft == b.soft
        np.testing.assert_array_equal(a.lower, np.broadcast_to(b.lower, a.lower.shape))
        np.testing.assert_array_equal(a.upper, np.broadcast_to(b.upper, a.upper.shape))
    assert back.constraints[1].relative


def test_a_run_that_fell_back_carries_a_warning() -> None:
    r = _flagged_run(infeasible=(4, 5))
    (line,) = [w for w in run_warnings(r, r.config) if "infeasible" in w]
    assert line.startswith("the hard constraints were infeasible at 2 of ")
    assert not [w for w in run_warnings(_flagged_run(), r.config) if "infeasible" in w]
    assert compute_metrics(r, 0.01)["infeasible_steps"] == 2


# --- figures of merit on the true plant, by hand ---------------------------------------------

ONE = PlantInfo(name="lti", state_names=("p", "v"), input_names=("f",), output_names=("p",),
                state_units=("", ""), input_units=("",), output_units=("",),
                C=np.array([[1.0, 0.0]]))  # fmt: skip


def _by_hand(constraints, u_prev=None, active=None) -> RunResult:
    """A 5-step run of a plant with 2 states, 1 input, 1 output (C reads the first state); x̂ and
    y are far off the true values, so a figure that used them would be wrong."""
    T = 5
    x = np.array([[0.0, 0], [1.0, 0], [2.0, 5], [3.0, 0], [1.5, 0]])
    u = np.array([[0.0], [2.0], [-1.0], [0.5], [9.0]])  # u_4 is never applied (k = T − 1)
    w = np.array([[0.0], [0.5], [2.5], [2.5], [1.0]])
    z = np.zeros(T)
    return RunResult(
        name="h", estimator="kf", cost="incf", seed=0, config_yaml="", plant=ONE,
        t=np.arange(T) * 0.1, w=w, x=x, y=x[:, :1] + 100.0, x_hat=x + 100.0, x_lo=x - 1,
        x_hi=x + 1, u=u, A=np.zeros((T, 2, 2)), B=np.zeros((T, 2, 1)), cost_J=z,
        timing={p: z for p in TIMING_PARTS}, events_empty=np.zeros(T, dtype=np.int64),
        steps=T, events_infeasible=np.array([0, 1, 0, 0, 1]), constraints=tuple(constraints),
        config={"sensor": {"noise_bound": [0.0]}},
        u_prev=u_prev, active=active, iterations=None if active is None else np.zeros(T, int),
    )  # fmt: skip


def test_violations_are_those_of_the_true_plant() -> None:
    """Steps k = 0 … 3: applied u_k = 0, 2, −1, 0.5 (u_4 = 9 never reaches the plant), true
    outputs C x_{k+1} = 1, 2, 3, 1.5, references w_{k+1} = 0.5, 2.5, 2.5, 1."""
    active = np.array([[1, 0, 0, 1, 1], [1, 1, 0, 0, 0], [0, 0, 0, 0, 1], [0, 0, 0, 1, 0],
                       [1, 1, 1, 0, 0]], dtype=bool)  # fmt: skip
    r = _by_hand(
        [
            InputBox(np.array(-1.5), np.array(1.5)),  # u_1 = 2 by 0.5; u_4 = 9 not applied
            OutputBound(np.array([-np.inf]), np.array([2.5])),  # C x_3 = 3 by 0.5
            OutputBound(np.array([-0.4]), np.array([0.4]), relative=True),  # |C x − w|: .5 .5 .5 .5
            InputRate(np.array([-2.5]), np.array([2.5])),  # Δu = 1, 2, −3, 1.5 (u_{−1} = −1)
            StateBound(np.array([-10.0, -4.0]), np.array([10.0, 4.0])),  # v_2 = 5 by 1
        ],
        u_prev=np.array([-1.0]),
        active=active,
    )
    m = constraint_metrics(r)
    np.testing.assert_array_equal(m["constraint_violated_steps"], [1, 1, 4, 1, 1])
    np.testing.assert_allclose(m["constraint_max_violation"], [0.5, 0.5, 0.1, 0.5, 1.0])
    np.testing.assert_array_equal(m["constraint_active_steps"], [3, 2, 1, 2, 2])
    assert m["infeasible_steps"] == 2
    # u_{−1} = 0 when the run has none: the first rate is then u_0 − 0 = 0, Δu_2 = −3 stays
    rate = constraint_metrics(_by_hand([InputRate(np.array([-2.5]), np.array([2.5]))]))
    assert rate["constraint_violated_steps"][0] == 1 and rate["constraint_max_violation"][0] == 0.5
    rows = true_rows(r)
    assert rows.values.shape == rows.violation.shape == (4, rows.rows.m)
    np.testing.assert_array_equal(rows.component, [0, 0, 0, 0, 0, 1])  # v is state 1


def test_a_plan_on_its_bound_is_no_violation() -> None:
    """Rounding at a bound (a torque 1e-16 past its limit after solving) is not counted."""
    r = _by_hand([InputBox(np.array(-2.0), np.array(2.0 - 1e-15))])
    m = constraint_metrics(r)
    assert m["constraint_violated_steps"][0] == 0 and m["constraint_max_violation"][0] == 0.0
    assert component_names("constraint_violated_steps", ONE, 1) == ["0"]


# --- the CLI ---------------------------------------------------------------------------------


def test_a_constrained_run_archives_its_records_and_figures(tmp_path: Path) -> None:
    """`ubfmpc run` with a torque limit that binds: the archive holds events/infeasible, the
    constraints and the figures of merit; the hard box holds on the applied torques."""
    args = ["run", str(EXP2), "--out", str(tmp_path), "--no-plot"]
    result = CliRunner().invoke(app, [*args, *(a for s in TORQUE for a in ("--set", s))])
    assert result.exit_code == 0, result.output
    (path,) = tmp_path.glob("*.h5")
    with h5py.File(path, "r") as f:
        (g,) = f["runs"].values()
        assert "events/infeasible" in g and "constraints/active" in g
        assert json.loads(g.attrs["constraints"])[0]["kind"] == "input"
        assert g["metrics/constraint_violated_steps"][()].tolist() == [0]
        assert g["metrics/constraint_max_violation"][()].tolist() == [0.0]
        assert g["metrics/infeasible_steps"][()] == 0
        assert np.max(np.abs(g["u"][()])) <= 0.15 + 1e-12
        assert np.max(np.abs(g["u"][()])) > 0.15 - 1e-9  # it binds
    assert "constraints" in result.output  # the summary's table of the constraints
    (row,) = metrics_table(load(path)).to_dict("records")
    assert row["constraint_violated_steps[0]"] == 0 and row["infeasible_steps"] == 0


@needs_qp
def test_a_config_whose_hard_constraints_cannot_be_met_runs_to_the_end(tmp_path: Path) -> None:
    """A hard lower bound x_TCP ≥ 10 mm while the robot starts at rest at 0 (one step of torque
    moves it by about 10⁻⁵ m): the first steps are infeasible for certain; they are counted,
    the run warns, exits 0, never a traceback; the torques stay in their box."""
    sets = [*SHORT, "controller.u_max=2.0",
            "controller.constraints=[{kind: output, lower: [0.01, -.inf, -.inf]}]"]  # fmt: skip
    args = ["run", str(EXP2), "--out", str(tmp_path), "--no-plot"]
    result = CliRunner().invoke(app, [*args, *(a for s in sets for a in ("--set", s))])
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output
    assert "the hard constraints were infeasible at" in result.output
    (path,) = tmp_path.glob("*.h5")
    with h5py.File(path, "r") as f:
        (g,) = f["runs"].values()
        assert g["events/infeasible"][()].sum() == g["metrics/infeasible_steps"][()] > 0
        assert np.max(np.abs(g["u"][()])) <= 2.0 + 1e-9
    shown = CliRunner().invoke(app, ["show", str(path)])
    assert shown.exit_code == 0 and "the hard constraints were infeasible" in shown.output


def test_the_figures_mark_the_bounds_and_the_true_violations() -> None:
    """Outputs: the bound C x ≤ 2.5 as a line, a cross at t_3 where C x_3 = 3 broke it; inputs:
    the box ±1.5, a cross at t_1 (u_1 = 2); the corridor on the tracking error at ±0.4."""
    from ubfmpc.plots import plot_inputs, plot_outputs, plot_tracking_error

    r = _by_hand([InputBox(np.array(-1.5), np.array(1.5)),
                  OutputBound(np.array([-np.inf]), np.array([2.5])),
                  OutputBound(np.array([-0.4]), np.array([0.4]), relative=True)])  # fmt: skip

    def lines(fig, gid):
        return [ln for ax in fig.axes for ln in ax.get_lines() if ln.get_gid() == gid]

    outputs = plot_outputs(r)
    (bound,) = lines(outputs, "bound1")
    np.testing.assert_array_equal(bound.get_ydata(), [2.5] * 4)
    (crosses,) = lines(outputs, "violated1")
    np.testing.assert_allclose(crosses.get_xdata(), [0.3])
    np.testing.assert_array_equal(crosses.get_ydata(), [3.0])
    inputs = plot_inputs(r)
    assert sorted(ln.get_ydata()[0] for ln in lines(inputs, "bound0")) == [-1.5, 1.5]
    assert {ln.get_drawstyle() for ln in lines(inputs, "bound0")} == {"steps-post"}  # as u is
    np.testing.assert_allclose(lines(inputs, "violated0")[0].get_xdata(), [0.1])
    error = plot_tracking_error(r)
    assert sorted(ln.get_ydata()[0] for ln in lines(error, "bound2")) == [-0.4, 0.4]
    assert len(lines(error, "violated2")[0].get_xdata()) == 4  # |C x − w| = 0.5 at every step
    assert not lines(error, "bound1")  # an absolute bound is drawn on the outputs only


def test_a_step_the_interior_point_cannot_finish_is_solved_by_the_condensed_qp() -> None:
    """Exp. I at N = 40 with a hard ±1.5 mm corridor and a 0.075 N·m torque box: at one step
    the interior point stops at its iteration cap. That step is recorded, and its plan is the
    condensed QP's (replayed here through ``MPC``, the qr solver)."""
    from ubfmpc.mpc.stagewise_qp import MAX_ITERATIONS

    cfg = load_config(
        "configs/exp1.yaml",
        ["controller.horizon=40", "controller.solver=riccati",
         "controller.constraints=[{kind: input, max: 0.075}, {kind: output, relative: true, "
         "max: [1.5e-3, 1.5e-3, .inf]}]"],
    )  # fmt: skip
    setup = loop_setup(cfg)
    r = simulate(setup, np.random.default_rng(cfg.seed))
    assert r.status == "complete" and r.unconverged.any()
    assert np.all(r.iterations[r.unconverged] > MAX_ITERATIONS)  # the cap, then DAQP's
    assert not any("iteration cap" in w for w in run_warnings(r, cfg.model_dump()))
    exact = MPC(dataclasses.replace(setup.mpc.settings, solver="qr"), r.plant.C, r.plant.nu)
    ref = reference_of(cfg)
    for k in np.flatnonzero(r.unconverged):
        u_before = setup.u_prev if k == 0 else r.u[k - 1]
        est = Estimate.point(r.x_hat[k])
        plan = exact.solve(r.A[k], r.B[k], est, ref.preview(k, setup.mpc.N), u_before)
        np.testing.assert_allclose(r.u[k], plan.u, rtol=0, atol=1e-12)
