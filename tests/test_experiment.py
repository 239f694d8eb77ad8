"""The closed loop (docs/architecture.md) and its figures of merit (docs/archive.md)."""

import numpy as np
import pytest

from ubfmpc.config import load_config, reference_of
from ubfmpc.estimators import Estimate
from ubfmpc.experiment import run_experiment
from ubfmpc.loop import RunResult
from ubfmpc.metrics import compute_metrics
from ubfmpc.paper import TABLE1
from ubfmpc.plants.pkm4rrr import C_OUT

SHORT = ["reference.hold=0.5"]  # Exp. II shortened: 0.5 s rest, 2 s move, 0.5 s hold


def _arrays(r: RunResult) -> dict[str, np.ndarray]:
    out = {k: getattr(r, k) for k in ("t", "w", "x", "y", "x_hat", "x_lo", "x_hi", "u", "A", "B")}
    out["cost"] = r.cost_J
    out["events"] = r.events_empty
    return out


@pytest.fixture(scope="module")
def exp1_ubf_incf() -> tuple[RunResult, dict]:
    cfg = load_config("configs/exp1.yaml")
    result = run_experiment(cfg)
    return result, compute_metrics(result, cfg.sampling_period)


def test_same_config_and_seed_give_bit_identical_results() -> None:
    cfg = load_config("configs/exp2.yaml", [*SHORT, "seed=3"])
    a, b = run_experiment(cfg), run_experiment(cfg)
    for name, arr in _arrays(a).items():
        assert np.array_equal(arr, _arrays(b)[name], equal_nan=True), name
    other = run_experiment(load_config("configs/exp2.yaml", [*SHORT, "seed=4"]))
    assert not np.array_equal(a.y, other.y)


def test_recorded_arrays_follow_the_archive_shapes() -> None:
    cfg = load_config("configs/exp2.yaml", SHORT)
    r = run_experiment(cfg)
    T = reference_of(cfg).t.shape[0]
    assert r.status == "complete" and r.steps == T
    shapes = {"x": (T, 6), "y": (T, 3), "u": (T, 4), "A": (T, 6, 6), "B": (T, 6, 4), "w": (T, 3)}
    for name, shape in shapes.items():
        assert getattr(r, name).shape == shape
    assert np.all(np.isfinite(r.x)) and np.all(np.isfinite(r.u))
    # y_k = C x_k + n_k with |n_k| ≤ r_true
    assert np.all(np.abs(r.y - r.x @ C_OUT.T) <= 1e-3)
    # step 2 (eq. 30) used the estimate: A_k at rest is the double integrator
    np.testing.assert_allclose(r.A[0][:3, 3:], 0.01 * np.eye(3), atol=1e-12)
    assert set(r.timing) == {"model", "controller", "plant", "estimator"}


def test_noise_free_exact_state_feedback_tracks_closely() -> None:
    """No noise, the controller sees x: the error is the MPC's lag alone (robot.md §10: ≈0.5 mm)."""
    cfg = load_config("configs/exp1.yaml", ["sensor.noise_bound=[0, 0, 0]", "controller.cost=stcf"])
    r = run_experiment(cfg, state_feedback=True)
    m = compute_metrics(r, cfg.sampling_period)
    assert np.all(m["rmse_y_true"][:2] < 0.7e-3), m["rmse_y_true"]
    assert m["rmse_y_true"][2] < 0.5e-3
    np.testing.assert_array_equal(m["rmse_y"], m["rmse_y_true"])  # no noise: y = C x


def test_experiment_one_ubf_incf_within_factor_two_of_table_one(exp1_ubf_incf) -> None:
    """Paper Table I (UBF & InCF): (1.01, 0.94, 0.71)·1e-3; measured-noise floor 0.58e-3."""
    result, m = exp1_ubf_incf
    assert result.status == "complete"
    paper = np.array(TABLE1[("ubf", "incf")])
    ratio = m["rmse_y"] / paper
    assert np.all((ratio > 0.5) & (ratio < 2.0)), m["rmse_y"]
    assert np.all(m["rmse_y"] > 0.577e-3 * 0.95)  # above the RMS of U(−1e-3, 1e-3)


def test_nonlinear_plant_enclosure_is_reported(exp1_ubf_incf) -> None:
    """With the real plant the box may lose the state (model mismatch); the rate says how often."""
    result, m = exp1_ubf_incf
    inside = (result.x_lo <= result.x) & (result.x <= result.x_hi)
    np.testing.assert_array_equal(m["enclosure_rate"], inside.mean(axis=0))
    assert m["empty_events"] == result.events_empty.sum()
    assert np.all(m["enclosure_rate"][:2] > 0.95)


def test_without_model_mismatch_the_ubf_box_holds_the_true_state() -> None:
    """Plant = the estimator's own discrete model at the true state, true bounds: the box is a
    guaranteed enclosure (docs/estimators.md §2.6) and no intersection is empty."""
    cfg = load_config(
        "configs/exp1.yaml",
        [
            "plant.integrator.method=discrete",
            "plant.process_noise=[1e-6, 1e-6, 1e-6, 1e-6, 1e-6, 1e-6]",
            "reference.points=[[0, 0, 0], [0.08, 0.05, 0.1], [0.08, -0.06, -0.1]]",
        ],
    )
    r = run_experiment(cfg, state_feedback=True)
    assert r.status == "complete"
    inside = (r.x_lo <= r.x) & (r.x <= r.x_hi)
    assert inside.all(), np.argwhere(~inside)[:5]
    assert r.events_empty.sum() == 0


def test_metrics_against_direct_formulas(exp1_ubf_incf) -> None:
    result, m = exp1_ubf_incf
    e = result.y[1:] - result.w[1:]
    np.testing.assert_allclose(m["rmse_y"], np.sqrt((e**2).sum(axis=0) / e.shape[0]))
    du = result.u[1:] - result.u[:-1]
    np.testing.assert_allclose(m["du_rms"], np.sqrt((du**2).mean(axis=0)))
    assert np.all(np.isnan(m["hold_p2p"]))
    assert m["real_time_factor"] == pytest.approx(0.01 / m["step_median"])


def test_hold_metrics_on_experiment_two() -> None:
    cfg = load_config("configs/exp2.yaml", ["reference.hold=2.0"])
    r = run_experiment(cfg)
    hold_start = reference_of(cfg).hold_start
    m = compute_metrics(r, cfg.sampling_period, hold_start)
    mask = r.t >= hold_start + 1.0 - 1e-9
    y_true = r.x[mask] @ C_OUT.T
    np.testing.assert_allclose(m["hold_p2p"], y_true.max(axis=0) - y_true.min(axis=0))
    np.testing.assert_allclose(m["hold_std"], y_true.std(axis=0))
    assert np.all(m["hold_p2p"] < 3e-3)


def test_numerical_fault_ends_the_run_as_failed() -> None:
    """A raise policy with an absurdly small r: the first inconsistent measurement stops the run."""
    cfg = load_config(
        "configs/exp2.yaml",
        [*SHORT, "estimator.r=[1e-9, 1e-9, 1e-9]", "estimator.ubf.on_empty=raise"],
    )
    r = run_experiment(cfg)
    assert r.status == "failed"
    assert r.error.startswith("step ") and "EmptyIntersection" in r.error
    assert r.steps < r.t.shape[0]
    assert np.all(np.isnan(r.x[r.steps + 1 :]))


def test_each_step_wires_the_loop_of_design_section_one() -> None:
    """Replay the closed loop (docs/architecture.md) from the record: A_k is the model at x̂_k
    (step 2), u_k the MPC's move from x̂_k with A_k, B_k and the preview (step 3), x̂_{k+1} the
    estimator fed u_k, A_k, B_k and y_{k+1} (step 6) — recomputed independently, bit for bit."""
    from ubfmpc.config import estimator_settings, mpc_settings
    from ubfmpc.discretize import zoh
    from ubfmpc.estimators import make_estimator
    from ubfmpc.mpc import MPC
    from ubfmpc.plants.pkm4rrr import PKM, PKMParams

    cfg = load_config("configs/exp2.yaml", SHORT)
    r = run_experiment(cfg)
    robot, ref = PKM(PKMParams(**cfg.plant.params)), reference_of(cfg)
    mpc = MPC(mpc_settings(cfg), C_OUT, 4)
    est = make_estimator("ubf", estimator_settings(cfg))
    np.testing.assert_array_equal(est.initial().x_hat, r.x_hat[0])
    for k in range(r.steps - 1):
        A, B = zoh(*robot.linear_like(r.x_hat[k]), cfg.sampling_period)
        np.testing.assert_array_equal(A, r.A[k])
        np.testing.assert_array_equal(B, r.B[k])
        sol = mpc.solve(A, B, Estimate.point(r.x_hat[k]), ref.preview(k, cfg.controller.horizon))
        np.testing.assert_array_equal(sol.u, r.u[k])
        np.testing.assert_array_equal(est.step(r.u[k], A, B, r.y[k + 1]).x_hat, r.x_hat[k + 1])


def test_hold_statistics_need_two_samples_after_settling() -> None:
    """A hold of 1 s leaves one sample after the 1 s of settling: no spread to judge (NaN)."""
    cfg = load_config("configs/exp2.yaml", ["reference.hold=1.0"])
    r = run_experiment(cfg)
    m = compute_metrics(r, cfg.sampling_period, reference_of(cfg).hold_start)
    assert np.all(np.isnan(m["hold_p2p"])) and np.all(np.isnan(m["hold_std"]))


def test_the_mpc_solver_that_ran_is_recorded_and_archived(tmp_path) -> None:
    """controller.solver: auto keeps the paper's QR at N = 10 and takes the Riccati solver above
    it; the archive says which one ran. Riccati with u_max is a valid config (issue 19)."""
    from ubfmpc.api import load
    from ubfmpc.api import run as api_run

    short = load_config("configs/exp2.yaml", [*SHORT, "controller.horizon=20"])
    long_run = api_run(short)
    assert long_run.result.mpc_solver == "riccati"
    qr_run = api_run(short, set={"controller.solver": "qr"})
    assert qr_run.result.mpc_solver == "qr"
    # the same minimiser: the first moves agree to rounding over the whole run
    scale = np.max(np.abs(qr_run.u))
    assert np.max(np.abs(long_run.u - qr_run.u)) <= 1e-6 * scale
    long_run.save(tmp_path / "r.h5")
    (stored,) = load(tmp_path / "r.h5")
    assert stored.result.mpc_solver == "riccati"
    assert run_experiment(load_config("configs/exp2.yaml", SHORT)).mpc_solver == "qr"
    bounded = load_config("configs/exp2.yaml", ["controller.solver=riccati", "controller.u_max=5"])
    assert bounded.controller.solver == "riccati"  # the Riccati keeps input bounds (issue 19)


def test_a_run_limits_blas_to_one_thread_unless_the_user_set_it(monkeypatch) -> None:
    """Inside a run OpenBLAS/MKL pools are at one thread; a user's OPENBLAS_NUM_THREADS wins."""
    from threadpoolctl import threadpool_info

    from ubfmpc import experiment

    def blas_threads() -> set[int]:
        return {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}

    for var in experiment.THREAD_VARIABLES:
        monkeypatch.delenv(var, raising=False)
    before = blas_threads()
    with experiment.single_threaded_blas():
        assert blas_threads() == {1}
    assert blas_threads() == before
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "2")
    with experiment.single_threaded_blas():
        assert blas_threads() == before


def test_a_cold_kernel_cache_is_detected_and_said(tmp_path, monkeypatch) -> None:
    """The first run on a machine compiles the kernels (≈ 50 s): the command line says so
    instead of sitting silently at step 0; a warm cache says nothing."""
    from typer.testing import CliRunner

    from ubfmpc import kernels
    from ubfmpc.cli import app

    kernels.warm()  # whatever the state before: compiled and cached now
    assert kernels.cache_is_warm()
    monkeypatch.setattr(kernels, "_index_file", lambda kernel: tmp_path / "missing.nbi")
    assert not kernels.cache_is_warm()
    args = ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--no-plot", *(
        a for s in SHORT for a in ("--set", s))]  # fmt: skip
    res = CliRunner().invoke(app, args)
    assert res.exit_code == 0 and kernels.COLD_CACHE_NOTE in res.stderr
