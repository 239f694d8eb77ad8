"""Figures of one run, for any plant: outputs against the reference, tracking error, inputs, and
the estimate with its box.
"""

from __future__ import annotations

import dataclasses
import math
import textwrap
from collections.abc import Sequence

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..loop import RunResult
from ..metrics import TrueRows, constraint_label, rmse, true_rows
from ..mpc.constraints import OutputBound
from .layout import (
    _AXES_TITLE,
    _EDGE,
    _LEGEND_ROW,
    _TITLE,
    _TITLE_LINE,
    _XLABEL,
    PAPER_COLOURS,
    TIME_LABEL,
    _axis_label,
    _done,
    _fit_margins,
    _fixed_figure,
    _noise_bound,
    _scales,
    _stacked,
    _title,
    _window_mask,
    display,
    math_name,
    pretty,
)

#: How a bound is drawn, hard (solid red) or soft (dashed purple; orange is the noise band's):
#: (colour, line style).
_BOUND_STYLE = {True: ("tab:red", "-"), False: ("tab:purple", "--")}


def _mark_constraints(
    ax: Axes, result: RunResult, checked: TrueRows, kinds: tuple[str, ...], i: int,
    t: np.ndarray, signal: np.ndarray, s: float,
) -> None:  # fmt: skip
    """On the axes of signal ``i``: the bounds of its rows of constraints of ``kinds`` (their
    kinds, ``"corridor"`` for a relative output bound; an
    input_rate's are on Δu, not drawn; a corridor's follow w) and, as red crosses on
    the plotted ``signal`` (K,) at the rows' times ``t`` (K,), the steps at which the true plant
    violated them. Artists carry gids ``bound<c>`` and ``violated<c>``, c the constraint's
    index."""
    rows = checked.rows
    for r in np.flatnonzero(checked.component == i):
        c = int(rows.source[r])
        constraint = result.constraints[c]
        corridor = isinstance(constraint, OutputBound) and constraint.relative
        if ("corridor" if corridor else rows.kinds[c]) not in kinds:
            continue
        colour, ls = _BOUND_STYLE[constraint.soft is None]
        name = constraint_label(c, constraint)
        lo, hi = checked.lo[:, r], checked.hi[:, r]
        if rows.kinds[c] != "input_rate":
            label = f"bound {name}"
            style = "steps-post" if rows.kinds[c] == "input" else "default"  # inputs are held
            for side in (lo, hi):
                if np.all(np.isfinite(side)):
                    ax.plot(
                        t,
                        s * side,
                        color=colour,
                        ls=ls,
                        lw=1.0,
                        label=label,
                        gid=f"bound{c}",
                        drawstyle=style,
                    )
                    label = "_" + label  # one legend entry per constraint
            ax.margins(y=0.12)  # a bound off the frame, the signal on it visible
        bad = checked.violation[:, r] > 0.0
        label = f"{'' if bad.any() else '_'}true plant outside {name}"  # in the legend if any
        ax.plot(t[bad], s * signal[bad], ls="none", marker="x", ms=4, mew=1.0, color="tab:red",
                label=label, gid=f"violated{c}")  # fmt: skip


#: Between a figure legend below and the x label above it [in].
_LEGEND_GAP = 0.06


def _legend_below(fig: Figure, axes: Sequence[Axes]) -> float:
    """One figure legend at the bottom edge with every label of ``axes`` (each once), in as
    many columns (3 at most) as fit the figure's width; returns the height [in] it takes, 0
    without labels."""
    seen: dict[str, Artist] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels(), strict=True):
            seen.setdefault(label, handle)
    if not seen:
        return 0.0
    renderer = fig.canvas.get_renderer()  # type: ignore[attr-defined]
    width = fig.get_figwidth() * fig.dpi
    for ncols in range(min(3, len(seen)), 0, -1):
        legend = fig.legend(list(seen.values()), list(seen), loc="lower center", ncols=ncols,
                            bbox_to_anchor=(0.5, _EDGE / fig.get_figheight()),
                            fontsize="small")  # fmt: skip
        box = legend.get_window_extent(renderer)
        if box.width <= width - 2 * _EDGE * fig.dpi or ncols == 1:
            break
        legend.remove()
    return _EDGE + box.height / fig.dpi + _LEGEND_GAP


def _zoom_window(y: np.ndarray) -> slice:
    """The stretch of the run the outputs figure zooms on: ``n // 20`` samples (10 at least)
    where the outputs ``y`` (n, ny) move least against their range over the run, so the
    measurement's scatter about them shows; the earliest of equals."""
    n = y.shape[0]
    width = min(n, max(n // 20, 10))
    span = np.ptp(y, axis=0)
    span[span == 0] = 1.0
    starts = range(0, n - width + 1, max(width // 4, 1))
    moves = [float(np.max(np.ptp(y[k : k + width], axis=0) / span)) for k in starts]
    k = starts[int(np.argmin(moves))]
    return slice(k, k + width)


def plot_outputs(result: RunResult) -> Figure:
    """The outputs vs time: true ``C x`` (solid) and the reference ``w`` (magenta, dashed as in
    paper Fig. 4), lengths in mm, angles in mrad; and, in a zoom beside each (a stretch where
    the outputs move least, shaded on the left), the measured ``y`` as dots on top of ``C x``
    within its noise bound ±r — at the scale of the whole run, 1 mm of noise is under the
    line width. With output constraints, their bounds (hard solid red, soft dashed purple; a
    corridor follows w) and red crosses where the true output C x violated them.

    Lines carry gids ``true`` and ``reference`` on both axes of an output, ``measured`` on the
    zoom (and ``bound<c>``, ``violated<c>`` on the left); the zoomed stretch is the patch with
    gid ``zoom``, the noise bound the PolyCollection with gid ``noise``.
    """
    info = result.plant
    fig = _fixed_figure(11.0, 1.0 + 2.0 * info.ny)
    grid = fig.subplots(info.ny, 2, sharex="col", squeeze=False, width_ratios=(3, 1))
    axes, zooms = list(grid[:, 0]), list(grid[:, 1])
    t = result.t
    y_true = result.x @ info.C.T
    scale = _scales(info.output_units)
    checked, n = true_rows(result), _done(result)
    r = _noise_bound(result)
    zoom = _zoom_window(y_true[:n])
    for i, (ax, az) in enumerate(zip(axes, zooms, strict=True)):
        s = scale[i]
        for a in (ax, az):
            a.plot(t, s * y_true[:, i], color="k", lw=1.2, label="true C x", gid="true")
            a.plot(t, s * result.w[:, i], color=PAPER_COLOURS["reference"], ls="--", lw=1.2,
                   label="reference w", gid="reference")  # fmt: skip
            a.grid(True, alpha=0.3)
        if checked is not None:  # row k: C x_{k+1} at t_{k+1}
            kinds = ("output", "corridor")
            _mark_constraints(ax, result, checked, kinds, i, t[1:n], y_true[1:n, i], s)
        ax.axvspan(t[zoom.start], t[zoom.stop - 1], color="0.5", alpha=0.15, lw=0,
                   label="zoomed stretch (right)", gid="zoom")  # fmt: skip
        ax.set_ylabel(_axis_label(info.output_names[i], info.output_units[i]))
        tz, band = t[zoom], s * y_true[zoom, i]
        az.fill_between(tz, band - s * r[i], band + s * r[i], color="tab:orange", alpha=0.2,
                        lw=0, label="noise bound C x ± r", gid="noise")  # fmt: skip
        az.plot(tz, s * result.y[zoom, i], ls="none", marker=".", ms=3.5, color="0.3",
                label="measured y", gid="measured", zorder=3)  # fmt: skip
        z = np.concatenate([s * result.y[zoom, i], band - s * r[i], band + s * r[i]])
        pad = 0.08 * (np.ptp(z) or 1.0)
        az.set_ylim(z.min() - pad, z.max() + pad)
    zooms[0].set_xlim(t[zoom.start], t[zoom.stop - 1])
    zooms[0].set_title(f"zoom: t = {t[zoom.start]:.2f} … {t[zoom.stop - 1]:.2f} s",
                       fontsize="medium")  # fmt: skip
    legend = _legend_below(fig, [*zooms, *axes])
    axes[-1].set_xlabel(TIME_LABEL)
    zooms[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(_title(result, "Outputs"))
    _fit_margins(fig, [axes, zooms], top=_TITLE + _AXES_TITLE, bottom=_XLABEL + legend)
    return fig


def plot_tracking_error(result: RunResult) -> Figure:
    """Tracking error per output: true ``C x − w`` (solid) and measured ``y − w`` (faint), in
    mm / mrad, with the measurement-noise band ±r shaded; the legend gives the RMSE of both,
    the measured one being the paper's eq. (31) (k = 1 … T−1).

    A corridor (a relative output bound) is drawn as its bounds on the error, with red
    crosses where the true error left it.

    Lines carry gids ``error_true`` and ``error_measured`` (and ``bound<c>``, ``violated<c>``).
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
    checked = true_rows(result)
    errors = None  # the rows less w: a corridor's bounds on the error C x − w
    if checked is not None:
        shift = result.w[1:n] @ checked.rows.E_w.T
        values, lo, hi = checked.values - shift, checked.lo - shift, checked.hi - shift
        errors = dataclasses.replace(checked, values=values, lo=lo, hi=hi)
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
        if errors is not None:  # row k: C x_{k+1} − w_{k+1} at t_{k+1}
            _mark_constraints(ax, result, errors, ("corridor",), i, t[1:n], e_true[1:n, i], s)
        ax.set_ylabel(f"{pretty(info.output_names[i])} error" + (f" [{unit}]" if unit else ""))
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right", fontsize="x-small")
    axes[-1].set_xlabel(TIME_LABEL)
    fig.suptitle(_title(result, "Tracking error"))
    _fit_margins(fig, [list(axes)], top=_TITLE, bottom=_XLABEL)
    return fig


def plot_inputs(result: RunResult, window: tuple[float, float] | None = None) -> Figure:
    """The inputs vs time (the robot: drive torques u_1 … u_4 [N·m]) as steps, each held over
    its sampling period (ZOH), stacked on a shared time axis (as the paper's Fig. 3, which zooms
    on u_2 and u_4); ``window = (t0, t1)`` zooms on a time span. With input constraints, the
    input boxes' bounds (steps too) and red crosses where an applied input violated a box or a
    rate bound (lines ``bound<c>``, ``violated<c>``), explained in a legend below."""
    info = result.plant
    fig = _fixed_figure(9.0, 1.5 + 1.5 * info.nu)
    axes = _stacked(fig, info.nu)
    mask = _window_mask(result.t, window)
    t = result.t[mask]
    scale = _scales(info.input_units)
    checked, n = true_rows(result), _done(result)
    for j, ax in enumerate(axes):
        ax.plot(
            t,
            scale[j] * result.u[mask, j],
            color="tab:blue",
            lw=0.9,
            gid=f"u{j + 1}",
            drawstyle="steps-post",
        )  # held over the sampling period (ZOH)
        if checked is not None:  # row k: the applied u_k at t_k
            u_j, kinds = result.u[: n - 1, j], ("input", "input_rate")
            _mark_constraints(ax, result, checked, kinds, j, result.t[: n - 1], u_j, scale[j])
        ax.set_ylabel(_axis_label(info.input_names[j], info.input_units[j]))
        ax.grid(True, alpha=0.3)
    legend = _legend_below(fig, axes)
    axes[-1].set_xlabel(TIME_LABEL)
    if window is not None:
        axes[-1].set_xlim(*window)
    fig.suptitle(_title(result, "Inputs (zero-order hold)"))
    _fit_margins(fig, [list(axes)], top=_TITLE, bottom=_XLABEL + legend)
    return fig


def _error_label(name: str, unit: str) -> str:
    """The y label of a state's estimation error: ``$\\hat{ψ} - ψ$ [mrad]``."""
    m, est = math_name(name), math_name(name, hat=True)
    what = f"${est} - {m}$" if m is not None else f"{pretty(name)}: estimate − true"
    shown = display(unit)[0]
    return f"{what} [{shown}]" if shown else what


def _state(name: str) -> str:
    """A state's name in a text: mathtext where :func:`math_name` reads it (ψ̇'s dot visible)."""
    m = math_name(name)
    return f"${m}$" if m is not None else pretty(name)


def _unmeasured_note(result: RunResult, outside: np.ndarray) -> str:
    """Why a paper-mode UBF box misses an unmeasured state (one C does not read), or ""."""
    if result.estimator != "ubf":
        return ""
    if result.config.get("estimator", {}).get("ubf", {}).get("update", "paper") != "paper":
        return ""
    measured = set(result.plant.measured.tolist())
    missed = [i for i in range(result.plant.n) if i not in measured and outside[:, i].any()]
    if not missed:
        return ""
    names = ", ".join(_state(result.plant.state_names[i]) for i in missed)
    return (f"{names} (unmeasured): paper-mode UBF never corrects it with data, and ρ is below the "
            "one-step model mismatch, so its box can miss; estimator.ubf.update: joint uses the "
            "data (docs/estimators.md §2.7)")  # fmt: skip


#: Height [in] of one line of the estimate figure's footnote (fontsize "small").
_NOTE_LINE = 0.17


def plot_estimate(result: RunResult) -> Figure:
    """Estimation error per state, in error form: ``x̂ − x`` (line) and the estimator's box
    relative to the true state, ``[x_lo − x, x_hi − x]`` (shaded; the UBF box, WIN window-end box
    or KF ±3σ band); each panel's y label names what it plots (``ψ̂ − ψ [mrad]``). The true
    state is inside the box exactly when the band covers zero; steps where it is outside are
    marked with red ticks at zero ("true state outside the box" in the legend). A two-line
    title; why a paper-mode UBF box misses an unmeasured state is a footnote below the legend.

    Lines carry gids ``error`` and ``outside``; the band is the PolyCollection with gid ``box``;
    the footnote is the figure text with gid ``note``.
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
            label="box edges relative to x: [x_lo − x, x_hi − x]",
        )
        ax.collections[-1].set_gid("box")
        ax.plot(t, s * err[:, i], color="tab:blue", lw=0.9, label="estimate error x̂ − x",
                gid="error")  # fmt: skip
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
            label="true state outside the box",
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
        ax.set_ylabel(_error_label(info.state_names[i], info.state_units[i]))
        ax.grid(True, alpha=0.3)
    columns = [axes[c * rows : (c + 1) * rows] for c in range(cols)]
    for column in columns:
        column[-1].set_xlabel(TIME_LABEL)
    note = _unmeasured_note(result, outside)
    lines = textwrap.wrap(note, int(13 * fig.get_figwidth()))
    below = _EDGE + len(lines) * _NOTE_LINE
    if lines:
        fig.text(0.5, _EDGE / fig.get_figheight(), "\n".join(lines), ha="center", va="bottom",
                 fontsize="small", color="0.25", gid="note")  # fmt: skip
    fig.legend(
        handles=[axes[0].collections[0], axes[0].get_lines()[0], axes[0].get_lines()[-1]],
        loc="lower center",
        bbox_to_anchor=(0.5, below / fig.get_figheight()),
        ncols=3,
        fontsize="small",
    )
    fig.suptitle(
        _title(result, "State estimate")
        + "\nerror form: x̂ − x and the box relative to x; the true state is in its box where the"
        " band covers 0"
    )
    top = _TITLE + _TITLE_LINE
    bottom = _XLABEL + _LEGEND_ROW + len(lines) * _NOTE_LINE
    _fit_margins(fig, columns, top=top, bottom=bottom)
    return fig
