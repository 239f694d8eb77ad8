"""Drawings of a plant: any plant's :class:`~ubfmpc.plants.drawing.Drawing` on an axes, the
4-RRR robot's workspace and path (the paper's Fig. 2), a drawable plant at the start and end.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..loop import RunResult
from ..plants.drawing import Drawing
from ..plants.pkm4rrr import PKM
from .layout import (
    _AXES_TITLE,
    _EDGE,
    _LEGEND_ROW,
    _TITLE,
    _XLABEL,
    PAPER_COLOURS,
    _done,
    _fit_margins,
    _fixed_figure,
    _sub,
    _title,
)


def plot_drawing(
    ax: Axes,
    drawing: Drawing,
    *,
    scale: float = 1.0,
    colour: str = "k",
    alpha: float = 1.0,
    annotate: bool = True,
) -> dict[str, Any]:
    """Draw a plant's :class:`~ubfmpc.plants.drawing.Drawing` on ``ax``, coordinates × ``scale``
    (1e3: m to mm), styled by role: a ``frame`` thin grey, a ``link`` thick in ``colour``, a
    ``body`` closed and filled; ``drive`` marks open circles (labelled when ``annotate``),
    ``joint`` marks dots, ``tool`` marks a cross.

    Returns the artists by the parts' names (each Line2D carries its name as gid).
    """
    s = scale
    art: dict[str, Any] = {}
    for line in drawing.lines:
        xy = s * (np.vstack([line.xy, line.xy[:1]]) if line.role == "body" else line.xy)
        if line.role == "body":
            ax.fill(xy[:, 0], xy[:, 1], color="tab:orange", alpha=0.25 * alpha, lw=0)
        style = _LINE_STYLE[line.role]
        (art[line.name],) = ax.plot(
            xy[:, 0], xy[:, 1], color=style.get("color", colour), alpha=alpha, gid=line.name,
            **{k: v for k, v in style.items() if k != "color"},
        )  # fmt: skip
    for marks in drawing.marks:
        xy = s * marks.xy
        style = dict(_MARK_STYLE[marks.role])
        if marks.role == "drive":
            style["mec"] = colour
        else:
            style["color"] = colour
        (art[marks.name],) = ax.plot(
            xy[:, 0], xy[:, 1], ls="none", alpha=alpha, gid=marks.name, **style
        )
        if annotate:
            centre = xy.mean(axis=0)
            for p, label in zip(xy, marks.labels, strict=False):
                d = p - centre
                d = d / (np.linalg.norm(d) or 1.0)
                ax.annotate(
                    _label(label), p, xytext=(12 * d[0], 12 * d[1]), textcoords="offset points",
                    ha="center", va="center", fontsize="small",
                )  # fmt: skip
    ax.set_aspect("equal")
    return art


#: How each role of a drawing's lines and marks is drawn (matplotlib keyword arguments).
_LINE_STYLE: dict[str, dict[str, Any]] = {
    "frame": {"color": "0.55", "lw": 1.0, "ls": "-"},
    "link": {"lw": 2.0},
    "body": {"lw": 1.8},
}
_MARK_STYLE: dict[str, dict[str, Any]] = {
    "drive": {"marker": "o", "ms": 11, "mfc": "white", "mew": 1.8},
    "joint": {"marker": "o", "ms": 4.5},
    "tool": {"marker": "+", "ms": 10, "mew": 1.5},
}


def _label(text: str) -> str:
    """``"A1"`` as A with subscript 1 (a trailing number becomes a subscript)."""
    head = text.rstrip("0123456789")
    return _sub(head, int(text[len(head) :])) if head != text else text


def plot_path(result: RunResult, pkm: PKM, pose_index: int | None = None) -> Figure:
    """Paper Fig. 2 style: the workspace in the XY plane with the robot wireframe, the
    reference path ``w`` (magenta, dashed) and the true TCP path (left), and the path in detail
    with the numbered turning points (right). Axes in mm.

    The robot is drawn at the home pose ``x_0`` (``pose_index=None``) or at the true pose of
    step ``pose_index``; faint magenta outlines show the platform at the turning points.
    Lines carry gids ``reference``, ``true`` and the parts' names of ``PKM.drawing``.
    """
    fig = _fixed_figure(12.0, 6.4)
    ax_ws, ax_path = fig.subplots(1, 2)
    n = _done(result)
    k = 0 if pose_index is None else int(pose_index)
    pose = result.x[k, :3]
    mm = 1e3
    pts = _turning_points(result.w)
    for j, p in enumerate(pts):  # the platform at each turning point: shows the range of ψ
        q = _platform_joints(pkm, p)
        ax_ws.plot(mm * q[:, 0], mm * q[:, 1], color="m", lw=0.8, alpha=0.35, gid="ghost",
                   label="platform at the turning points" if j == 0 else None)  # fmt: skip
    drawing = pkm.drawing(pose)
    plot_drawing(ax_ws, drawing, scale=mm)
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
    _square_limits(ax_ws, mm * np.vstack(drawing.extent()), margin=0.1)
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
    ghost = [ln for ln in ax_ws.get_lines() if ln.get_gid() == "ghost"][:1]
    fig.legend(
        handles=[*ax_path.get_lines()[:2], *ghost],
        loc="lower center",
        bbox_to_anchor=(0.5, _EDGE / fig.get_figheight()),
        ncols=3,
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
    """The closed platform outline B_1 … B_4, B_1, (5, 2) [m], at the pose ``y`` (3,)."""
    B = pkm.drawing(y)["platform"].xy
    return np.vstack([B, B[:1]])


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


def plot_plant(result: RunResult, plant: Any) -> Figure:
    """The plant's own :class:`~ubfmpc.plants.drawing.Drawing` (``plant.drawing(x)``) at the
    first and at the last recorded state, on equal axes with the same limits."""
    fig = _fixed_figure(10.0, 5.2)
    axes = fig.subplots(1, 2)
    n = _done(result)
    steps = (0, n - 1)
    drawings = [plant.drawing(result.x[k]) for k in steps]
    corners = np.vstack([c for d in drawings for c in d.extent()])
    for ax, k, drawing in zip(axes, steps, drawings, strict=True):
        plot_drawing(ax, drawing)
        _square_limits(ax, corners, margin=0.1, minimum=1e-9)
        ax.set_xlabel(f"x [{drawing.unit}]")
        ax.set_ylabel(f"y [{drawing.unit}]")
        ax.set_title(f"t = {result.t[k]:.2f} s", fontsize="medium")
    fig.suptitle(_title(result, "Plant"))
    _fit_margins(fig, [[axes[0]], [axes[1]]], top=_TITLE + _AXES_TITLE, bottom=_XLABEL)
    return fig
