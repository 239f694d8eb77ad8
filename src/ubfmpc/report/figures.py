"""The paper's figures from archived runs: Fig. 2 (wireframe and path), Fig. 3 (inputs, Exp. I),
Fig. 4 (outputs over the hold, Exp. II) and the estimation bands; each as PNG and PDF.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..archive import Archive, StoredRun, load_result
from ..loop import RunResult
from ..paper import COST_NAMES, combo_label
from ..plots.files import save_figure
from .groups import _combo, _exp, _sort_key

#: Width of the zoom window of Fig. 3 [s].
FIG3_WINDOW = 1.5


#: Inputs (0-based) and outputs (0-based) of the paper's Fig. 3 and Fig. 4.
FIG3_INPUTS = (1, 3)


FIG4_OUTPUTS = (0, 1)


_DPI = 120


# --------------------------------------------------------------------------- figures
class _MissingRunsError(Exception):
    """A figure cannot be drawn from this archive; the message says which runs are missing."""


def _save_figure(fig: Figure, out_dir: Path, stem: str) -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``, each written atomically."""
    return [save_figure(fig, out_dir / f"{stem}.{ext}", dpi=_DPI) for ext in ("png", "pdf")]


def fig3_window(
    results: Sequence[RunResult], inputs: Sequence[int] = FIG3_INPUTS, width: float = FIG3_WINDOW
) -> tuple[float, float]:
    """The zoom window of Fig. 3: the ``width``-second span, centred while the reference moves,
    with the largest summed input activity Σ_runs Σ_j Σ_k |u_{k,j} − u_{k−1,j}| over ``inputs``.

    The paper zooms on a part of the motion where the inputs differ; the increments are what
    separates a smooth from a rough input. Falls back to the whole run if it is shorter.
    """
    T = min(r.n_steps for r in results)
    t = results[0].t[:T]
    Ts = float(t[1] - t[0]) if T > 1 else 1.0
    n = max(1, round(width / Ts))
    if n >= T - 1:
        return float(t[0]), float(t[-1])
    activity = np.zeros(T - 1)
    for r in results:
        du = np.abs(np.diff(r.u[:T][:, list(inputs)], axis=0)).sum(axis=1)
        activity += np.nan_to_num(du)
    sums = np.convolve(activity, np.ones(n), mode="valid")  # start s: diffs s … s+n−1
    moving = np.any(np.diff(results[0].w[:T], axis=0) != 0.0, axis=1)
    centre_moving = moving[np.arange(sums.size) + n // 2]
    if centre_moving.any():
        sums = np.where(centre_moving, sums, -np.inf)
    s = int(np.argmax(sums))
    return float(t[s]), float(t[s + n])


def _fig2(stored: StoredRun, res: RunResult) -> Figure:
    from ..config import ConfigError, build_plant, validate_config
    from ..plots import plot_path

    try:
        robot, _ = build_plant(validate_config(dict(stored.config), f"run {stored.run_id}"))
    except ConfigError as exc:  # e.g. written by another version of ubfmpc
        raise _MissingRunsError(
            f"the config of run {stored.run_id} does not validate: {exc}"
        ) from None
    fig = plot_path(res, robot)
    fig.suptitle(
        "Fig. 2 — robot wireframe (home pose) and the testing trajectory (reference, magenta); "
        f"true TCP path of {combo_label(res.estimator, res.cost)}, Exp. I, seed {res.seed}",
        fontsize="medium",
    )
    return fig


def _fig3(by_label: Mapping[str, RunResult], seed: int) -> Figure:
    from ..plots import plot_comparison_inputs

    window = fig3_window(list(by_label.values()))
    fig = plot_comparison_inputs(by_label, inputs=FIG3_INPUTS, window=window)
    fig.suptitle(
        f"Fig. 3 — Exp. I, seed {seed}: inputs $u_2$ (left) and $u_4$ (right), zoom "
        f"{window[0]:.2f}–{window[1]:.2f} s\n(the {FIG3_WINDOW:g} s of motion with the largest "
        "Σ(|Δu₂| + |Δu₄|) over the runs shown)",
        fontsize="medium",
    )
    return fig


def _fig4(by_label: Mapping[str, RunResult], seed: int) -> Figure:
    from ..plots import hold_window, plot_comparison_outputs

    first = next(iter(by_label.values()))
    window = hold_window(first)
    fig = plot_comparison_outputs(by_label, outputs=FIG4_OUTPUTS, window=window)
    fig.suptitle(
        f"Fig. 4 — Exp. II, seed {seed}: true outputs $y_1$ (left) and $y_2$ (right) over the "
        f"hold, {window[0]:.2f}–{window[1]:.2f} s, reference magenta",
        fontsize="medium",
    )
    return fig


def _band_figure(by_label: Mapping[str, RunResult], cost: str, seed: int) -> Figure:
    """Box width x_hi − x_lo per state of each estimator (log scale); the paper's UBF and WIN
    are drawn last (on top), other variants dashed. Each axes' title gives the RMSE of x̂ − x."""
    from ..plots import display, paper_colour, pretty

    first = next(iter(by_label.values()))
    info = first.plant  # names, units and the measured states from the run, not from constants
    n, rows = info.n, -(-info.n // 2)
    units = [display(u) for u in info.state_units]
    scale = np.array([f for _, f in units])
    # state → the output that measures it alone (a unit row of C): where a strip bounds the box
    measured = {
        int(np.flatnonzero(row)[0]): i for i, row in enumerate(info.C) if np.sum(row != 0) == 1
    }
    fig = Figure(figsize=(11.0, 8.0 * rows / 3), dpi=_DPI, layout="constrained")
    grid = fig.add_gridspec(rows, 2)
    axes: list[Axes] = []
    for i in range(n):
        axes.append(fig.add_subplot(grid[i % rows, i // rows], sharex=axes[0] if axes else None))
    extra = iter(f"C{j}" for j in (4, 5, 6, 7, 8, 9))
    r_noise = first.config["sensor"]["noise_bound"] if first.config else None
    paper_first = sorted(by_label.items(), key=lambda kv: paper_colour(kv[0]) is not None)
    lows: list[np.ndarray] = []
    rms_text: list[list[str]] = [[] for _ in range(n)]
    for label, res in by_label.items():  # in the table's order
        rms = scale * np.sqrt(np.nanmean((res.x_hat - res.x)[1:] ** 2, axis=0))
        for i in range(n):
            rms_text[i].append(f"{label.split(' & ')[0]} {rms[i]:.3g}")
    for label, res in paper_first:
        colour = paper_colour(label) or next(extra)
        name = label.split(" & ")[0]
        width = scale * (res.x_hi - res.x_lo)
        ls = "-" if paper_colour(label) is not None else "--"
        for i, ax in enumerate(axes):
            ax.plot(res.t, width[:, i], color=colour, lw=1.0, ls=ls, label=name, gid=label)
        finite = width[1:][np.isfinite(width[1:]).all(axis=1)]
        if finite.size:
            lows.append(np.percentile(finite, 0.5, axis=0))
    for i, ax in enumerate(axes):
        if i in measured and r_noise is not None:  # a state its own output measures
            strip = 2 * scale[i] * r_noise[measured[i]]
            ax.axhline(strip, color="0.4", ls=":", lw=1.0, label="2r (measurement strip)")
        ax.set_yscale("log")
        if lows:  # the prior box at k = 0 may be far narrower; do not let it set the scale
            low = float(np.min([lo[i] for lo in lows]))
            if low > 0:
                ax.set_ylim(bottom=0.5 * low)
        name, unit = pretty(info.state_names[i]), units[i][0]
        ax.set_ylabel(f"width {name} [{unit}]")
        ax.set_title(f"RMSE of x̂ − x [{unit}]: " + ", ".join(rms_text[i]), fontsize="x-small")
        ax.grid(True, which="both", alpha=0.3)
        if i % rows == rows - 1 or i == n - 1:
            ax.set_xlabel("time t [s]")
    fig.legend(handles=axes[0].get_lines(), loc="outside lower center", ncols=6, fontsize="small")
    kinds = {"ubf": "UBF box", "win": "WIN window-end box", "kf": "KF ±3σ",
             "zono": "zonotope filter's box"}  # fmt: skip
    order = {k: i for i, k in enumerate(kinds)}
    shown = sorted({r.estimator for r in by_label.values()}, key=lambda k: (order.get(k, 9), k))
    what = ", ".join(kinds.get(k, k) for k in shown)
    fig.suptitle(
        f"Estimation bands — Exp. I, {COST_NAMES.get(cost, cost)}, seed {seed}: box width "
        f"x_hi − x_lo per state ({what}), log scale",
        fontsize="medium",
    )
    return fig


def _pick(
    entries: Sequence[StoredRun], experiment: str, combos: Sequence[tuple[str, str]]
) -> tuple[int, dict[tuple[str, str], StoredRun]]:
    """The runs of ``combos`` on ``experiment`` at the smallest seed present (preferring the
    smallest seed all of them share)."""
    cands = [e for e in entries if _exp(e) == experiment and _combo(e) in combos]
    if not cands:
        return -1, {}
    by_combo: dict[tuple[str, str], set[int]] = {}
    for e in cands:
        by_combo.setdefault(_combo(e), set()).add(e.seed)
    shared = set.intersection(*by_combo.values())
    seed = min(shared) if shared else min(e.seed for e in cands)
    chosen: dict[tuple[str, str], StoredRun] = {}
    for e in cands:
        if e.seed == seed and _combo(e) not in chosen:
            chosen[_combo(e)] = e
    return seed, {c: chosen[c] for c in combos if c in chosen}


def _missing(combos: Sequence[tuple[str, str]], have: Mapping[tuple[str, str], Any]) -> str:
    return ", ".join(combo_label(*c) for c in combos if c not in have)


#: The report's figures of the paper: file stem → caption (report.md); the one registry that
#: both the drawing (:func:`_make_figures`) and the Markdown read, so a figure is never written
#: without being linked.
FIGURE_CAPTIONS = {
    "fig2-wireframe": "Fig. 2 — robot wireframe and the testing trajectory",
    "fig3-inputs": "Fig. 3 — Exp. I, zoomed u₂ and u₄ of the four combinations",
    "fig4-outputs": "Fig. 4 — Exp. II, zoomed y₁ and y₂ over the hold, reference magenta",
    "estimation-bands": "Estimation bands — box width per state, each estimator, Exp. I",
}


def _make_figures(
    archive: Archive, entries: Sequence[StoredRun], out_dir: Path
) -> tuple[dict[str, list[Path]], list[str]]:
    figures: dict[str, list[Path]] = {}
    notes: list[str] = []
    # Fig. 3/4 overlay order: the paper's caption order, so UBF (red) lands on top
    paper = [("win", "stcf"), ("win", "incf"), ("ubf", "stcf"), ("ubf", "incf")]

    def load(e: StoredRun) -> RunResult:
        return load_result(archive, e.run_id)

    def fig2() -> Figure:
        exp1 = [e for e in entries if _exp(e) == "I"]
        if not exp1:
            raise _MissingRunsError("no complete Exp. I run")
        first = sorted(exp1, key=lambda e: (*_sort_key(_combo(e)), e.seed))[0]
        return _fig2(first, load(first))

    def paper_comparison(experiment: str, fig: str, draw: Callable[..., Figure]) -> Figure:
        """Fig. 3 (Exp. I) or Fig. 4 (Exp. II): the paper's four combinations, one seed."""
        seed, have = _pick(entries, experiment, paper)
        where = f"no complete Exp. {experiment} run"
        if not have:
            raise _MissingRunsError(f"{where} of the paper's four combinations")
        if len(have) < len(paper):
            notes.append(f"{fig} lacks {_missing(paper, have)} ({where})")
        return draw({combo_label(*c): load(e) for c, e in have.items()}, seed)

    def fig3() -> Figure:
        return paper_comparison("I", "Fig. 3", _fig3)

    def fig4() -> Figure:
        return paper_comparison("II", "Fig. 4", _fig4)

    def bands() -> Figure:
        exp1 = [e for e in entries if _exp(e) == "I"]
        if not exp1:
            raise _MissingRunsError("no complete Exp. I run")
        costs = {e.cost for e in exp1}
        cost = "incf" if "incf" in costs else sorted(costs)[0]
        variants = sorted(
            {_combo(e)[0] for e in exp1 if e.cost == cost}, key=lambda v: _sort_key((v, cost))
        )
        seed, have = _pick(entries, "I", [(v, cost) for v in variants])
        return _band_figure({combo_label(*c): load(e) for c, e in have.items()}, cost, seed)

    makers: dict[str, Callable[[], Figure]] = {
        "fig2-wireframe": fig2,
        "fig3-inputs": fig3,
        "fig4-outputs": fig4,
        "estimation-bands": bands,
    }
    for stem in FIGURE_CAPTIONS:
        try:
            fig = makers[stem]()
        except _MissingRunsError as why:
            notes.append(f"{stem} skipped: {why}")
            continue
        figures[stem] = _save_figure(fig, out_dir, stem)
    return figures, notes
