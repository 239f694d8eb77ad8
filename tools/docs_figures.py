"""``make docs-figures``: every figure under docs/img/, made again from the current code.

Each figure is a study figure of one sweep file of configs/studies/ (docs/studies.md): the
study is swept afresh into ``results/docs-figures/<study>.h5`` — an archive an earlier call left
there is removed first, so that no run of older code is reused (``--resume`` keeps it, for a
call that was interrupted) — reported into ``results/docs-figures/<study>/``, and its figure
against the study's axis copied to ``docs/img/``. The archives and reports stay, for reading
the numbers docs/studies.md quotes. The figure is the report's figure against the study's
axis, or for the corridor study its violation rate against RMSE (``constraints-price``).

Run: ``.venv/bin/python tools/docs_figures.py [--jobs N] [--resume] [study …]`` (all five
studies take about half an hour on 2 cores). It drives the Python API, ``ubfmpc.sweep`` and
``ubfmpc.report``, the library of ``ubfmpc sweep`` and ``ubfmpc report``.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import ubfmpc

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "results" / "docs-figures"

#: configs/studies/<study>.yaml → (docs/img/<figure>, the report's figure) of each figure it makes.
FIGURES = {
    "horizon": [("study-horizon.png", "study-controller.horizon.png")],
    "noise": [("study-noise.png", "study-sensor.noise_bound.png")],
    "window": [("study-window.png", "study-estimator.win.window.png")],
    "misspecified": [
        ("study-misspecified.png", "study-estimator.r.png"),
        ("study-misspecified-rho.png", "study-estimator.rho.png"),
    ],
    "corridor": [("study-corridor.png", "constraints-price.png")],
}


def make_figures(study: str, *, jobs: int, resume: bool) -> list[Path]:
    """Sweep and report one study of :data:`FIGURES`, copy its figures; their paths in
    docs/img/."""
    archive = WORK / f"{study}.h5"
    if not resume:
        archive.unlink(missing_ok=True)
    done = ubfmpc.sweep(ROOT / "configs" / "studies" / f"{study}.yaml", out=archive, jobs=jobs)
    if done.summary.failed:
        print(f"{study}: {len(done.summary.failed)} run(s) failed (the report lists them)")
    report = ubfmpc.report(archive, WORK / study, formats="md,csv")
    targets = []
    for figure, made in FIGURES[study]:
        targets.append(ROOT / "docs" / "img" / figure)
        shutil.copyfile(report.out_dir / made, targets[-1])
    return targets


def main(argv: list[str] | None = None) -> int:
    from ubfmpc.archive import ArchiveError
    from ubfmpc.config import ConfigError
    from ubfmpc.report import ReportError
    from ubfmpc.sweep import SweepError

    studies = list(FIGURES)
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("studies", nargs="*", metavar="study",
                        help=f"some of {', '.join(studies)} (default: all)")  # fmt: skip
    parser.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--resume", action="store_true", help="keep the archives already there")
    args = parser.parse_args(argv)
    unknown = [s for s in args.studies if s not in studies]
    if unknown:
        parser.error(f"unknown study {unknown[0]!r}; expected some of {', '.join(studies)}")
    for study in args.studies or studies:
        try:
            paths = make_figures(study, jobs=args.jobs, resume=args.resume)
        except ConfigError as exc:
            print("\n".join(f"error: {p}" for p in exc.problems), file=sys.stderr)
            return 2
        except (SweepError, ArchiveError, ReportError) as exc:
            print(f"error: {study}: {exc}", file=sys.stderr)
            return 2
        for path in paths:
            print(f"{path.relative_to(ROOT)}: from configs/studies/{study}.yaml")
    return 0


if __name__ == "__main__":
    sys.exit(main())
