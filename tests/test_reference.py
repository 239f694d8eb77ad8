"""Turning-point trajectories: timing, rest at the points, C² continuity, Experiment II hold."""

import numpy as np
import pytest

from ubfmpc.config import load_config, reference_of
from ubfmpc.reference import build_reference, quintic

POINTS = np.array(load_config("configs/exp1.yaml").reference.points)


def test_default_experiment_one_lasts_twelve_seconds() -> None:
    ref = reference_of(load_config("configs/exp1.yaml"))
    assert ref.t.shape == (1201,)
    assert ref.t[-1] == pytest.approx(12.0)
    assert ref.hold_start is None


def test_path_passes_each_point_at_rest() -> None:
    ref = build_reference(POINTS, 0.01, 2.0, 0.2, 0.5, 0.5)
    np.testing.assert_allclose(ref.arrivals, 0.5 + 2.0 + np.arange(5) * 2.2)
    for j, t_arr in enumerate(ref.arrivals, start=1):
        k = round(t_arr / 0.01)
        np.testing.assert_allclose(ref.w[k], POINTS[j], atol=1e-15)
        np.testing.assert_allclose(ref.w_dot[k], 0.0, atol=1e-15)
        np.testing.assert_allclose(ref.w_ddot[k], 0.0, atol=1e-12)
    np.testing.assert_array_equal(ref.w[0], POINTS[0])


def test_quintic_derivatives_match_finite_differences() -> None:
    tau = np.linspace(0.01, 0.99, 50)
    eps = 1e-6
    _, ds, dds = quintic(tau)
    np.testing.assert_allclose(
        ds, (quintic(tau + eps)[0] - quintic(tau - eps)[0]) / (2 * eps), atol=1e-8
    )
    np.testing.assert_allclose(
        dds, (quintic(tau + eps)[1] - quintic(tau - eps)[1]) / (2 * eps), atol=1e-7
    )
    np.testing.assert_allclose(quintic(np.array([0.0, 1.0]))[0], [0.0, 1.0])


@pytest.mark.parametrize("Ts", [1e-3, 5e-4])
def test_continuous_in_position_velocity_and_acceleration(Ts: float) -> None:
    """Sample-to-sample jumps shrink with Ts: no step in w, ẇ or ẅ (peak jerk 60·Δψ/T² = 3)."""
    ref = build_reference(POINTS, Ts, 2.0, 0.2, 0.5, 0.5)
    for arr, bound in ((ref.w, 0.2), (ref.w_dot, 0.3), (ref.w_ddot, 3.5)):
        jump = np.abs(np.diff(arr, axis=0)).max()
        assert jump <= bound * Ts, (jump, bound * Ts)
    # the sampled derivatives are those of the sampled positions
    np.testing.assert_allclose(np.gradient(ref.w, Ts, axis=0)[1:-1], ref.w_dot[1:-1], atol=1e-5)


def test_experiment_two_stops_and_holds() -> None:
    ref = reference_of(load_config("configs/exp2.yaml"))
    assert ref.hold_start == pytest.approx(2.5)
    assert ref.t[-1] == pytest.approx(2.5 + 4.0)
    held = ref.t >= ref.hold_start - 1e-12
    np.testing.assert_allclose(ref.w[held], np.tile(POINTS[1], (held.sum(), 1)), atol=1e-15)


def test_preview_repeats_last_point() -> None:
    ref = build_reference(POINTS, 0.01, 2.0, 0.2, 0.5, 0.5)
    T = ref.t.shape[0]
    W = ref.preview(T - 3, 10)
    assert W.shape == (10, 3)
    np.testing.assert_array_equal(W[0], ref.w[T - 2])
    np.testing.assert_array_equal(W[1:], np.tile(ref.w[T - 1], (9, 1)))
    np.testing.assert_array_equal(ref.preview(0, 10), ref.w[1:11])
