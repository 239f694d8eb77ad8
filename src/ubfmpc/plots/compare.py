"""Several runs overlaid: inputs (the paper's Fig. 3) and outputs (the paper's Fig. 4)."""

from __future__ import annotations

import textwrap
from collections.abc import Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..loop import RunResult
from ..metrics import HOLD_SETTLING
from .layout import (
    PAPER_COLOURS,
    TIME_LABEL,
    _axis_label,
    _figure,
    _window_mask,
    display,
    paper_colour,
    pretty,
)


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


#: Width of one column of :func:`plot_overlay` [in], and the least width of the figure (that of
#: matplotlib's default figure), which its title and legend need when the plant has one output
#: and one input.
OVERLAY_COLUMN, OVERLAY_MIN_WIDTH = 3.6, 6.4
#: Characters per inch of the suptitle (default size) and of the legend (``small``): what wraps
#: the one and sets the columns of the other to the figure's width.
_TITLE_CHARS, _LEGEND_CHARS = 9.0, 11.0


def plot_overlay(results_by_label: Mapping[str, RunResult]) -> Figure:
    """Several runs overlaid (``ubfmpc compare --plot``): their true outputs against the
    reference (top row), their tracking errors ``C x − w`` (middle) and their inputs (bottom),
    one column per output or input, in the display units of the first run's plant. The width
    follows the plant (a column per output or input, at least :data:`OVERLAY_MIN_WIDTH`); the
    title wraps and the legend (the labels, one per run) takes as many columns as fit."""
    runs = list(results_by_label.items())
    info = runs[0][1].plant
    cols = max(info.ny, info.nu)
    width = max(OVERLAY_COLUMN * cols, OVERLAY_MIN_WIDTH)
    fig = _figure(width, 8.2)
    axes = fig.subplots(3, cols, squeeze=False, sharex=True)
    for j, (label, res) in enumerate(runs):
        colour = _run_colour(label, j)
        y_true = res.x @ res.plant.C.T
        for i in range(info.ny):
            shown, s = display(info.output_units[i])
            axes[0, i].plot(res.t, s * y_true[:, i], color=colour, lw=1.0, label=label)
            axes[1, i].plot(res.t, s * (y_true[:, i] - res.w[:, i]), color=colour, lw=0.9)
            if j == 0:
                axes[0, i].plot(res.t, s * res.w[:, i], color=PAPER_COLOURS["reference"],
                                ls="--", lw=1.0, label="reference w")  # fmt: skip
                axes[0, i].set_ylabel(_axis_label(info.output_names[i], info.output_units[i]))
                axes[1, i].set_ylabel(f"{pretty(info.output_names[i])} − w"
                                      + (f" [{shown}]" if shown else ""))  # fmt: skip
        for k in range(info.nu):
            shown, s = display(info.input_units[k])
            axes[2, k].plot(res.t, s * res.u[:, k], color=colour, lw=0.9)
            if j == 0:
                axes[2, k].set_ylabel(_axis_label(info.input_names[k], info.input_units[k]))
    for row in range(3):
        used = info.ny if row < 2 else info.nu
        for c in range(cols):
            ax = axes[row, c]
            ax.set_visible(c < used)
            ax.grid(True, alpha=0.3)
            if row == 2:
                ax.set_xlabel(TIME_LABEL)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fit = int(width * _LEGEND_CHARS) // (max(map(len, labels)) + 4)  # + the line's sample
    fig.legend(handles, labels, loc="outside lower center", ncols=max(1, min(fit, len(labels))),
               fontsize="small")  # fmt: skip
    title = "Runs compared: outputs (top), tracking errors C x − w (middle), inputs (bottom)"
    fig.suptitle("\n".join(textwrap.wrap(title, int(width * _TITLE_CHARS))))
    return fig
