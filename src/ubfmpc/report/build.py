"""``make_report``: read an archive, decide the claims, write the tables, figures and ``report.md``
(and ``/tables/table1`` into the archive).

Into ``out_dir`` it writes

* ``table1.md`` / ``table1.csv`` / ``table1.tex`` — Table I (Experiment I, RMSE_i of eq. 31,
  × 10⁻³) as mean ± std over seeds, the paper's value beside each, plus extra columns for any
  other estimator variant in the archive (KF, UBF joint update, …), from the robot's runs
  (only when some Experiment I run is at the paper's settings);
* ``fig2-wireframe``, ``fig3-inputs``, ``fig4-outputs``, ``estimation-bands`` — each as PNG and
  PDF; a figure whose runs are missing is skipped with a note;
* ``study.csv`` / ``study.md`` — every figure of merit per group of the study's axes (the keys
  whose values differ between the runs; :mod:`ubfmpc.report.study`), and
  ``study-<key>.png``/``.pdf`` — the main figures of merit against each numeric axis (a heatmap
  ``study-heatmap-<key>-<key>`` for two numeric axes; :mod:`ubfmpc.report.trends`), and for
  runs with constraints ``constraints-price`` — the violation rate on the true plant against
  the RMSE it costs, per group (:mod:`ubfmpc.report.constraints`);
* ``report.md`` — what the archive is (plant, configs, axes, groups), the paper's Table I and
  claims (a)–(f) when it has runs at the paper's settings, the study table, the constraint
  tables, links to the figures, the runs used, the failed runs and the provenance
  (:mod:`ubfmpc.report.markdown`).

Table I, the claims and Figs. 2–4 use only the runs at the paper's settings: the paper's robot
with a resolved config equal to ``configs/exp1.yaml`` or ``configs/exp2.yaml`` apart from seed,
name, estimator and cost (:func:`~ubfmpc.report.groups.is_paper_setting`). A run's experiment
comes from its stored config: ``reference.stop_at`` null → Experiment I (the
whole path), set → Experiment II (stop and hold); see :mod:`ubfmpc.report.groups`.

It never simulates: every number comes from the stored ``metrics/`` of the runs and every curve
from their stored trajectories. Failed runs (and runs that cannot be read) are listed and
excluded.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..archive import Archive, StoredRun
from ..atomic import OutputDirError, make_output_dir, write_text
from ..config import flatten
from ..paper import PAPER_PLANT, is_paper_plant
from ..version import __version__
from .claims import check_claims, claim_unknown_bounds
from .constraints import PRICE_STEM, constraint_tables, price_figure
from .figures import _make_figures, _save_figure
from .groups import (
    ReportError,
    _combo,
    _exp,
    _sort_key,
    group_metrics,
    is_paper_run,
    is_paper_setting,
    misspecified_runs,
)
from .markdown import render_markdown
from .record import Report
from .study import Study, archive_rows, find_study, study_csv, study_markdown, study_rows
from .tables import (
    FORMATS,
    TABLE1_CAPTION,
    _table1_csv,
    _table1_markdown,
    _table1_tex,
    table1_rows,
)
from .trends import heatmap_figure, numeric_axes, trend_figure


def _load_all(archive: Archive) -> tuple[list[StoredRun], list[StoredRun]]:
    """The complete runs to report (every dataset of each read once, so that a damaged run —
    a missing dataset, a chunk whose checksum fails — is found before any figure needs it) and
    the runs excluded: failed, damaged (status ``"damaged"``), or stored without a config."""
    used, excluded = [], []
    for info in archive.list_runs(verify=True):
        if info.status != "complete":
            excluded.append(info)
        elif _exp(info) == "?":
            excluded.append(dataclasses.replace(info, error="no stored config: experiment unknown"))
        else:
            used.append(info)
    key = lambda e: (_exp(e), *_sort_key(_combo(e)), e.seed, e.run_id)  # noqa: E731
    return sorted(used, key=key), sorted(excluded, key=lambda e: e.run_id)


def _flatten(d: Mapping[str, Any]) -> dict[str, str]:
    return {k: json.dumps(v, sort_keys=True) for k, v in flatten(d).items()}


def _provenance(archive_path: Path, entries: Sequence[StoredRun]) -> dict[str, Any]:
    commits = sorted(
        {e.provenance.git_commit + ("+dirty" if e.provenance.git_dirty else "") for e in entries}
    )
    versions = sorted({e.ubfmpc_version for e in entries})
    return {
        "archive": str(archive_path),
        "report_ubfmpc_version": __version__,
        "runs_ubfmpc_versions": versions,
        "runs_git_commits": commits,
    }


def make_report(
    archive: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    formats: Sequence[str] = FORMATS,
    *,
    table_in_archive: bool = True,
    paper_configs: Sequence[Mapping[str, Any]] | None = None,
) -> Report:
    """Table I, Fig. 2–4, estimation bands and the claims (a)–(f) of an archive, into ``out_dir``.

    Parameters
    ----------
    archive : a ubfmpc HDF5 archive (one run or a sweep). Read only, except ``/tables/table1``,
        which is (re)written unless ``table_in_archive=False``.
    paper_configs : the resolved configs that define the paper's settings, whose runs alone
        make Table I, the claims and Figs. 2–4 (default: configs/exp1.yaml and exp2.yaml).
    out_dir : created if missing; receives ``report.md``, ``table1.<fmt>`` for each of
        ``formats`` (``md``, ``csv``, ``tex``) and the figures as PNG and PDF.

    Raises
    ------
    ArchiveError : the archive is missing, not a ubfmpc archive or damaged (from :mod:`archive`).
    ReportError : no complete run; ``out_dir`` or the archive not writable; unknown format;
        a paper config of another plant than the paper's robot; a sweep (or another report) is
        writing the archive. Raised before anything is written.

    The report takes the archive's lock (:func:`ubfmpc.sweep.archive_lock`, the sidecar file a
    sweep holds, which works where libhdf5's own file locking is off) while it writes the
    archive's tables, and refuses at once — never waits — an archive whose lock another process
    holds; with ``table_in_archive=False`` it only checks the lock.
    """
    archive_path, out = Path(archive), Path(out_dir)
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ReportError(f"formats: unknown {unknown}; expected some of {list(FORMATS)}")
    for cfg in paper_configs or ():
        plant = cfg.get("plant", {}).get("model", PAPER_PLANT)  # the schema's default
        if not is_paper_plant(plant):
            raise ReportError(
                f"paper config {cfg.get('name')!r} is of plant {plant!r}: the paper's settings "
                f"(Table I, its claims and Figs. 2–4) are of its robot, {PAPER_PLANT}; pass a "
                "config of the robot, or leave --paper-config out for the study alone"
            )
    with _archive_guard(archive_path, writes=table_in_archive):
        return _report(archive_path, out, formats, table_in_archive, paper_configs)


@contextlib.contextmanager
def _archive_guard(path: Path, *, writes: bool) -> Iterator[None]:
    """Hold the archive's lock while the report runs (``writes``), or check that nobody holds
    it; :class:`ReportError` naming the holder if another process does."""
    from ..sweep.driver import ArchiveLockedError, archive_lock, lock_holder
    from ..sweep.spec import SweepError

    with contextlib.ExitStack() as stack:
        try:
            if writes and path.is_file():
                way_out = "report without writing into it (`ubfmpc report --no-archive-tables`)"
                stack.enter_context(archive_lock(path, "report", way_out))
            elif (held := lock_holder(path)) is not None:
                raise held
        except ArchiveLockedError as exc:
            raise ReportError(
                f"{path} is being written by a {exc.holder} (pid {exc.pid}); wait for it to "
                "finish, then report it (a report neither reads nor writes an archive that "
                "another ubfmpc process is writing)"
            ) from None
        except SweepError as exc:  # the lock file cannot be created beside the archive
            raise ReportError(str(exc)) from None
        yield


def _report(
    archive_path: Path,
    out: Path,
    formats: Sequence[str],
    table_in_archive: bool,
    paper_configs: Sequence[Mapping[str, Any]] | None,
) -> Report:
    with Archive(archive_path, "r") as arc:
        entries, excluded = _load_all(arc)
        if not entries:
            what = f"{len(excluded)} run(s), none complete" if excluded else "no runs"
            raise ReportError(
                f"{archive_path}: nothing to report — the archive holds {what}; run "
                "`ubfmpc run` or `ubfmpc sweep` first"
            )
        if table_in_archive and not os.access(archive_path, os.W_OK):
            raise ReportError(
                f"{archive_path}: not writable, so its tables cannot be stored; make it "
                "writable, or report without them (`ubfmpc report --no-archive-tables`; "
                "table_in_archive=False from Python)"
            )
        try:
            make_output_dir(out)
        except OutputDirError as exc:
            raise ReportError(str(exc)) from None
        study = find_study(entries)
        paper_runs = [e for e in entries if is_paper_setting(e, paper_configs)]
        groups = group_metrics(paper_runs)
        rows = table1_rows(groups) if any(k.experiment == "I" for k in groups) else []
        claims = check_claims(groups) if paper_runs else []
        if paper_runs:
            by_bounds = misspecified_runs(entries, paper_configs)
            claims.append(claim_unknown_bounds(by_bounds, paper_runs[0].plant.measured.tolist()))
        figures, notes = _make_figures(arc, paper_runs, out) if paper_runs else ({}, [])
    if not paper_runs and any(is_paper_run(e) for e in entries):
        notes.append(
            "no run at the paper's settings (the paper's robot with "
            + ("the --paper-config files" if paper_configs else "configs/exp1.yaml or exp2.yaml")
            + " apart from seed, name, estimator and cost): Table I, the claims and Figs. 2–4 "
            "are left out; the study table has every group"
        )
    if paper_runs and not rows:
        notes.append("no Experiment I run at the paper's settings: Table I is left out")
    if paper_runs and len(paper_runs) < len(entries):
        notes.append(
            f"Table I, the claims and Figs. 2–4 use the {len(paper_runs)} run(s) at the paper's "
            f"settings only; the other {len(entries) - len(paper_runs)} are in the study table"
        )
    study_table = study_rows(study)
    notes += _non_finite_notes(entries)
    figures.update(_study_figures(study, out))
    files = [p for paths in figures.values() for p in paths]
    writers = {"md": _table1_markdown, "csv": _table1_csv, "tex": _table1_tex}
    for fmt in formats if rows else ():
        files.append(write_text(out / f"table1.{fmt}", writers[fmt](rows)))
    files.append(write_text(out / "study.csv", study_csv(study_table, list(study.axes))))
    files.append(write_text(out / "study.md", study_markdown(study_table, list(study.axes))))
    report = Report(
        archive=archive_path,
        out_dir=out,
        runs=entries,
        failed=excluded,
        table1_rows=rows,
        study=study,
        study_rows=study_table,
        claims=claims,
        figures=figures,
        notes=notes,
        files=files,
        provenance={**_provenance(archive_path, entries), "table_in_archive": table_in_archive},
    )
    files.append(write_text(out / "report.md", render_markdown(report)))
    if table_in_archive:
        with Archive(archive_path, "a") as arc:
            arc.write_table(
                "study",
                archive_rows(study_table, list(study.axes)),
                attrs={
                    "description": "Every figure of merit per group of the study's axes: mean, "
                    "sample std (ddof 1), ci95 (half-width, Student's t over seeds), n. SI units.",
                    "axes": json.dumps(list(study.axes)),
                    "report_ubfmpc_version": __version__,
                },
            )
        if rows:
            with Archive(archive_path, "a") as arc:
                arc.write_table(
                    "table1",
                    [{k: r[k] for k in TABLE1_FIELDS} for r in rows],
                    attrs={
                        "description": TABLE1_CAPTION.replace("× 10⁻³ ", "")
                        + " Values in SI units.",
                        "std_ddof": 1,
                        "report_ubfmpc_version": __version__,
                    },
                )
    return report


#: The fields of ``/tables/table1`` (docs/archive.md).
TABLE1_FIELDS = ("estimator", "cost", "output", "mean", "std", "n", "paper")


def _study_figures(study: Study, out_dir: Path) -> dict[str, list[Path]]:
    """``study-<key>`` for each numeric axis, a heatmap of the first two, and for runs with
    constraints the price of the guarantee (:func:`~ubfmpc.report.constraints.price_figure`)."""
    figures: dict[str, list[Path]] = {}
    tables = constraint_tables(study)
    if tables:
        figures[PRICE_STEM] = _save_figure(price_figure(study, tables), out_dir, PRICE_STEM)
    numeric = numeric_axes(study)
    for axis in numeric:
        stem = f"study-{axis}"
        figures[stem] = _save_figure(trend_figure(study, axis), out_dir, stem)
    if len(numeric) >= 2:
        stem = f"study-heatmap-{numeric[0]}-{numeric[1]}"
        figures[stem] = _save_figure(heatmap_figure(study, numeric[0], numeric[1]), out_dir, stem)
    return figures


def _non_finite_notes(runs: Sequence[StoredRun]) -> list[str]:
    """Say how many complete runs hold NaN or ±inf figures of merit (statistics leave those
    values out and count only the finite ones in n); hold statistics of Exp. I are NaN by
    definition and not counted."""
    counts: dict[str, int] = {}
    for r in runs:
        for name, value in r.metrics.items():
            if name.startswith("hold_") and r.config.get("reference", {}).get("stop_at") is None:
                continue
            arr = np.asarray(value, dtype=float) if np.asarray(value).dtype.kind in "fiub" else None
            if arr is not None and not np.all(np.isfinite(arr)):
                counts[name] = counts.get(name, 0) + 1
    return [
        f"{n} run(s) hold NaN or ±inf in {name}: the statistics leave those values out (n counts "
        "the finite ones)"
        for name, n in sorted(counts.items())
    ]
