"""What every figure shares: the paper's colours, units shown in readable form, signal labels, and
fixed margins measured once per figure.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..loop import RunResult
from ..paper import combo_label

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


#: Combining accents (after NFD) and their mathtext commands: ψ̇ → ``\\dot{ψ}``.
_ACCENTS = {"\u0307": "dot", "\u0308": "ddot", "\u0302": "hat", "\u0303": "tilde", "\u0304": "bar"}


def math_name(name: str, hat: bool = False) -> str | None:
    """A one-letter signal name as mathtext without the ``$`` (``ψ̇`` → ``\\dot{ψ}``, ``x1`` →
    ``x_{1}``, ``x_TCP`` → ``x_\\mathrm{TCP}``), its accents drawn above the letter rather than
    as unicode combining marks (which Agg sets onto the letter, too small to see); ``hat``: the
    estimate's (``\\hat{\\dot{ψ}}``). ``None`` for any other name."""
    m = re.fullmatch(r"([^\W\d_])([\u0300-\u036f]*)(?:(\d+)|_([^\W_]+))?",
                     unicodedata.normalize("NFD", name))  # fmt: skip
    if m is None or any(mark not in _ACCENTS for mark in m.group(2)):
        return None
    base, marks, number, word = m.groups()
    for mark in marks:
        base = f"\\{_ACCENTS[mark]}{{{base}}}"
    if hat:
        base = f"\\hat{{{base}}}"
    return base + (f"_{{{number}}}" if number else f"_\\mathrm{{{word}}}" if word else "")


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
    return np.asarray(result.config["sensor"]["noise_bound"], dtype=float)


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
