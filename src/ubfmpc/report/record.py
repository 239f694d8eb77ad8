"""What a report made: the :class:`Report` record that :func:`~ubfmpc.report.make_report`
returns and ``report.md`` renders."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..archive import StoredRun
from .claims import Claim
from .study import Study
from .tables import table1_grid


@dataclass(frozen=True)
class Report:
    """What :func:`make_report` made.

    archive, out_dir : the paths read and written.
    runs : the complete runs used (each a :class:`~ubfmpc.archive.StoredRun` without its
        trajectories), by group then seed.
    failed : runs excluded — failed, damaged (status ``"damaged"``), or without a
        classifiable config.
    table1_rows : Table I in long form (:func:`table1_rows`; SI units, ``label`` to display),
        from the runs of the paper's robot only.
    study : the study's axes and groups (:class:`~ubfmpc.report.study.Study`);
    study_rows : its tidy table (:func:`~ubfmpc.report.study.study_rows`).
    claims : the :class:`Claim` (a)–(f) with verdicts and numbers.
    figures : figure name → written paths (PNG, PDF); skipped figures are absent.
    notes : figures skipped and why, warnings about the groups.
    files : every file written into ``out_dir``.
    provenance : archive path, ubfmpc version of the report and of the runs, git commits.
    """

    archive: Path
    out_dir: Path
    runs: list[StoredRun]
    failed: list[StoredRun]
    table1_rows: list[dict[str, Any]]
    claims: list[Claim]
    figures: dict[str, list[Path]]
    notes: list[str]
    files: list[Path]
    provenance: dict[str, Any] = field(default_factory=dict)
    study: Study | None = None
    study_rows: list[dict[str, Any]] = field(default_factory=list)

    def table1_grid(self) -> tuple[list[str], list[list[str]]]:
        """Header and rows of Table I as strings, laid out as the paper's (see
        :func:`table1_grid`)."""
        return table1_grid(self.table1_rows)
