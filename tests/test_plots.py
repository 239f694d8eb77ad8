"""Figures checked by their axes and lines, never by pixels.

One short real closed-loop run (Exp. II shortened to ≈1.2 s) is shared by the module; the
comparison plots get copies of it under the paper's labels.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from ubfmpc import plots
from ubfmpc.config import load_config
from ubfmpc.experiment import run_experiment
from ubfmpc.loop import RunResult
from ubfmpc.plants.pkm4rrr import C_OUT, PKM, PKMParams

CONFIG = Path(__file__).resolve().parents[1] / "configs" / "exp2.yaml"
SHORT = ["reference.hold=0.5", "reference.segment_time=0.6", "reference.lead_in=0.1"]


@pytest.fixture(scope="module")
def run() -> tuple[RunResult, PKMParams]:
    cfg = load_config(CONFIG, SHORT)
    result = run_experiment(cfg)
    assert result.status == "complete", result.error
    return result, PKMParams(**cfg.plant.params)


def _line(ax, gid: str):
    found = [ln for ln in ax.get_lines() if ln.get_gid() == gid]
    assert len(found) == 1, f"expected one line with gid {gid!r}, got {len(found)}"
    return found[0]


def _data_axes(fig: Figure):
    return [ax for ax in fig.axes if ax.get_lines() or ax.collections]


def _outputs_columns(fig: Figure):
    """The outputs figure's axes: the whole run (with a y label) and the zooms (without)."""
    whole = [ax for ax in fig.axes if ax.get_ylabel()]
    zooms = [ax for ax in fig.axes if ax.get_lines() and not ax.get_ylabel()]
    return whole, zooms


def test_outputs_axes_units_and_reference(run):
    result, _ = run
    fig = plots.plot_outputs(result)
    axes, zooms = _outputs_columns(fig)
    assert len(axes) == len(zooms) == 3
    for ax, unit in zip(axes, ("[mm]", "[mm]", "[mrad]"), strict=True):
        assert unit in ax.get_ylabel()
    assert "[s]" in axes[-1].get_xlabel()
    for i, (ax, az) in enumerate(zip(axes, zooms, strict=True)):
        for a in (ax, az):
            ref = _line(a, "reference")
            np.testing.assert_array_equal(ref.get_xdata(), result.t)
            np.testing.assert_allclose(ref.get_ydata(), 1e3 * result.w[:, i], rtol=0, atol=1e-12)
            assert ref.get_linestyle() == "--"
            assert to_rgba(ref.get_color()) == to_rgba(plots.PAPER_COLOURS["reference"])
            np.testing.assert_allclose(_line(a, "true").get_ydata(), 1e3 * result.x[:, i])
        k = np.searchsorted(result.t, _line(az, "measured").get_xdata())
        np.testing.assert_allclose(_line(az, "measured").get_ydata(), 1e3 * result.y[k, i])


def test_outputs_measured_y_visible_in_its_zoom(run):
    """The measured y is drawn where it can be seen: in a zoom beside each output, on top of
    C x, at a scale where its scatter about C x takes a third of the height at least (on the
    whole run's scale, 1 mm of noise was 1 % of it, under the line width); the zoomed stretch
    is shaded on the whole run's axes."""
    result, _ = run
    fig = plots.plot_outputs(result)
    axes, zooms = _outputs_columns(fig)
    for i, (ax, az) in enumerate(zip(axes, zooms, strict=True)):
        assert not [ln for ln in ax.get_lines() if ln.get_gid() == "measured"]
        measured = _line(az, "measured")
        assert measured.get_zorder() > _line(az, "true").get_zorder()
        assert measured.get_linestyle() == "None" and measured.get_marker() == "."
        k = np.searchsorted(result.t, measured.get_xdata())
        scatter = np.ptp(1e3 * (result.y[k, i] - result.x[k, i]))
        lo, hi = az.get_ylim()
        assert scatter >= (hi - lo) / 3
        assert az.get_xlim() == pytest.approx((result.t[k[0]], result.t[k[-1]]))
        (span,) = [p for p in ax.patches if p.get_gid() == "zoom"]
        assert span.get_x() == pytest.approx(result.t[k[0]])
        assert span.get_x() + span.get_width() == pytest.approx(result.t[k[-1]])
    labels = [t.get_text() for lg in fig.legends for t in lg.get_texts()]
    assert {"measured y", "true C x", "reference w", "noise bound C x ± r"} <= set(labels)


def test_tracking_error_lines_band_and_rmse(run):
    result, _ = run
    fig = plots.plot_tracking_error(result)
    axes = _data_axes(fig)
    assert len(axes) == 3
    e_true = result.x @ C_OUT.T - result.w
    e_meas = result.y - result.w
    for i, ax in enumerate(axes):
        assert ("[mrad]" if i == 2 else "[mm]") in ax.get_ylabel()
        np.testing.assert_allclose(_line(ax, "error_true").get_ydata(), 1e3 * e_true[:, i])
        meas = _line(ax, "error_measured")
        np.testing.assert_allclose(meas.get_ydata(), 1e3 * e_meas[:, i])
        # eq. 31 over k = 1 … T−1, in the legend, in the displayed unit
        rmse31 = 1e3 * np.sqrt(np.mean(e_meas[1:, i] ** 2))
        assert f"{rmse31:.3g}" in meas.get_label()
        assert "eq. 31" in meas.get_label()
        # the noise band ±r = ±1 mm / mrad: a span in data y from −1 to +1 (r = 1e-3)
        (band,) = ax.patches
        assert band.get_y() == pytest.approx(-1.0)
        assert band.get_y() + band.get_height() == pytest.approx(1.0)


def test_inputs_four_stacked_shared_axes(run):
    result, _ = run
    fig = plots.plot_inputs(result)
    axes = _data_axes(fig)
    assert len(axes) == 4
    for j, ax in enumerate(axes):
        assert ax.get_ylabel() == f"u{'₁₂₃₄'[j]} [N·m]"  # unicode subscript, no mathtext
        u = _line(ax, f"u{j + 1}")
        np.testing.assert_array_equal(u.get_ydata(), result.u[:, j])
        assert u.get_drawstyle() == "steps-post"  # held over [t_k, t_k+1): ZOH
        assert ax.get_shared_x_axes().joined(ax, axes[0])
    assert not fig.legends and not any(ax.get_legend() for ax in axes)  # nothing to explain
    zoom = plots.plot_inputs(result, window=(0.2, 0.5))
    t = _line(zoom.axes[0], "u1").get_xdata()
    assert t.min() >= 0.2 - 1e-9 and t.max() <= 0.5 + 1e-9
    assert zoom.axes[-1].get_xlim() == pytest.approx((0.2, 0.5))


def test_estimate_error_form_band_and_outside_marks(run):
    result, _ = run
    # move the true state out of the box at two steps: the plot must mark exactly those
    x = result.x.copy()
    x[10, 2] = result.x_hi[10, 2] + 1e-4
    x[20, 5] = result.x_lo[20, 5] - 1e-4
    bent = dataclasses.replace(result, x=x)
    fig = plots.plot_estimate(bent)
    axes = _data_axes(fig)
    assert len(axes) == 6
    units = ("[mm]", "[mm]", "[mrad]", "[mm/s]", "[mm/s]", "[mrad/s]")
    inside = (result.x_lo <= x) & (x <= result.x_hi)
    for i, (ax, unit) in enumerate(zip(axes, units, strict=True)):
        assert unit in ax.get_ylabel()
        err = _line(ax, "error")
        np.testing.assert_allclose(err.get_ydata(), 1e3 * (result.x_hat[:, i] - x[:, i]))
        (band,) = [c for c in ax.collections if c.get_gid() == "box"]
        verts = band.get_paths()[0].vertices
        assert verts[:, 1].min() == pytest.approx(1e3 * np.min(result.x_lo[:, i] - x[:, i]))
        assert verts[:, 1].max() == pytest.approx(1e3 * np.max(result.x_hi[:, i] - x[:, i]))
        marks = _line(ax, "outside").get_xdata()
        np.testing.assert_array_equal(marks, result.t[~inside[:, i]])
    assert result.t[10] in _line(axes[2], "outside").get_xdata()
    assert result.t[20] in _line(axes[5], "outside").get_xdata()
    assert "error form" in fig.get_suptitle()


def test_estimate_labels_say_what_is_plotted(run):
    """Each panel's y label is the error it plots (ψ̂ − ψ, not ψ) in mathtext, so ψ̇'s dot is
    an accent above the letter, not a unicode combining mark set onto it; the title has two
    lines; the legend says what the red ticks are; the note on the unmeasured ψ̇ is a footnote
    naming it with its dot."""
    result, _ = run
    fig = plots.plot_estimate(_psi_dot_missed(result))
    labels = [ax.get_ylabel() for ax in _data_axes(fig)]
    assert labels == [
        "$\\hat{x} - x$ [mm]", "$\\hat{y} - y$ [mm]", "$\\hat{ψ} - ψ$ [mrad]",
        "$\\hat{\\dot{x}} - \\dot{x}$ [mm/s]", "$\\hat{\\dot{y}} - \\dot{y}$ [mm/s]",
        "$\\hat{\\dot{ψ}} - \\dot{ψ}$ [mrad/s]",
    ]  # fmt: skip
    assert fig.get_suptitle().count("\n") == 1
    (legend,) = fig.legends
    assert "true state outside the box" in [t.get_text() for t in legend.get_texts()]
    (note,) = [t for t in fig.texts if t.get_gid() == "note"]
    assert "$\\dot{ψ}$" in note.get_text() and "(unmeasured)" in note.get_text()
    texts = [*labels, fig.get_suptitle(), note.get_text()]
    assert not any("\u0307" in text for text in texts)  # no combining dot anywhere


def _platform_joints_home(params: PKMParams, pose: np.ndarray) -> np.ndarray:
    """B_i = P + R(ψ) b_i with b_i = r_p (cos β_i, sin β_i), β_i = 45°, 135°, 225°, 315°."""
    beta = np.deg2rad([45.0, 135.0, 225.0, 315.0])
    b = params.r_p * np.column_stack([np.cos(beta), np.sin(beta)])
    c, s = np.cos(pose[2]), np.sin(pose[2])
    R = np.array([[c, -s], [s, c]])
    return pose[:2] + b @ R.T


def _has_line_through(ax, pts: np.ndarray, atol: float = 1e-9) -> bool:
    for ln in ax.get_lines():
        xy = np.column_stack(ln.get_data())
        if xy.shape[0] >= pts.shape[0] and all(
            np.min(np.linalg.norm(xy - p, axis=1)) < atol for p in pts
        ):
            return True
    return False


def test_path_home_pose_wireframe_from_geometry(run):
    result, params = run
    fig = plots.plot_path(result, PKM(params))
    ax_ws, ax_path = fig.axes
    assert all("[mm]" in lab for ax in fig.axes for lab in (ax.get_xlabel(), ax.get_ylabel()))
    assert ax_ws.get_aspect() == 1.0
    home = result.x[0, :3]
    B = 1e3 * _platform_joints_home(params, home)
    assert _has_line_through(ax_ws, B)
    platform = _line(ax_ws, "platform")
    np.testing.assert_allclose(np.column_stack(platform.get_data())[:4], B, atol=1e-9)
    # frame outline through the four drive axes (±b, ±b), closed
    A = 1e3 * params.b * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    frame = np.column_stack(_line(ax_ws, "frame").get_data())
    np.testing.assert_allclose(frame, np.vstack([A, A[:1]]))
    # each arm: A_i, elbow at distance l1, platform joint at distance l2 from the elbow
    for i in range(4):
        arm = np.column_stack(_line(ax_ws, f"arm{i + 1}").get_data()) / 1e3
        np.testing.assert_allclose(arm[0], A[i] / 1e3)
        assert np.linalg.norm(arm[1] - arm[0]) == pytest.approx(params.l1)
        assert np.linalg.norm(arm[2] - arm[1]) == pytest.approx(params.l2)
        np.testing.assert_allclose(arm[2], B[i] / 1e3, atol=1e-12)
    for ax in (ax_ws, ax_path):
        ref = _line(ax, "reference")
        np.testing.assert_allclose(np.column_stack(ref.get_data()), 1e3 * result.w[:, :2])
        assert to_rgba(ref.get_color()) == to_rgba(plots.PAPER_COLOURS["reference"])
        np.testing.assert_allclose(_line(ax, "true").get_xdata(), 1e3 * result.x[:, 0])


def test_path_chosen_pose(run):
    result, params = run
    k = result.n_steps // 2
    fig = plots.plot_path(result, PKM(params), pose_index=k)
    B = 1e3 * _platform_joints_home(params, result.x[k, :3])
    assert _has_line_through(fig.axes[0], B, atol=1e-6)
    np.testing.assert_allclose(_line(fig.axes[0], "tcp").get_xydata()[0], 1e3 * result.x[k, :2])


def test_plot_drawing_of_the_robot_on_given_axes():
    params = PKMParams()

    fig = Figure()
    ax = fig.add_subplot()
    pose = np.array([0.02, -0.01, 0.05])
    art = plots.plot_drawing(ax, PKM(params).drawing(pose))
    assert [f"arm{i}" in art for i in range(1, 5)] == [True] * 4
    np.testing.assert_allclose(
        art["platform"].get_xydata()[:4], _platform_joints_home(params, pose), atol=1e-12
    )
    assert len(art["drives"].get_xdata()) == 4 and art["drives"].get_marker() == "o"
    assert len(art["elbows"].get_xdata()) == 4


def _one_run_figures(result: RunResult, params: PKMParams) -> dict[str, Figure]:
    return {
        "outputs": plots.plot_outputs(result),
        "error": plots.plot_tracking_error(result),
        "inputs": plots.plot_inputs(result),
        "estimate": plots.plot_estimate(result),
        "estimate with its note": plots.plot_estimate(_psi_dot_missed(result)),
        "path": plots.plot_path(result, PKM(params)),
    }


def _psi_dot_missed(result: RunResult) -> RunResult:
    """``result`` with the true ψ̇ moved out of its box at one step (the estimate's note)."""
    x = result.x.copy()
    x[20, 5] = result.x_lo[20, 5] - 1e-4
    return dataclasses.replace(result, x=x)


def test_one_run_figures_fixed_margins_clip_and_overlap_nothing(run):
    """The one-run figures have fixed margins instead of constrained layout: after drawing,
    every axes with its tick labels and axis labels, the suptitle and the figure legends lie
    inside the figure, and none of them overlaps another (pixel tolerance 1)."""
    result, params = run
    for kind, fig in _one_run_figures(result, params).items():
        fig.canvas.draw()
        renderer = fig.canvas.get_renderer()
        page = fig.bbox.padded(1.0)
        boxes = [(f"axes {j}", ax.get_tightbbox(renderer)) for j, ax in enumerate(fig.axes)]
        boxes.append(("suptitle", fig._suptitle.get_window_extent(renderer)))  # no public getter
        boxes += [(f"legend {j}", lg.get_window_extent()) for j, lg in enumerate(fig.legends)]
        notes = [tx for tx in fig.texts if tx is not fig._suptitle]  # the suptitle is one
        boxes += [(f"text {j}", tx.get_window_extent(renderer)) for j, tx in enumerate(notes)]
        for name, box in boxes:
            assert page.x0 <= box.x0 and box.x1 <= page.x1, f"{kind}: {name} clipped in x"
            assert page.y0 <= box.y0 and box.y1 <= page.y1, f"{kind}: {name} clipped in y"
        for j, (name_a, a) in enumerate(boxes):
            for name_b, b in boxes[j + 1 :]:
                overlap = min(a.x1, b.x1) - max(a.x0, b.x0), min(a.y1, b.y1) - max(a.y0, b.y0)
                assert min(overlap) <= 1.0, f"{kind}: {name_a} overlaps {name_b}"


def test_save_run_figures_writes_exactly_five_pngs(run, tmp_path):
    result, params = run
    out = tmp_path / "figs"
    paths = plots.save_run_figures(result, PKM(params), out, "r1")
    kinds = ("outputs", "error", "inputs", "estimate", "path")
    assert paths == [out / f"r1-{k}.png" for k in kinds]
    assert sorted(p.name for p in out.iterdir()) == sorted(f"r1-{k}.png" for k in kinds)
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # without a plant to draw, no path figure; the others are overwritten in place
    assert plots.save_run_figures(result, None, out, "r1") == paths[:4]
    assert len(list(out.iterdir())) == 5


@pytest.mark.parametrize("where", ["drawing", "png encoder thread"])
def test_save_leaves_no_temp_file_on_failure(run, tmp_path, monkeypatch, where):
    result, params = run

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    if where == "drawing":
        monkeypatch.setattr(Figure, "savefig", boom)
    else:  # the encoder fails after it opened the temporary file
        monkeypatch.setattr(plots.files.mimage, "imsave", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        plots.save_run_figures(result, PKM(params), tmp_path, "r1")
    assert list(tmp_path.iterdir()) == []


def _labelled(result: RunResult) -> dict[str, RunResult]:
    labels = ("WIN & StCF", "WIN & InCF", "UBF & StCF", "UBF & InCF")
    return {
        lab: dataclasses.replace(result, u=result.u + 0.01 * j, x=result.x + 1e-4 * j)
        for j, lab in enumerate(labels)
    }


def test_comparison_inputs_paper_colours_and_window(run):
    result, _ = run
    runs = _labelled(result)
    fig = plots.plot_comparison_inputs(runs, inputs=(1, 3), window=(0.3, 0.9))
    axes = _data_axes(fig)
    assert len(axes) == 2
    for ax, j in zip(axes, (1, 3), strict=True):
        assert f"u_{j + 1}" in ax.get_ylabel() and "[N·m]" in ax.get_ylabel()
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        assert set(lines) == set(runs)
        for lab, res in runs.items():
            assert to_rgba(lines[lab].get_color()) == to_rgba(plots.PAPER_COLOURS[lab])
            mask = (res.t >= 0.3 - 1e-9) & (res.t <= 0.9 + 1e-9)
            np.testing.assert_array_equal(lines[lab].get_ydata(), res.u[mask, j])
        assert ax.get_xlim() == pytest.approx((0.3, 0.9))
    assert to_rgba(plots.PAPER_COLOURS["WIN & StCF"]) == to_rgba("c")
    assert to_rgba(plots.PAPER_COLOURS["UBF & InCF"]) == to_rgba("r")


def test_comparison_outputs_reference_and_colours(run):
    result, _ = run
    runs = _labelled(result)
    window = plots.hold_window(result, settle=0.2)
    fig = plots.plot_comparison_outputs(runs, outputs=(0, 1), window=window)
    axes = _data_axes(fig)
    assert len(axes) == 2
    mask = (result.t >= window[0] - 1e-9) & (result.t <= window[1] + 1e-9)
    for ax, i in zip(axes, (0, 1), strict=True):
        assert "[mm]" in ax.get_ylabel()
        ref = _line(ax, "reference")
        np.testing.assert_allclose(ref.get_ydata(), 1e3 * result.w[mask, i])
        assert to_rgba(ref.get_color()) == to_rgba(plots.PAPER_COLOURS["reference"])
        for lab, res in runs.items():
            (ln,) = [ln for ln in ax.get_lines() if ln.get_label() == lab]
            assert to_rgba(ln.get_color()) == to_rgba(plots.PAPER_COLOURS[lab])
            np.testing.assert_allclose(ln.get_ydata(), 1e3 * res.x[mask, i])
    no_ref = plots.plot_comparison_outputs(runs, reference=False)
    assert not [ln for ax in no_ref.axes for ln in ax.get_lines() if ln.get_gid() == "reference"]


def test_hold_window_starts_after_the_reference_rests(run):
    result, _ = run
    t0, t1 = plots.hold_window(result, settle=0.2)
    assert t1 == pytest.approx(result.t[-1])
    k0 = np.searchsorted(result.t, t0 - 1e-9)
    assert np.all(result.w[k0:] == result.w[-1])
    assert np.any(result.w[: k0 - 20] != result.w[-1])


def test_paper_labels_and_colours():
    assert plots.paper_colour("ubf&incf") == "r"
    assert plots.paper_colour("WIN &  StCF") == "c"
    assert plots.paper_colour("KF & InCF") is None
    from ubfmpc.paper import combo_label

    assert plots.paper_colour(combo_label("win", "incf")) == "b"
    assert combo_label("ubf", "incf") == "UBF & InCF"
    assert combo_label("ubf-joint", "stcf") == "UBF joint & StCF"


def test_failed_run_plots_what_was_computed(run, tmp_path):
    result, params = run
    n = 50
    nan_tail = {
        name: np.where(np.arange(result.n_steps)[:, None] < n, getattr(result, name), np.nan)
        for name in ("x", "y", "x_hat", "x_lo", "x_hi", "u")
    }
    failed = dataclasses.replace(
        result, status="failed", error="step 50: NumericalFault: test", steps=n, **nan_tail
    )
    paths = plots.save_run_figures(failed, PKM(params), tmp_path, "bad")
    assert len(paths) == 5
    fig = plots.plot_tracking_error(failed)
    assert "failed" in fig.get_suptitle()
    label = _line(fig.axes[0], "error_measured").get_label()
    rmse31 = 1e3 * np.sqrt(np.mean((failed.y[1:n, 0] - failed.w[1:n, 0]) ** 2))
    assert f"{rmse31:.3g}" in label
