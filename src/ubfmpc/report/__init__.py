"""The report of an archive (``ubfmpc report``): the paper's Table I, Figs. 2–4 and claims for
runs of the paper's robot, and the figures of merit per group for any plant.

Modules, one concept each: ``groups`` (which runs belong together), ``stats`` (statistics and
comparisons), ``claims`` (the paper's claims and their decision rules), ``tables`` (Table I in
md/csv/tex), ``figures`` (Figs. 2–4 and the estimation bands), ``study`` (the study's axes,
groups and tidy table), ``summary`` (the study table of report.md: main figures of merit per
group), ``constraints`` (the constraints on the true plant per group and the price figure),
``trends`` (the study against its numeric axes), ``markdown`` (``report.md``) and ``build``
(:func:`make_report`: read, decide, write).
"""

from .build import make_report
from .claims import (
    CLAIMS,
    Claim,
    check_claims,
    claim_better_stabilisation,
    claim_comparable_rmse,
    claim_incf_larger_rmse,
    claim_incf_no_influence,
    claim_smoother_control,
    claim_unknown_bounds,
)
from .figures import fig3_window
from .groups import (
    GroupKey,
    ReportError,
    classify,
    group_key,
    group_metrics,
    is_paper_setting,
    run_label,
)
from .record import Report
from .stats import TOLERANCE, Comparison, Stat, compare
from .study import Study, ci95, find_study, study_rows
from .tables import FORMATS, table1_grid, table1_rows

__all__ = [
    "CLAIMS",
    "FORMATS",
    "TOLERANCE",
    "Claim",
    "Comparison",
    "GroupKey",
    "Report",
    "ReportError",
    "Stat",
    "Study",
    "check_claims",
    "ci95",
    "claim_better_stabilisation",
    "claim_comparable_rmse",
    "claim_incf_larger_rmse",
    "claim_incf_no_influence",
    "claim_smoother_control",
    "claim_unknown_bounds",
    "classify",
    "compare",
    "fig3_window",
    "find_study",
    "group_key",
    "group_metrics",
    "is_paper_setting",
    "make_report",
    "run_label",
    "study_rows",
    "table1_grid",
    "table1_rows",
]
