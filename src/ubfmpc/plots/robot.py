"""Drawings of a plant: the 4-RRR robot's wireframe and its workspace path (the paper's Fig. 2),
and any plant's own ``draw``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from ..loop import RunResult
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
    for j, p in enumerate(pts):  # the platform at each turning point: shows the range of ψ
        q = _platform_joints(pkm, p)
        q = np.vstack([q, q[:1]])
        ax_ws.plot(mm * q[:, 0], mm * q[:, 1], color="m", lw=0.8, alpha=0.35, gid="ghost",
                   label="platform at the turning points" if j == 0 else None)  # fmt: skip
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
