"""Figure files, each written atomically (:func:`atomic_file`): the one-run PNGs, the encoding
overlapped with drawing the next figure, and any figure in the format of its extension
(:func:`save_figure`, checked first with :func:`figure_path_problem`).
"""

from __future__ import annotations

import contextlib
import gc
import io
import os
import uuid
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, BinaryIO

from matplotlib import image as mimage
from matplotlib.figure import Figure

from ..loop import RunResult
from ..plants.base import PLANT_ERRORS, describe
from ..plants.pkm4rrr import PKM
from .layout import DPI
from .robot import plot_path, plot_plant
from .run import plot_estimate, plot_inputs, plot_outputs, plot_tracking_error


class PlantDrawWarning(UserWarning):
    """The plant's own ``drawing`` failed: its figure is skipped, the others are written."""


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


@contextlib.contextmanager
def atomic_file(path: Path) -> Iterator[BinaryIO]:
    """A new binary file for ``path``: written as a temporary file beside it and renamed over
    ``path`` (``os.replace``) only when the block ends; on any error, Ctrl-C included, the
    temporary is removed and ``path`` is left as it was — never a truncated file."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "xb") as fh:  # the umask's file mode, unlike mkstemp's 0600
            yield fh
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def figure_formats() -> dict[str, str]:
    """The file formats ``Figure.savefig`` writes: extension (no dot) → description."""
    from matplotlib.backend_bases import FigureCanvasBase

    return FigureCanvasBase.get_supported_filetypes()


def figure_path_problem(path: Path) -> str | None:
    """Why a figure cannot be written to ``path`` — a directory, a missing or unwritable
    directory, no or an unknown extension (the format is the extension's) — or ``None``;
    checked before drawing."""
    formats = figure_formats()
    examples = f"e.g. {path.with_suffix('.png').name} or {path.with_suffix('.pdf').name}"
    if path.is_dir():
        return f"{path} is a directory; give the figure's file name, e.g. {path / 'compare.png'}"
    if not path.parent.is_dir():
        return f"{path}: directory {path.parent} does not exist; create it or give another path"
    if not os.access(path.parent, os.W_OK | os.X_OK):
        return f"{path}: directory {path.parent} is not writable; give another path"
    ext = path.suffix.lower().removeprefix(".")
    if ext in formats:
        return None
    known = ", ".join(f".{e}" for e in sorted(formats))
    if not ext:
        return f"{path}: no file extension, so no image format; give one ({examples})"
    if ext in ("h5", "hdf5"):
        return f"{path}: .{ext} is an archive, not an image format; give an image path ({examples})"
    return f"{path}: .{ext} is not an image format matplotlib writes ({known})"


def save_figure(fig: Figure, path: Path, dpi: int = DPI) -> Path:
    """Write ``fig`` to ``path`` atomically (:func:`atomic_file`), in the format of its
    extension; returns ``path``."""
    with atomic_file(path) as fh:
        fig.savefig(fh, format=path.suffix.lower().removeprefix("."), dpi=dpi)
    return path


def _write_png(rgba: memoryview, path: Path) -> None:
    """Encode ``rgba`` (H, W, 4) as PNG to ``path`` atomically (:func:`atomic_file`).

    zlib level 3 instead of Pillow's 6: half the encoding time for ≈5 % larger files.
    """
    with atomic_file(path) as fh:
        mimage.imsave(fh, rgba, format="png", dpi=DPI, pil_kwargs={"compress_level": 3})


def save_run_figures(result: RunResult, plant: Any, out_dir: str | Path, stem: str) -> list[Path]:
    """Write the one-run figures as ``<stem>-outputs.png``, ``-error``, ``-inputs``,
    ``-estimate`` and, for a plant that draws itself, ``-path`` (the robot: workspace and path,
    paper Fig. 2) or ``-plant`` (its ``drawing`` at the start and the end) into ``out_dir``
    (created if missing); returns their paths. A user plant's ``drawing`` that fails skips its
    figure with a :class:`PlantDrawWarning`.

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
    elif callable(getattr(plant, "drawing", None)):
        makers["plant"] = lambda: plot_plant(result, plant)
    paths = []
    # Drawing stays in this thread (matplotlib is not thread-safe); only the PNG encoding,
    # pure Pillow/zlib that releases the GIL, runs in a worker, overlapping the next figure.
    with ThreadPoolExecutor(max_workers=1) as encoder:
        pending = []
        for kind, make in makers.items():
            path = out / f"{stem}-{kind}.png"
            try:
                pixels = _render(make())
            except PLANT_ERRORS as exc:
                if kind != "plant":
                    raise
                warnings.warn(
                    f"{path.name} not written: the plant's drawing failed: {describe(exc)}",
                    PlantDrawWarning,
                    stacklevel=2,
                )
                continue
            pending.append(encoder.submit(_write_png, pixels, path))
            paths.append(path)
            gc.collect()  # a Figure is a web of cycles: free each before drawing the next
        for done in pending:
            done.result()  # re-raises an encoding or file error here
    return paths
