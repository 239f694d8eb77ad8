"""HiGHS models for the estimators' LPs, created without the solver's start-up banner.

highspy 1.16 prints "Running HiGHS …" to the C-level standard output when a ``Highs`` object is
constructed, before any option can be set, which would interleave solver chatter with the
command line's output (and once per sweep worker). :func:`quiet_highs` constructs the object
with file descriptor 1 pointed at ``/dev/null`` and returns it with ``output_flag`` off.
"""

from __future__ import annotations

import os
import sys

import highspy


def quiet_highs() -> highspy.Highs:
    """A new ``highspy.Highs`` with logging off and no banner on standard output."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
            h.setOptionValue("output_flag", False)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return h
