"""A plant's picture as data: named polylines and marked points in a plane.

A plant that can be drawn returns a :class:`Drawing` from ``drawing(x)``; ``ubfmpc.plots``
turns it into matplotlib artists. The plant itself draws nothing and imports no plotting
library, so the numerical core stays free of figures.

Coordinates are in the plant's length unit (``Drawing.unit``, e.g. ``"m"``); each polyline and
each group of marks has a name (the artist's gid in the figure) and a role that chooses its
style:

- lines: ``"frame"`` (the fixed structure, thin grey), ``"link"`` (moving bodies, thick),
  ``"body"`` (a closed outline, filled);
- marks: ``"drive"`` (actuated joints, open circles), ``"joint"`` (passive joints, dots),
  ``"tool"`` (the point the outputs measure, a cross).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

LineRole = Literal["frame", "link", "body"]
MarkRole = Literal["drive", "joint", "tool"]
LINE_ROLES: tuple[LineRole, ...] = ("frame", "link", "body")
MARK_ROLES: tuple[MarkRole, ...] = ("drive", "joint", "tool")


def _points(name: str, xy: object) -> np.ndarray:
    """``xy`` as a finite float array of shape (K, 2), K ≥ 1."""
    a = np.array(xy, dtype=float)
    if a.ndim == 1 and a.shape == (2,):
        a = a[None]
    if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] < 1 or not np.all(np.isfinite(a)):
        raise ValueError(f"drawing {name!r}: expected finite (K, 2) points, got shape {a.shape}")
    return a


@dataclass(frozen=True)
class Line:
    """A polyline through ``xy`` (K, 2); a ``"body"`` is closed back to its first point."""

    name: str
    xy: np.ndarray
    role: LineRole = "link"

    def __post_init__(self) -> None:
        if self.role not in LINE_ROLES:
            raise ValueError(f"drawing {self.name!r}: role must be one of {LINE_ROLES}")
        object.__setattr__(self, "xy", _points(self.name, self.xy))


@dataclass(frozen=True)
class Marks:
    """Marked points ``xy`` (K, 2), optionally labelled one by one (``labels``: K strings)."""

    name: str
    xy: np.ndarray
    role: MarkRole = "joint"
    labels: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.role not in MARK_ROLES:
            raise ValueError(f"drawing {self.name!r}: role must be one of {MARK_ROLES}")
        xy = _points(self.name, self.xy)
        if self.labels and len(self.labels) != xy.shape[0]:
            raise ValueError(
                f"drawing {self.name!r}: {xy.shape[0]} points, {len(self.labels)} labels"
            )
        object.__setattr__(self, "xy", xy)
        object.__setattr__(self, "labels", tuple(str(s) for s in self.labels))


@dataclass(frozen=True)
class Drawing:
    """A plant at one state: ``lines`` drawn first, then ``marks``, in ``unit`` (a length)."""

    lines: tuple[Line, ...] = ()
    marks: tuple[Marks, ...] = ()
    unit: str = "m"
    _names: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "lines", tuple(self.lines))
        object.__setattr__(self, "marks", tuple(self.marks))
        names = tuple(p.name for p in self.parts())
        if len(set(names)) != len(names):
            raise ValueError(f"drawing: names must be unique, got {names}")
        if not names:
            raise ValueError("drawing: nothing to draw (no lines, no marks)")
        object.__setattr__(self, "_names", names)

    def parts(self) -> tuple[Line | Marks, ...]:
        """The lines, then the marks."""
        return (*self.lines, *self.marks)

    def __getitem__(self, name: str) -> Line | Marks:
        """The line or the marks called ``name``."""
        for part in self.parts():
            if part.name == name:
                return part
        raise KeyError(f"drawing has no part {name!r} (it has {', '.join(self._names)})")

    def extent(self) -> tuple[np.ndarray, np.ndarray]:
        """The lower-left and upper-right corners (2,) of everything drawn."""
        pts = np.vstack([p.xy for p in self.parts()])
        return pts.min(axis=0), pts.max(axis=0)
