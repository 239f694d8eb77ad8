"""Figures of one run and of the paper's comparisons (paper Fig. 2–4), from results only.

Every function takes :class:`~ubfmpc.loop.RunResult` values (a plot never
re-simulates) and returns a :class:`matplotlib.figure.Figure` built without pyplot, so no global
figure registry or interactive backend is involved; ``Figure.savefig`` renders PNGs with Agg.

Signals are shown in readable units: positions in mm, angles in mrad, velocities in mm/s and
mrad/s, torques in N·m, time in s. The paper's colours (Fig. 3–4 captions) are
:data:`PAPER_COLOURS`.

Functions
---------
plot_outputs, plot_tracking_error, plot_inputs, plot_estimate, plot_path : one run
plot_drawing : a plant's drawing (the 4-RRR wireframe: paper Fig. 2, left) on a given axes
plot_comparison_inputs, plot_comparison_outputs : several runs overlaid (paper Fig. 3, Fig. 4)
save_run_figures : the five one-run figures as PNGs, each written atomically

Modules: ``layout`` (colours, units, labels, margins), ``run`` (one run, any plant), ``robot``
(any plant's ``drawing``, the robot's workspace and path), ``compare`` (runs overlaid) and ``files``
(PNGs written atomically).
"""

from .compare import hold_window, plot_comparison_inputs, plot_comparison_outputs, plot_overlay
from .files import save_run_figures
from .layout import DISPLAY_UNITS, DPI, PAPER_COLOURS, display, paper_colour, pretty
from .robot import plot_drawing, plot_path, plot_plant
from .run import plot_estimate, plot_inputs, plot_outputs, plot_tracking_error

__all__ = [
    "DISPLAY_UNITS",
    "DPI",
    "PAPER_COLOURS",
    "display",
    "hold_window",
    "paper_colour",
    "plot_comparison_inputs",
    "plot_comparison_outputs",
    "plot_drawing",
    "plot_estimate",
    "plot_inputs",
    "plot_outputs",
    "plot_overlay",
    "plot_path",
    "plot_plant",
    "plot_tracking_error",
    "pretty",
    "save_run_figures",
]
