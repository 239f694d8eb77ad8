"""``report.md``: what the report found, in Markdown."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from ..archive import StoredRun
from .constraints import PRICE_CAPTION, PRICE_STEM, constraint_tables
from .figures import FIGURE_CAPTIONS
from .groups import _exp, run_label
from .record import Report
from .stats import TOLERANCE, Comparison, Stat
from .study import Study, run_point, value_label
from .summary import main_columns, summary_markdown
from .tables import TABLE1_CAPTION, _table1_markdown


# --------------------------------------------------------------------------- report.md
def _num(st: Stat, scale: float) -> str:
    if st.n == 0:
        return "—"
    if st.n == 1:
        return f"{scale * st.mean:.4g}"
    return f"{scale * st.mean:.4g} ± {scale * st.std:.2g}"


def _comparison_row(c: Comparison) -> str:
    if c.holds is None:
        return f"| {c.what} | {c.metric} | — | — | — | — | — | not checked ({c.missing} missing) |"
    ratio = f"{c.pair_ratio.mean:.3g}" + (
        f" ± {c.pair_ratio.std:.2g}" if c.pair_ratio.n > 1 else ""
    )
    agree = f"{round(c.agree * c.n_pairs)}/{c.n_pairs}" + ("" if c.paired else " (unpaired)")
    mark = "yes" if c.holds else "**no**"
    if not c.decides:
        mark += " (supporting)"
    unit = f" [{c.unit}]" if c.unit else ""
    return (
        f"| {c.what} | {c.metric}{unit} | {_num(c.a, c.scale)} | {_num(c.b, c.scale)} | "
        f"{c.ratio_of_means:.3g} | {ratio} | {agree} | {mark} |"
    )


def _relation_text(c: Comparison) -> str:
    if c.relation == "≈":
        return f"A/B within [{TOLERANCE[0]:g}, {TOLERANCE[1]:g}]"
    return f"A {c.relation} B"


def _table1_links(report: Report) -> str:
    files = [f"[{f.name}]({f.name})" for f in report.files if f.stem == "table1"]
    where = "Also as " + ", ".join(files) + "; " if files else ""
    stored = report.provenance.get("table_in_archive", True)
    return where + ("stored in the archive as `/tables/table1` (SI units)." if stored else "")


def render_markdown(report: Report) -> str:
    """``report.md``: what the archive is (plant, configs, axes, groups) and its provenance;
    the paper's Table I and claims when the archive has runs for them; the study table, the
    constraints on the true plant and the study's figures; the paper's figures, the notes,
    the runs."""
    p = report.provenance
    paper = bool(report.claims)  # some run at the paper's settings
    lines = [
        f"# ubfmpc report: {report.archive.name}",
        "",
        *_archive_is(report),
        f"Archive `{p['archive']}`; report by ubfmpc {p['report_ubfmpc_version']}; runs written by "
        f"ubfmpc {', '.join(p['runs_ubfmpc_versions'])} at git commit(s) "
        f"{', '.join(f'`{c}`' for c in p['runs_git_commits'])}. {len(report.runs)} complete "
        f"run(s) used, {len(report.failed)} excluded. Every number below comes from the runs' "
        "stored metrics (nothing was re-simulated).",
        "",
    ]
    if paper:
        lines += [
            "Reproduces Kuklišová Pavelková & Belda, CoDIT 2020. The paper publishes neither the "
            "robot's dimensions nor Ts, the turning points or the timing: ours were chosen so "
            "that the RMSE lands in Table I's range, so numbers agree with the paper in "
            "magnitude, not digit by digit. WIN's window (M = 20), its LP and its point estimate "
            "are ours too, and the earlier scheme's online tuning of the MPC weights from WIN's "
            "bounds (the paper's ref. [7]) is not implemented (docs/reproduction.md).",
            "",
        ]
    lines += _swept(report)
    papers = []
    if report.table1_rows:
        papers += ["## Table I", "", TABLE1_CAPTION, "", _table1_markdown(report.table1_rows),
                   _table1_links(report), ""]  # fmt: skip
    if any(c.verdict != "cannot be checked" for c in report.claims):
        papers += _claims(report)
    study = _study_section(report)
    # the paper's report opens with its Table I; any other archive with its study
    lines += papers + study if report.table1_rows else study + papers
    lines += _warnings(report)
    lines += ["## Figures", ""] if paper else []
    for stem, caption in FIGURE_CAPTIONS.items() if paper else ():
        if stem in report.figures:
            png, pdf = report.figures[stem]
            lines += [f"**{caption}** ([PDF]({pdf.name}))", "", f"![{caption}]({png.name})", ""]
        else:
            lines += [f"**{caption}**: skipped (see notes).", ""]
    if report.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in report.notes] + [""]
    heads, cells = _run_columns(report)
    lines += [
        "## Runs used",
        "",
        f"| run_id | config | {heads}seed | steps | git commit |",
        "|---|---|" + "---|" * heads.count("|") + "---:|---:|---|",
    ]
    lines += [
        f"| `{e.run_id}` | {e.name} | {cells(e)}{e.seed} | {e.steps} | "
        f"`{e.provenance.git_commit[:12]}`{'+dirty' if e.provenance.git_dirty else ''} |"
        for e in _in_order(report)
    ]
    lines += ["", "## Failed runs (excluded from the statistics)", ""]
    if report.failed:
        lines += [
            f"| run_id | config | {heads}seed | status | error |",
            "|---|---|" + "---|" * heads.count("|") + "---:|---|---|",
        ]
        lines += [
            f"| `{e.run_id}` | {e.name} | {cells(e)}{e.seed} | {e.status} | "
            f"{e.error.replace('|', '/').splitlines()[0] if e.error else ''} |"
            for e in report.failed
        ]
    else:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def _claims(report: Report) -> list[str]:
    """The claims (a)–(f): the verdicts, then each claim's rule and comparisons (a claim that
    cannot be checked: its rule and what is missing, without an empty table)."""
    lines = [
        "## Claims (docs/model.md)",
        "",
        "Each comparison sets side A (the claim's subject, first named) against side B. A rule "
        "`A < B` holds iff the mean over seeds of A is below that of B; `A/B within [lo, hi]` "
        "iff the ratio of the means lies in it. *seeds agreeing*: pairs of runs with the same "
        "seed for which the per-seed comparison goes the same way (every A×B pair if no seed "
        "is shared); *per-seed A/B*: mean ± std of the per-pair ratios. Statistics: mean ± "
        "sample std over runs. A claim holds iff every deciding comparison holds; it cannot be "
        "checked if none can be made.",
        "",
        "| claim | verdict |",
        "|---|---|",
    ]
    lines += [f"| ({c.key}) {c.statement} | **{c.verdict}** |" for c in report.claims]
    lines.append("")
    for c in report.claims:
        lines += [
            f"### ({c.key}) {c.statement}: **{c.verdict}**",
            "",
            f"Rule: {c.rule}.",
            "",
        ]
        if c.verdict == "cannot be checked":
            missing = dict.fromkeys(x.missing for x in c.comparisons if x.decides and x.missing)
            if missing:
                lines += [f"Cannot be checked: no complete run of {'; '.join(missing)}.", ""]
            lines += [f"- {n}" for n in c.notes if not n.startswith("not checked:")] + [""]
            continue
        lines += [
            "| comparison (A vs B) | figure of merit | A | B | mean A / mean B | per-seed A/B "
            "| seeds agreeing | holds |",
            "|---|---|---:|---:|---:|---:|---:|---|",
        ]
        lines += [_comparison_row(x) for x in c.comparisons]
        rels = sorted({_relation_text(x) for x in c.comparisons})
        lines += ["", f"Relation tested: {'; '.join(rels)}."]
        lines += [f"- {n}" for n in c.notes]
        lines.append("")
    return lines


def _swept(report: Report) -> list[str]:
    """The opening section: the study's axes and values, seeds, run counts and failures."""
    study = report.study
    seeds = sorted({r.seed for r in report.runs})
    lines = ["## What was swept", ""]
    if study is not None and study.axes:
        lines += ["| axis (config key) | values |", "|---|---|"]
        lines += [f"| `{a}` | {', '.join(value_label(v) for v in vals)} |"
                  for a, vals in study.axes.items()]  # fmt: skip
        lines.append("")
    else:
        lines += ["One configuration (no config key differs between the runs).", ""]
    groups = len(study.groups) if study is not None else 0
    lines += [
        f"{len(report.runs)} complete run(s) in {groups} group(s), seeds "
        f"{', '.join(map(str, seeds))}; {len(report.failed)} failed or unreadable (listed at the "
        "end). Every figure of merit per group: [study.csv](study.csv), [study.md](study.md).",
        "",
    ]
    warned = [r for r in report.runs if r.warnings]
    if warned:
        lines += [f"**{len(warned)} run(s) with warnings** (the data contradict the run's "
                  "assumptions — the estimator's bounds, or hard constraints that could not be "
                  "met; listed under *Warnings*).", ""]  # fmt: skip
    return lines


def _study_section(report: Report) -> list[str]:
    """The study table, the constraints on the true plant, and the study's figures against its
    numeric axes."""
    lines = []
    if report.study is not None:
        lines += _study_table(report.study)
        lines += _constraints_section(report.study, report.figures)
    trends = [stem for stem in report.figures if stem.startswith("study-")]
    if trends:
        lines += ["## The study against its numeric axes", ""]
        for stem in trends:
            png, pdf = report.figures[stem]
            lines += [f"**{stem}** ([PDF]({pdf.name}))", "", f"![{stem}]({png.name})", ""]
    return lines


def _warnings(report: Report) -> list[str]:
    """The runs with warnings, one row per warning."""
    heads, cells = _run_columns(report)
    lines = []
    warned = [r for r in _in_order(report) if r.warnings]
    if warned:
        lines += [
            "## Warnings",
            "",
            f"| run_id | {heads}seed | warning |",
            "|---|" + "---|" * heads.count("|") + "---:|---|",
        ]
        lines += [f"| `{r.run_id}` | {cells(r)}{r.seed} | {w} |" for r in warned
                  for w in r.warnings]  # fmt: skip
        lines.append("")
    return lines


def _run_columns(report: Report) -> tuple[str, Callable[[StoredRun], str]]:
    """The columns that tell a run's group in the run tables, as a header fragment
    (``"experiment | combination | "``) and a run's cells: the paper's experiment and
    combination in the paper's report, else the study's axes."""
    if report.claims:
        return "experiment | combination | ", lambda e: f"{_exp(e)} | {run_label(e)} | "
    axes = list(report.study.axes) if report.study is not None else []
    heads = "".join(f"`{a}` | " for a in axes)
    return heads, lambda e: "".join(f"{value_label(v)} | " for v in run_point(e, axes).values())


def _in_order(report: Report) -> list[StoredRun]:
    """The runs in the paper's order (experiment, estimator, cost, seed) in the paper's report,
    else in the order of the study's groups, then by seed."""
    if report.claims or report.study is None:
        return report.runs
    return [r for group in report.study.groups.values() for r in group]


def _archive_is(report: Report) -> list[str]:
    """The opening: the plant(s), the config(s), the axes and the groups."""
    plants = {r.plant.name: r.plant for r in report.runs}
    described = " and ".join(
        f"`{name}` ({_signals(p.n, 'state', p.state_names)}; "
        f"{_signals(p.nu, 'input', p.input_names)}; {_signals(p.ny, 'output', p.output_names)})"
        for name, p in plants.items()
    )
    configs = ", ".join(f"`{c}`" for c in dict.fromkeys(sorted(r.name for r in report.runs)))
    study = report.study
    axes = ", ".join(f"`{a}`" for a in study.axes) if study is not None else ""
    groups = len(study.groups) if study is not None else 1
    seeds = len({r.seed for r in report.runs})
    over = f"over the axes {axes}" if axes else "(one configuration)"
    return [
        f"**What this archive is:** {len(report.runs)} complete run(s) of the plant "
        f"{described}, from the config(s) {configs}: {groups} group(s) {over}, {seeds} "
        "seed(s).",
        "",
    ]


def _signals(count: int, kind: str, names: Sequence[str]) -> str:
    return f"{count} {kind}{'s' if count != 1 else ''} {', '.join(names)}"


def _study_table(study: Study) -> list[str]:
    """The main figures of merit per group (:mod:`~ubfmpc.report.summary`)."""
    runs = [r for group in study.groups.values() for r in group]
    return [
        "## The study: figures of merit per group",
        "",
        "Mean ± ci95 (Student's t) over the n seeds of each group; — where a figure does not "
        "apply to a group's runs. Every figure of merit, per component and with its sample "
        "std: [study.csv](study.csv), [study.md](study.md).",
        "",
        summary_markdown(study, main_columns(runs)),
    ]


def _constraints_section(study: Study, figures: Mapping[str, Sequence[Path]]) -> list[str]:
    """The constraints on the true plant per group, and the price figure
    (:mod:`~ubfmpc.report.constraints`)."""
    tables = constraint_tables(study)
    if not tables:
        return []
    lines = [
        "## Constraints on the true plant",
        "",
        "Per group, mean ± ci95 over its seeds: the share of the applied moves after which the "
        "true plant was outside the constraint (*violated steps*), the largest violation, the "
        "RMSE of the noise-free output it bounds and the mean over the outputs (the price), "
        "and the steps whose hard problem was infeasible and fell back to the soft one "
        "(docs/constraints.md).",
        "",
    ]
    for table in tables:
        lines += [f"### Constraint {table.title}", "",
                  summary_markdown(study, table.columns, table.keys)]  # fmt: skip
    if PRICE_STEM in figures:
        png, pdf = figures[PRICE_STEM]
        lines += [f"**{PRICE_CAPTION}** ([PDF]({pdf.name}))", "",
                  f"![{PRICE_CAPTION}]({png.name})", ""]  # fmt: skip
    return lines
