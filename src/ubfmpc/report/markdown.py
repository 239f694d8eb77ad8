"""``report.md``: what the report found, in Markdown."""

from __future__ import annotations

from .figures import FIGURE_CAPTIONS
from .groups import _exp, run_label
from .record import Report
from .stats import TOLERANCE, Comparison, Stat
from .study import axis_text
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
    """``report.md``: provenance, Table I, the claims, the figures, the runs."""
    p = report.provenance
    lines = [
        f"# ubfmpc report: {report.archive.name}",
        "",
        f"Archive `{p['archive']}`; report by ubfmpc {p['report_ubfmpc_version']}; runs written by "
        f"ubfmpc {', '.join(p['runs_ubfmpc_versions'])} at git commit(s) "
        f"{', '.join(f'`{c}`' for c in p['runs_git_commits'])}. {len(report.runs)} complete "
        f"run(s) used, {len(report.failed)} excluded. Reproduces Kuklišová Pavelková & Belda, "
        "CoDIT 2020; every number below comes from the runs' stored metrics (nothing was "
        "re-simulated). The paper publishes neither the robot's dimensions nor Ts, the turning "
        "points or the timing: ours were chosen so that the RMSE lands in Table I's range, so "
        "numbers agree with the paper in magnitude, not digit by digit. WIN's window (M = 20), "
        "its LP and its point estimate are ours too, and the earlier scheme's online tuning of "
        "the MPC weights from WIN's bounds (the paper's ref. [7]) is not implemented "
        "(docs/reproduction.md).",
        "",
        *_swept(report),
        "## Table I",
        "",
        TABLE1_CAPTION,
        "",
        _table1_markdown(report.table1_rows)
        if report.table1_rows
        else "No run at the paper's settings (see *What was swept*): no Table I.",
        _table1_links(report) if report.table1_rows else "",
        "",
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
            "| comparison (A vs B) | figure of merit | A | B | mean A / mean B | per-seed A/B "
            "| seeds agreeing | holds |",
            "|---|---|---:|---:|---:|---:|---:|---|",
        ]
        lines += [_comparison_row(x) for x in c.comparisons]
        rels = sorted({_relation_text(x) for x in c.comparisons})
        lines += ["", f"Relation tested: {'; '.join(rels)}."]
        lines += [f"- {n}" for n in c.notes]
        lines.append("")
    lines += _study_section(report)
    lines += ["## Figures", ""]
    for stem, caption in FIGURE_CAPTIONS.items():
        if stem in report.figures:
            png, pdf = report.figures[stem]
            lines += [f"**{caption}** ([PDF]({pdf.name}))", "", f"![{caption}]({png.name})", ""]
        else:
            lines += [f"**{caption}**: skipped (see notes).", ""]
    if report.notes:
        lines += ["## Notes", ""] + [f"- {n}" for n in report.notes] + [""]
    lines += [
        "## Runs used",
        "",
        "| run_id | config | experiment | combination | seed | steps | git commit |",
        "|---|---|---|---|---:|---:|---|",
    ]
    lines += [
        f"| `{e.run_id}` | {e.name} | {_exp(e)} | {run_label(e)} | {e.seed} | {e.steps} | "
        f"`{e.provenance.git_commit[:12]}`{'+dirty' if e.provenance.git_dirty else ''} |"
        for e in report.runs
    ]
    lines += ["", "## Failed runs (excluded from the statistics)", ""]
    if report.failed:
        lines += [
            "| run_id | config | experiment | combination | seed | status | error |",
            "|---|---|---|---|---:|---|---|",
        ]
        lines += [
            f"| `{e.run_id}` | {e.name} | {_exp(e)} | {run_label(e)} | {e.seed} | {e.status} | "
            f"{e.error.replace('|', '/').splitlines()[0] if e.error else ''} |"
            for e in report.failed
        ]
    else:
        lines.append("None.")
    return "\n".join(lines) + "\n"


def _swept(report: Report) -> list[str]:
    """The opening section: the study's axes and values, seeds, run counts and failures."""
    study = report.study
    seeds = sorted({r.seed for r in report.runs})
    lines = ["## What was swept", ""]
    if study is not None and study.axes:
        lines += ["| axis (config key) | values |", "|---|---|"]
        lines += [f"| `{a}` | {', '.join(axis_text(v) for v in vals)} |"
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
    """The study's figures against its numeric axes, and the runs with warnings."""
    lines = []
    trends = [stem for stem in report.figures if stem.startswith("study-")]
    if trends:
        lines += ["## The study against its numeric axes", ""]
        for stem in trends:
            png, pdf = report.figures[stem]
            lines += [f"**{stem}** ([PDF]({pdf.name}))", "", f"![{stem}]({png.name})", ""]
    warned = [r for r in report.runs if r.warnings]
    if warned:
        lines += [
            "## Warnings",
            "",
            "| run_id | combination | seed | warning |",
            "|---|---|---:|---|",
        ]
        lines += [f"| `{r.run_id}` | {run_label(r)} | {r.seed} | {w} |" for r in warned
                  for w in r.warnings]  # fmt: skip
        lines.append("")
    return lines
