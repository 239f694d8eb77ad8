"""Figures of one run and of the paper's comparisons (paper Fig. 2–4), from results only.

Every function takes :class:`~ubfmpc.loop.RunResult` values (habit 10: a plot never
re-simulates) and returns a :class:`matplotlib.figure.Figure` built without pyplot, so no global
figure registry or interactive backend is involved; ``Figure.savefig`` renders PNGs with Agg.

Signals are shown in readable units: positions in mm, angles in mrad, velocities in mm/s and
mrad/s, torques in N·m, time in s. The paper's colours (Fig. 3–4 captions) are
:data:`PAPER_COLOURS`.

Functions
---------
plot_outputs, plot_tracking_error, plot_inputs, plot_estimate, plot_path : one run
plot_robot : the 4-RRR wireframe on a given axes (paper Fig. 2, left)
plot_comparison_inputs, plot_comparison_outputs : several runs overlaid (paper Fig. 3, Fig. 4)
save_run_figures : the five one-run figures as PNGs, each written atomically
"""

from __future__ import annotations

import gc
import io
import math
import os
import re
import uuid
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from matplotlib import image as mimage
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .loop import RunResult
from .metrics import HOLD_SETTLING, rmse
from .paper import combo_label
from .plants.pkm4rrr import PKM

#: Line colours of the paper's Fig. 3 and Fig. 4 captions, by run label, and the reference's.
PAPER_COLOURS: dict[str, str] = {
    "WIN & StCF": "c",
    "WIN & InCF": "b",
    "UBF & StCF": "g",
    "UBF & InCF": "r",
    "reference": "m",
}

DPI = 120

#: SI units shown in readable ones (m → mm, rad → mrad, …) and the factor; other units as they are.
DISPLAY_UNITS: dict[str, tuple[str, float]] = {
    "m": ("mm", 1e3),
    "rad": ("mrad", 1e3),
    "m/s": ("mm/s", 1e3),
    "rad/s": ("mrad/s", 1e3),
}
TIME_LABEL = "time t [s]"
_SUBSCRIPT = str.maketrans("0123456789", "₀₁₂₃₄₅₆₇₈₉")


def _sub(name: str, index: int) -> str:
    """``name`` with the subscript ``index`` in unicode (``u₁``), not mathtext."""
    return name + str(index).translate(_SUBSCRIPT)


def pretty(name: str) -> str:
    """A signal name for a label: ``u1`` → ``u₁`` (unicode), ``x_TCP`` → mathtext
    ``$x_\\mathrm{TCP}$``; other names as they are."""
    m = re.fullmatch(r"([^\W\d_]+)(\d+)", name)
    if m:
        return m.group(1) + m.group(2).translate(_SUBSCRIPT)
    m = re.fullmatch(r"([A-Za-z])_(\w+)", name)
    if m:
        return f"${m.group(1)}_\\mathrm{{{m.group(2)}}}$"
    return name


def display(unit: str) -> tuple[str, float]:
    """The unit a figure shows for a signal in ``unit`` and the factor to it."""
    return DISPLAY_UNITS.get(unit, (unit, 1.0))


def _axis_label(name: str, unit: str) -> str:
    shown = display(unit)[0]
    return f"{pretty(name)} [{shown}]" if shown else pretty(name)


def _scales(units: Sequence[str]) -> np.ndarray:
    return np.array([display(u)[1] for u in units])


_LABEL_KEY = {
    "".join(k.lower().split()).replace("&", ""): k for k in PAPER_COLOURS if k != "reference"
}


# --------------------------------------------------------------------------- helpers
def paper_colour(label: str) -> str | None:
    """The :data:`PAPER_COLOURS` entry of a run label (spacing and case ignored), else ``None``."""
    key = _LABEL_KEY.get("".join(label.lower().split()).replace("&", ""))
    return PAPER_COLOURS[key] if key is not None else None


def _figure(width: float, height: float) -> Figure:
    """A figure laid out by constrained layout (the comparison plots, whose titles callers
    replace); the one-run figures use :func:`_fixed_figure` instead."""
    return Figure(figsize=(width, height), dpi=DPI, layout="constrained")


# Fixed margins of the one-run figures [in]. Constrained layout measures every tick label
# of every axes on each save, which was most of the time of ``save_run_figures``; these
# figures have a known structure (stacked axes on a shared time axis, a suptitle, legends
# below), so their margins are fixed except for the room the y tick labels need, which is
# measured once per figure (:func:`_fit_margins`).
_EDGE = 0.08  # figure border to the outermost text
_YLABEL = 0.30  # y label (one line, rotated) with its pad, and the tick marks with their pad
_XLABEL = 0.48  # x tick marks, tick labels and the x label below the lowest axes
_TITLE = 0.36  # one-line suptitle above the axes
_TITLE_LINE = 0.2  # each further suptitle line
_AXES_TITLE = 0.2  # an axes title between the suptitle and the axes
_LEGEND_ROW = 0.34  # one row of a figure legend below the axes, fontsize "small"
_HGAP = 0.13  # between stacked axes that share x (inner tick labels hidden)


def _fixed_figure(width: float, height: float) -> Figure:
    """A figure without a layout engine, drawn onto an Agg canvas (which can measure text)."""
    fig = Figure(figsize=(width, height), dpi=DPI, layout=None)
    FigureCanvasAgg(fig)
    return fig


def _tick_room(fig: Figure, axes: Sequence[Axes]) -> float:
    """Width [in] of the widest visible y tick label (or offset text) of ``axes``."""
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    widest = 0.0
    for ax in axes:
        texts = [*ax.get_yticklabels(), ax.yaxis.get_offset_text()]
        for text in texts:
            if text.get_visible() and text.get_text():
                widest = max(widest, text.get_window_extent(renderer).width)
    return widest / fig.dpi


def _fit_margins(
    fig: Figure,
    columns: Sequence[Sequence[Axes]],
    *,
    top: float,
    bottom: float,
    hgap: float = _HGAP,
    right: float = 0.15,
) -> None:
    """Place the subplot grid with margins in inches: ``top``, ``bottom``, ``right`` as given,
    the left margin and the gap between columns from the y tick labels of each column
    (``columns[c]`` are the axes of column c), rows ``hgap`` apart."""
    width, height = fig.get_size_inches()
    n_rows = max(len(col) for col in columns)
    ax_h = (height - top - bottom - (n_rows - 1) * hgap) / n_rows
    # the heights first: the y tick locator picks its ticks from the axes height
    fig.subplots_adjust(bottom=bottom / height, top=1 - top / height, hspace=hgap / ax_h)
    rooms = [_tick_room(fig, col) + _YLABEL for col in columns]
    left = _EDGE + rooms[0]
    n_cols = len(columns)
    wgap = max(rooms[1:], default=0.0) + 0.25  # the left column's x tick labels overhang
    ax_w = (width - left - right - (n_cols - 1) * wgap) / n_cols
    fig.subplots_adjust(
        left=left / width, right=1 - right / width, wspace=wgap / ax_w if n_cols > 1 else 0.2
    )


def _noise_bound(result: RunResult) -> np.ndarray:
    """r of the simulated measurement noise (the run's ``sensor.noise_bound``), (ny,)."""
    cfg = yaml.safe_load(result.config_yaml)
    return np.asarray(cfg["sensor"]["noise_bound"], dtype=float)


def _done(result: RunResult) -> int:
    """Number of samples with data (all of them for a complete run)."""
    return max(int(result.steps), 1) if result.status != "complete" else result.n_steps


def _title(result: RunResult, what: str) -> str:
    status = "" if result.status == "complete" else f" — {result.status}: {result.error}"
    combo = combo_label(result.estimator, result.cost)
    return f"{what}: {result.name}, {combo}, seed {result.seed}{status}"


def _window_mask(t: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    if window is None:
        return np.ones(t.shape, dtype=bool)
    t0, t1 = window
    if not t1 > t0:
        raise ValueError(f"window must be (t0, t1) with t1 > t0, got {window}")
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


# --------------------------------------------------------------------------- one run
def _stacked(fig: Figure, rows: int) -> list[Axes]:
    return list(np.atleast_1d(fig.subplots(rows, 1, sharex=True)))


def plot_outputs(result: RunResult) -> Figure:
    """The outputs vs time: measured ``y`` (thin, light), true ``C x`` (solid) and the
    reference ``w`` (magenta, dashed as in paper Fig. 4); lengths in mm, angles in mrad.

    Lines carry gids ``measured``, ``true`` and ``reference``.
    """
    info = result.plant
    fig = _fixed_figure(9.0, 1.0 + 2.0 * info.ny)
    axes = _stacked(fig, info.ny)
    t = result.t
    y_true = result.x @ info.C.T
    scale = _scales(info.output_units)
    for i, ax in enumerate(axes):
        s = scale[i]
        ax.plot(t, s * result.y[:, i], color="0.6", lw=0.6, label="measured y", gid="measured")
        ax.plot(t, s * y_true[:, i], color="k", lw=1.2, label="true C x", gid="true")
        ax.plot(
            t,
            s * result.w[:, i],
            color=PAPER_COLOURS["reference"],
            ls="--",
            lw=1.2,
            label="reference w",
            gid="reference",
        )
        ax.set_ylabel(_axis_label(info.output_names[i], info.output_units[i]))
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small", ncols=3)
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(_title(result, "Outputs"))
    _fit_margins(fig, [list(axes)], top=_TITLE, bottom=_XLABEL)
    return fig


def plot_tracking_error(result: RunResult) -> Figure:
    """Tracking error per output: true ``C x − w`` (solid) and measured ``y − w`` (faint), in
    mm / mrad, with the measurement-noise band ±r shaded; the legend gives the RMSE of both,
    the measured one being the paper's eq. (31) (k = 1 … T−1).

    Lines carry gids ``error_true`` and ``error_measured``.
    """
    info = result.plant
    fig = _fixed_figure(9.0, 1.0 + 2.0 * info.ny)
    axes = _stacked(fig, info.ny)
    n = _done(result)
    t = result.t
    e_true = result.x @ info.C.T - result.w
    e_meas = result.y - result.w
    sl = slice(1, n)
    rmse_true = rmse(e_true[sl]) if n > 1 else np.full(info.ny, np.nan)
    rmse_meas = rmse(e_meas[sl]) if n > 1 else np.full(info.ny, np.nan)
    r = _noise_bound(result)
    for i, ax in enumerate(axes):
        unit, s = display(info.output_units[i])
        ax.axhspan(
            -s * r[i],
            s * r[i],
            color="tab:orange",
            alpha=0.12,
            lw=0,
            label=f"noise band ±r = ±{s * r[i]:.3g} {unit}",
        )
        ax.plot(
            t,
            s * e_meas[:, i],
            color="0.65",
            lw=0.5,
            label=f"measured y − w (RMSE eq. 31 = {s * rmse_meas[i]:.3g} {unit})",
            gid="error_measured",
        )
        ax.plot(
            t,
            s * e_true[:, i],
            color="k",
            lw=1.1,
            label=f"true C x − w (RMSE = {s * rmse_true[i]:.3g} {unit})",
            gid="error_true",
        )
        ax.axhline(0.0, color="k", lw=0.5, alpha=0.5)
        ax.set_ylabel(f"{pretty(info.output_names[i])} error" + (f" [{unit}]" if unit else ""))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="x-small")
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(_title(result, "Tracking error"))
    _fit_margins(fig, [list(axes)], top=_TITLE, bottom=_XLABEL)
    return fig


def plot_inputs(result: RunResult, window: tuple[float, float] | None = None) -> Figure:
    """The inputs vs time (the robot: drive torques u_1 … u_4 [N·m]), stacked on a shared time
    axis (as the paper's Fig. 3, which zooms on u_2 and u_4); ``window = (t0, t1)`` zooms on a
    time span."""
    info = result.plant
    fig = _fixed_figure(9.0, 1.5 + 1.5 * info.nu)
    axes = _stacked(fig, info.nu)
    mask = _window_mask(result.t, window)
    t = result.t[mask]
    scale = _scales(info.input_units)
    for j, ax in enumerate(axes):
        ax.plot(t, scale[j] * result.u[mask, j], color="tab:blue", lw=0.9, gid=f"u{j + 1}")
        ax.set_ylabel(_axis_label(info.input_names[j], info.input_units[j]))
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel(TIME_LABEL)
    if window is not None:
        axes[-1].set_xlim(*window)
    fig.suptitle(_title(result, "Inputs"))
    _fit_margins(fig, [list(axes)], top=_TITLE, bottom=_XLABEL)
    return fig


def plot_estimate(result: RunResult) -> Figure:
    """Estimation error per state, in error form: ``x̂ − x`` (line) and the estimator's box
    ``[x_lo − x, x_hi − x]`` (shaded; the UBF box, WIN window-end box or KF ±3σ band). The true
    state is inside the box exactly when the band covers zero; steps where it is outside are
    marked with red ticks at zero. Error form makes sub-millimetre boxes visible.

    Lines carry gids ``error`` and ``outside``; the band is the PolyCollection with gid ``box``.
    """
    info = result.plant
    cols = 2 if info.n >= 4 else 1
    rows = math.ceil(info.n / cols)
    fig = _fixed_figure(11.0 if cols == 2 else 9.0, 1.5 + 2.0 * rows)
    # filled column by column (the robot: pose left, velocities right); created in state
    # order, so fig.axes[i] is state i
    grid = fig.add_gridspec(rows, cols)
    axes: list[Axes] = []
    for i in range(info.n):
        axes.append(fig.add_subplot(grid[i % rows, i // rows], sharex=axes[0] if axes else None))
        if i % rows != rows - 1 and i != info.n - 1:
            axes[-1].tick_params(labelbottom=False)
    scale = _scales(info.state_units)
    n = _done(result)
    t = result.t[:n]
    x = result.x[:n]
    err = result.x_hat[:n] - x
    lo = result.x_lo[:n] - x
    hi = result.x_hi[:n] - x
    outside = (lo > 0) | (hi < 0)
    for i, ax in enumerate(axes):
        s = scale[i]
        ax.fill_between(
            t,
            s * lo[:, i],
            s * hi[:, i],
            color="tab:blue",
            alpha=0.25,
            lw=0,
            label="box [x_lo − x, x_hi − x]",
        )
        ax.collections[-1].set_gid("box")
        ax.plot(t, s * err[:, i], color="tab:blue", lw=0.9, label="x̂ − x", gid="error")
        ax.axhline(0.0, color="k", lw=0.5, alpha=0.6)
        k_out = np.flatnonzero(outside[:, i])
        rate = 1.0 - k_out.size / max(n, 1)
        ax.plot(
            t[k_out],
            np.zeros(k_out.size),
            ls="none",
            marker="|",
            ms=9,
            color="tab:red",
            label="steps with x outside the box",
            gid="outside",
        )
        ax.text(
            0.01,
            0.97,
            f"enclosed {100 * rate:.1f} % ({k_out.size} steps outside)",
            transform=ax.transAxes,
            va="top",
            fontsize="x-small",
            color="tab:red" if k_out.size else "0.3",
        )
        ax.set_ylabel(_axis_label(info.state_names[i], info.state_units[i]))
        ax.grid(True, alpha=0.3)
    columns = [axes[c * rows : (c + 1) * rows] for c in range(cols)]
    for column in columns:
        column[-1].set_xlabel(TIME_LABEL)
    fig.legend(
        handles=[axes[0].collections[0], axes[0].get_lines()[0], axes[0].get_lines()[-1]],
        loc="lower center",
        bbox_to_anchor=(0.5, _EDGE / fig.get_figheight()),
        ncols=3,
        fontsize="small",
    )
    fig.suptitle(
        _title(result, "State estimate")
        + "\nerror form, x̂ − x and the box [x_lo − x, x_hi − x]: the true state is in the box"
        " where the band covers 0"
    )
    _fit_margins(fig, columns, top=_TITLE + _TITLE_LINE, bottom=_XLABEL + _LEGEND_ROW)
    return fig


def plot_robot(
    ax: Axes,
    pkm: PKM,
    y: np.ndarray,
    *,
    scale: float = 1.0,
    colour: str = "k",
    alpha: float = 1.0,
    annotate: bool = True,
) -> dict[str, Any]:
    """Draw the 4-RRR wireframe at pose ``y = [x_TCP, y_TCP, ψ]`` [m, m, rad] on ``ax``.

    The square frame through the four drive axes ``A_i``; each arm from ``A_i`` through the
    elbow ``A_i + l1 e(α_i)`` to the platform joint ``B_i = P + R(ψ) b_i``; the platform as the
    polygon through the four ``B_i``; drive axes as circles, elbows and joints as dots, the TCP
    as a cross. Coordinates are multiplied by ``scale`` (1e3 for mm). Raises
    :class:`~ubfmpc.pkm.KinematicsError` if the pose is out of reach.

    Returns the artists by name: ``frame``, ``arms`` (list of 4), ``platform``, ``drives``,
    ``elbows``, ``tcp`` (each Line2D carries the same name as gid).
    """
    y = np.asarray(y, dtype=float)
    arm = pkm.arms(y)
    l1 = pkm.params.l1
    A = pkm.A_pts
    E = A + l1 * np.column_stack([np.cos(arm.alpha), np.sin(arm.alpha)])
    B = y[:2] + arm.Rb
    s = scale
    art: dict[str, Any] = {}
    frame = np.vstack([A, A[:1]])
    (art["frame"],) = ax.plot(
        s * frame[:, 0], s * frame[:, 1], color="0.55", lw=1.0, ls="-", alpha=alpha, gid="frame"
    )
    art["arms"] = []
    for i in range(A.shape[0]):
        pts = np.vstack([A[i], E[i], B[i]])
        (line,) = ax.plot(
            s * pts[:, 0], s * pts[:, 1], color=colour, lw=2.0, alpha=alpha, gid=f"arm{i + 1}"
        )
        art["arms"].append(line)
    poly = np.vstack([B, B[:1]])
    ax.fill(s * poly[:, 0], s * poly[:, 1], color="tab:orange", alpha=0.25 * alpha, lw=0)
    (art["platform"],) = ax.plot(
        s * poly[:, 0], s * poly[:, 1], color=colour, lw=1.8, alpha=alpha, gid="platform"
    )
    (art["drives"],) = ax.plot(
        s * A[:, 0],
        s * A[:, 1],
        ls="none",
        marker="o",
        ms=11,
        mfc="white",
        mec=colour,
        mew=1.8,
        alpha=alpha,
        gid="drives",
    )
    (art["elbows"],) = ax.plot(
        s * E[:, 0],
        s * E[:, 1],
        ls="none",
        marker="o",
        ms=4.5,
        color=colour,
        alpha=alpha,
        gid="elbows",
    )
    ax.plot(s * B[:, 0], s * B[:, 1], ls="none", marker="o", ms=3.5, color=colour, alpha=alpha)
    (art["tcp"],) = ax.plot(
        [s * y[0]],
        [s * y[1]],
        ls="none",
        marker="+",
        ms=10,
        mew=1.5,
        color=colour,
        alpha=alpha,
        gid="tcp",
    )
    if annotate:
        for i in range(A.shape[0]):
            d = A[i] / np.linalg.norm(A[i])
            ax.annotate(
                _sub("A", i + 1),
                s * A[i],
                xytext=(12 * d[0], 12 * d[1]),
                textcoords="offset points",
                ha="center",
                va="center",
                fontsize="small",
            )
    ax.set_aspect("equal")
    return art


def plot_path(result: RunResult, pkm: PKM, pose_index: int | None = None) -> Figure:
    """Paper Fig. 2 style: the workspace in the XY plane with the robot wireframe, the
    reference path ``w`` (magenta, dashed) and the true TCP path (left), and the path in detail
    with the numbered turning points (right). Axes in mm.

    The robot is drawn at the home pose ``x_0`` (``pose_index=None``) or at the true pose of
    step ``pose_index``; faint magenta outlines show the platform at the turning points.
    Lines carry gids ``reference``, ``true`` and those of :func:`plot_robot`.
    """
    fig = _fixed_figure(12.0, 6.4)
    ax_ws, ax_path = fig.subplots(1, 2)
    n = _done(result)
    k = 0 if pose_index is None else int(pose_index)
    pose = result.x[k, :3]
    mm = 1e3
    pts = _turning_points(result.w)
    for p in pts:  # the platform at each turning point: shows the range of ψ
        q = _platform_joints(pkm, p)
        q = np.vstack([q, q[:1]])
        ax_ws.plot(mm * q[:, 0], mm * q[:, 1], color="m", lw=0.8, alpha=0.35, gid="ghost")
    art = plot_robot(ax_ws, pkm, pose, scale=mm)
    x_true = result.x[:n]
    for ax in (ax_ws, ax_path):
        ax.plot(
            mm * result.w[:, 0],
            mm * result.w[:, 1],
            color=PAPER_COLOURS["reference"],
            ls="--",
            lw=2.0,
            label="reference path w",
            gid="reference",
        )
        ax.plot(
            mm * x_true[:, 0],
            mm * x_true[:, 1],
            color="tab:blue",
            lw=1.0,
            label="true TCP path",
            gid="true",
        )
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal")
        ax.grid(True, alpha=0.3)
    # workspace limits: everything the wireframe draws, with a margin for the labels
    drawn = np.vstack([np.column_stack(line.get_data()) for line in art["arms"]])
    _square_limits(ax_ws, drawn, margin=0.1)
    # detail limits: the path with a margin, so turning points are not on the frame
    both = mm * np.vstack([result.w[:, :2], x_true[np.all(np.isfinite(x_true), axis=1), :2]])
    _square_limits(ax_path, both, margin=0.12, minimum=10.0)
    ax_path.plot(mm * pts[:, 0], mm * pts[:, 1], ls="none", marker="o", ms=5, color="m")
    for p, label in _point_labels(pts):
        ax_path.annotate(
            label, mm * p[:2], xytext=(6, 6), textcoords="offset points", fontsize="small"
        )
    where = "home pose" if pose_index is None else f"true pose at t = {result.t[k]:.2f} s"
    ax_ws.set_title(f"Robot wireframe ({where}) and path", fontsize="medium")
    dev = np.linalg.norm(x_true[:, :2] - result.w[:n, :2], axis=1)
    ax_path.set_title(
        f"TCP path in detail (numbers: turning points; max |P − w| = {mm * np.nanmax(dev):.2g} mm)",
        fontsize="medium",
    )
    fig.legend(
        handles=ax_path.get_lines()[:2],
        loc="lower center",
        bbox_to_anchor=(0.5, _EDGE / fig.get_figheight()),
        ncols=2,
        fontsize="small",
    )
    fig.suptitle(_title(result, "Workspace"))
    _fit_margins(
        fig,
        [[ax_ws], [ax_path]],
        top=_TITLE + _AXES_TITLE,
        bottom=_XLABEL + _LEGEND_ROW,
    )
    return fig


def _platform_joints(pkm: PKM, y: np.ndarray) -> np.ndarray:
    """B_i = P + R(ψ) b_i, (4, 2) [m], for the pose ``y`` (3,)."""
    c, s = np.cos(y[2]), np.sin(y[2])
    return y[:2] + pkm.b_body @ np.array([[c, s], [-s, c]])


def _square_limits(ax: Axes, pts: np.ndarray, margin: float, minimum: float = 0.0) -> None:
    """Equal x and y spans around ``pts`` (K, 2), widened by ``margin`` of the span."""
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    half = max(float(np.max(hi - lo)) / 2 * (1 + 2 * margin), minimum / 2)
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)


def _turning_points(w: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """The poses where the reference rests (zero increment), in order of visit, (P, 3)."""
    rest = np.all(np.abs(np.diff(w, axis=0)) < tol, axis=1)
    pts: list[np.ndarray] = []
    for k in np.flatnonzero(rest):
        if not pts or np.max(np.abs(pts[-1] - w[k])) > 1e-9:
            pts.append(w[k])
    return np.array(pts) if pts else w[:1]


def _point_labels(pts: np.ndarray) -> list[tuple[np.ndarray, str]]:
    """Number the turning points; coincident points share one label ("0, 5")."""
    out: list[tuple[np.ndarray, list[str]]] = []
    for j, p in enumerate(pts):
        for q, names in out:
            if np.max(np.abs(q[:2] - p[:2])) < 1e-9:
                names.append(str(j))
                break
        else:
            out.append((p, [str(j)]))
    return [(p, ", ".join(names)) for p, names in out]


# --------------------------------------------------------------------------- comparisons
def hold_window(result: RunResult, settle: float = HOLD_SETTLING) -> tuple[float, float]:
    """The zoom window of paper Fig. 4: from ``settle`` seconds after the reference comes to
    its final rest (Experiment II: the held turning point) to the end of the run [s].

    Read off ``result.w`` (the last sample at which the reference still moves), so it needs no
    configuration; ``settle`` defaults to the hold statistics' settling time (docs/archive.md).
    """
    moving = np.flatnonzero(np.any(np.diff(result.w, axis=0) != 0.0, axis=1))
    t_rest = float(result.t[moving[-1] + 1]) if moving.size else float(result.t[0])
    t_end = float(result.t[-1])
    return min(t_rest + settle, t_end - (t_end - t_rest) / 2), t_end


def _comparison_axes(n: int, window: tuple[float, float] | None) -> tuple[Figure, list[Axes]]:
    fig = _figure(5.5 * n if n > 1 else 7.0, 4.5)
    axes = list(np.atleast_1d(fig.subplots(1, n, squeeze=False)[0]))
    return fig, axes


def _run_colour(label: str, j: int) -> str:
    return paper_colour(label) or f"C{(j + 4) % 10}"


def plot_comparison_inputs(
    results_by_label: Mapping[str, RunResult],
    inputs: Sequence[int] = (1, 3),
    window: tuple[float, float] | None = None,
) -> Figure:
    """Paper Fig. 3: chosen drive torques of several runs overlaid, side by side.

    results_by_label : label → run; labels of :data:`PAPER_COLOURS` get the paper's colours
        (WIN & StCF cyan, WIN & InCF blue, UBF & StCF green, UBF & InCF red).
    inputs : 0-based input indices; the default (1, 3) is the paper's u_2 and u_4.
    window : (t0, t1) [s] to zoom on, or ``None`` for the whole run.
    """
    fig, axes = _comparison_axes(len(inputs), window)
    for ax, j in zip(axes, inputs, strict=True):
        first = next(iter(results_by_label.values()))
        name, unit = first.plant.input_names[j], first.plant.input_units[j]
        for n, (label, res) in enumerate(results_by_label.items()):
            mask = _window_mask(res.t, window)
            ax.plot(res.t[mask], res.u[mask, j], color=_run_colour(label, n), lw=1.0, label=label)
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(f"$u_{j + 1}$" + (f" [{display(unit)[0]}]" if unit else ""))
        ax.set_title(f"input $u_{j + 1}$ = {pretty(name)}")
        ax.grid(True, alpha=0.3)
        if window is not None:
            ax.set_xlim(*window)
    fig.legend(handles=axes[0].get_lines(), loc="outside lower center", ncols=5, fontsize="small")
    span = "" if window is None else f", zoom {window[0]:g}–{window[1]:g} s"
    fig.suptitle(f"Inputs compared{span}")
    return fig


def plot_comparison_outputs(
    results_by_label: Mapping[str, RunResult],
    outputs: Sequence[int] = (0, 1),
    window: tuple[float, float] | None = None,
    reference: bool = True,
    measured: bool = False,
) -> Figure:
    """Paper Fig. 4: chosen outputs of several runs overlaid, side by side, with the reference
    (magenta, dashed; taken from the first run).

    outputs : 0-based output indices; the default (0, 1) is the paper's y_1, y_2.
    window : (t0, t1) [s] to zoom on, or ``None`` for the whole run.
    measured : plot the measured ``y`` instead of the true ``C x`` (default).
    """
    fig, axes = _comparison_axes(len(outputs), window)
    runs = list(results_by_label.items())
    for ax, i in zip(axes, outputs, strict=True):
        info = runs[0][1].plant
        s = display(info.output_units[i])[1]
        for n, (label, res) in enumerate(runs):
            mask = _window_mask(res.t, window)
            sig = res.y[:, i] if measured else (res.x @ res.plant.C.T)[:, i]
            ax.plot(res.t[mask], s * sig[mask], color=_run_colour(label, n), lw=1.1, label=label)
        if reference and runs:
            res = runs[0][1]
            mask = _window_mask(res.t, window)
            ax.plot(
                res.t[mask],
                s * res.w[mask, i],
                color=PAPER_COLOURS["reference"],
                ls="--",
                lw=1.3,
                label="reference w",
                gid="reference",
            )
        ax.set_xlabel(TIME_LABEL)
        ax.set_ylabel(_axis_label(info.output_names[i], info.output_units[i]))
        ax.set_title(
            f"output $y_{i + 1}$ = {pretty(info.output_names[i])}"
            + (" (measured)" if measured else "")
        )
        ax.grid(True, alpha=0.3)
        if window is not None:
            ax.set_xlim(*window)
    fig.legend(handles=axes[0].get_lines(), loc="outside lower center", ncols=5, fontsize="small")
    span = "" if window is None else f", zoom {window[0]:g}–{window[1]:g} s"
    what = "measured y" if measured else "true C x"
    fig.suptitle(f"Outputs compared ({what}){span}")
    return fig


# --------------------------------------------------------------------------- files
def _render(fig: Figure) -> memoryview:
    """Draw ``fig`` with Agg at :data:`DPI`; its pixels, shape (H, W, 4), uint8 RGBA.

    A memoryview of bytes, as the Agg backend hands to ``imsave``, so encoding it needs no
    colour mapping (no matplotlib state) in the encoder thread.
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="raw", dpi=DPI)
    width, height = fig.canvas.get_width_height(physical=True)
    return buf.getbuffer().cast("B", (height, width, 4))


def _write_png(rgba: memoryview, path: Path) -> None:
    """Encode ``rgba`` (H, W, 4) as PNG to ``path`` via a temporary file and ``os.replace``.

    zlib level 3 instead of Pillow's 6: half the encoding time for ≈5 % larger files.
    """
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "xb") as fh:  # the umask's file mode, unlike mkstemp's 0600
            mimage.imsave(fh, rgba, format="png", dpi=DPI, pil_kwargs={"compress_level": 3})
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def plot_plant(result: RunResult, plant: Any) -> Figure:
    """The plant drawn by its own ``draw(ax, x)`` at the first and at the last recorded state."""
    fig = _fixed_figure(10.0, 5.2)
    axes = fig.subplots(1, 2)
    n = _done(result)
    for ax, k in zip(axes, (0, n - 1), strict=True):
        plant.draw(ax, result.x[k])
        ax.set_title(f"t = {result.t[k]:.2f} s", fontsize="medium")
    fig.suptitle(_title(result, "Plant"))
    _fit_margins(fig, [[axes[0]], [axes[1]]], top=_TITLE + _AXES_TITLE, bottom=_XLABEL)
    return fig


def save_run_figures(result: RunResult, plant: Any, out_dir: str | Path, stem: str) -> list[Path]:
    """Write the one-run figures as ``<stem>-outputs.png``, ``-error``, ``-inputs``,
    ``-estimate`` and, for a plant that draws itself, ``-path`` (the robot: workspace and path,
    paper Fig. 2) or ``-plant`` (its ``draw`` at the start and the end) into ``out_dir``
    (created if missing); returns their paths.

    ``plant`` is the run's plant object (``None``: no drawing).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    makers: dict[str, Callable[[], Figure]] = {
        "outputs": lambda: plot_outputs(result),
        "error": lambda: plot_tracking_error(result),
        "inputs": lambda: plot_inputs(result),
        "estimate": lambda: plot_estimate(result),
    }
    if isinstance(plant, PKM):
        makers["path"] = lambda: plot_path(result, plant)
    elif callable(getattr(plant, "draw", None)):
        makers["plant"] = lambda: plot_plant(result, plant)
    paths = [out / f"{stem}-{kind}.png" for kind in makers]
    # Drawing stays in this thread (matplotlib is not thread-safe); only the PNG encoding,
    # pure Pillow/zlib that releases the GIL, runs in a worker, overlapping the next figure.
    with ThreadPoolExecutor(max_workers=1) as encoder:
        pending = []
        for make, path in zip(makers.values(), paths, strict=True):
            pending.append(encoder.submit(_write_png, _render(make()), path))
            gc.collect()  # a Figure is a web of cycles: free each before drawing the next
        for done in pending:
            done.result()  # re-raises an encoding or file error here
    return paths
