"""HiGHS models for the estimators' LPs, created without the solver's start-up banner.

highspy 1.16 prints "Running HiGHS …" to the C-level standard output when a ``Highs`` object is
constructed, before any option can be set, which would interleave solver chatter with the
command line's output (and once per sweep worker). :func:`quiet_highs` constructs the object
with file descriptor 1 pointed at ``/dev/null`` and returns it with ``output_flag`` off and one
thread (a run is serial; parallelism comes from processes).
"""

from __future__ import annotations

import os
import sys

import highspy

HIGHS_THREADS = 1
"""``threads`` of every estimator's HiGHS model: one (a run is serial; parallelism comes from
processes). HiGHS (1.16) keeps one thread scheduler per process, sized by the first solve; if
another user of the process sized it differently (e.g. the default, all cores), a run asking
for 1 is refused: :func:`run_highs` then repeats it with the default."""


def quiet_highs() -> highspy.Highs:
    """A new ``highspy.Highs`` with logging off, ``HIGHS_THREADS`` threads and no banner on
    standard output; solve it with :func:`run_highs`."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
            h.setOptionValue("output_flag", False)
            h.setOptionValue("threads", HIGHS_THREADS)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return h


def run_highs(h: highspy.Highs) -> None:
    """``h.run()``; a run refused because the process-wide HiGHS scheduler was sized with another
    thread count (HiGHS 1.16 keeps one per process, sized by the first solve: a default-option
    user elsewhere in the process sizes it to all cores) is repeated with the default
    ``threads`` (0), which accepts the existing scheduler."""
    if h.run() == highspy.HighsStatus.kError:
        h.setOptionValue("threads", 0)
        h.run()
