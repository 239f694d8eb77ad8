"""``make bench``: speed and memory of ubfmpc against its targets, in one run.

Run: ``.venv/bin/python benchmarks/bench.py [--quick] [--skip-paper]``. Writes
``results/bench.json`` (every figure, the machine, the load) and ``docs/benchmarks.md`` (the
table), and prints the table with rich. Every time is a median of ``time.perf_counter_ns``
samples after a warm-up (``bench_harness.median_time``); the baselines (OSQP, lstsq) are measured
in the same run on the same stacked problems. What each figure covers is in the docstrings of
``bench_model``, ``bench_mpc``, ``bench_constrained``, ``bench_estimators``,
``bench_closed_loop`` and ``bench_cli``.

Not a test: targets are printed PASS/MISS, never asserted; the exit status is 0 either way.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import bench_cli
import bench_closed_loop
import bench_constrained
import bench_estimators
import bench_model
import bench_mpc
from bench_estimators import WIN_SOLVERS
from bench_harness import ROOT, load_average, machine_info, record_closed_loop


@dataclass(frozen=True)
class Reps:
    """Repetition counts of each part (``full`` for ``make bench``, ``quick`` for ``--quick``)."""

    kernel: int  # model update, RK4, MPC, lstsq
    osqp: int
    estimator: int  # UBF paper/joint, KF
    win: int
    warmup: int
    help: int
    run: int
    run_warmup: int


FULL = Reps(kernel=5000, osqp=1000, estimator=2000, win=500, warmup=200, help=10, run=3,
            run_warmup=1)  # fmt: skip
QUICK = Reps(kernel=500, osqp=200, estimator=300, win=100, warmup=50, help=3, run=1,
             run_warmup=0)  # fmt: skip


@dataclass(frozen=True)
class Row:
    """One line of the table: a figure, its target and the verdict."""

    section: str
    label: str
    key: str  # key into the figures dict
    unit: str  # "µs", "ms", "s", "MB", "x" (a ratio), "" (a plain number)
    op: str | None = None  # "<=" or ">=" (None: no target, information only)
    target: float | None = None  # in the figure's SI unit (s, bytes, ratio)
    note: str = ""


# the figure keys hold SI units: seconds, bytes, or dimensionless ratios
ROWS: tuple[Row, ...] = (
    Row("model", "model update: A_c, B_c + ZOH (eq. 30)", "model_update_s", "µs"),
    Row("model", "  A_c, B_c (linear_like)", "linear_like_s", "µs"),
    Row("model", "  ZOH (Padé expm of 10×10)", "zoh_s", "µs"),
    Row("model", "RK4 plant step (10 sub-steps)", "rk4_plant_step_s", "µs"),
    Row("mpc", "MPC step (prediction + QR solve)", "mpc_step_s", "µs", "<=", 60e-6),
    Row("mpc", "  prediction matrices F, G, F_Δ, G_Δ", "prediction_matrices_s", "µs"),
    Row(
        "mpc",
        "OSQP warm, new P each step (as in the loop)",
        "osqp_loop_s",
        "µs",
        note="baseline of the target",
    ),
    Row("mpc", "  of which OSQP update(Px, q) + solve", "osqp_loop_solver_only_s", "µs"),
    Row(
        "mpc",
        "OSQP warm, only q changes (P fixed)",
        "osqp_q_only_s",
        "µs",
        note="never refactorises: not the loop",
    ),
    Row("mpc", "numpy.linalg.lstsq on stacked (𝒜, b)", "lstsq_s", "µs"),
    Row(
        "mpc",
        "MPC / OSQP warm, new P each step",
        "ratio_mpc_osqp_loop",
        "x",
        "<=",
        1 / 3,
        note="the target's comparison",
    ),
    Row("mpc", "MPC / OSQP update + solve only", "ratio_mpc_osqp_loop_solver_only", "x"),
    Row(
        "mpc",
        "MPC (A, B fixed) / OSQP warm, only q",
        "ratio_mpc_osqp_q_only",
        "x",
        note="shown for honesty",
    ),
    Row("mpc", "MPC / lstsq", "ratio_mpc_lstsq", "x"),
    *(Row(**row) for row in bench_mpc.HORIZON_ROWS),
    *(Row(**row) for row in bench_constrained.ROWS),
    Row("estimator", "UBF paper step", "est_ubf_paper_s", "µs", "<=", 20e-6),
    Row("estimator", "UBF joint step", "est_ubf_joint_s", "µs", "<=", 1e-3),
    Row("estimator", "WIN step (M = 20, default solver)", "est_win_m20_s", "µs", "<=", 1e-3),
    *(
        Row(
            "estimator",
            f"  WIN {sv} step, M = {M}",
            f"est_win_{sv}_m{M}_s",
            "µs",
            *(("<=", bench_estimators.WIN_TARGET_S) if (sv, M) == ("dual", 20) else (None, None)),
        )
        for sv in WIN_SOLVERS
        for M in bench_estimators.WIN_WINDOWS
    ),
    *(
        Row(
            "estimator",
            f"  WIN {sv} growth M = 5 → 80",
            f"est_win_{sv}_growth",
            "x",
            "<=",
            bench_estimators.WIN_GROWTH_TARGET,
            note="≤ 16: no worse than linear",
        )
        for sv in WIN_SOLVERS
    ),
    Row("estimator", "  WIN dual / highs, M = 20", "ratio_win_dual_highs_m20", "x"),
    Row("estimator", "KF step", "est_kf_s", "µs"),
    Row(
        "loop", "closed-loop step UBF & InCF (Σ parts)", "loop_ubf_incf_step_s", "ms", "<=", 0.5e-3
    ),
    Row(
        "loop",
        "  mean of Σ parts",
        "loop_ubf_incf_step_mean_s",
        "ms",
        note="mean > median: preemption on a loaded machine",
    ),
    Row("loop", "  wall time / steps", "loop_ubf_incf_wall_per_step_s", "ms"),
    Row("loop", "  real-time factor at Ts = 10 ms", "loop_ubf_incf_rtf", "", ">=", 20.0),
    Row(
        "loop", "closed-loop step WIN & InCF (Σ parts)", "loop_win_incf_step_s", "ms", "<=", 3.5e-3
    ),
    Row("loop", "  mean of Σ parts", "loop_win_incf_step_mean_s", "ms"),
    Row("loop", "  wall time / steps", "loop_win_incf_wall_per_step_s", "ms"),
    Row("loop", "  real-time factor at Ts = 10 ms", "loop_win_incf_rtf", ""),
    Row("loop", "controller N = 40 (QR), 1 BLAS thread, 2-job load", "threads_one_s", "µs"),
    Row("loop", "controller N = 40 (QR), 2 BLAS threads, 2-job load", "threads_two_s", "µs"),
    Row(
        "loop",
        "  1 thread / 2 threads",
        "threads_ratio",
        "x",
        "<=",
        1.0,
        note="a run's default: single-threaded BLAS",
    ),
    Row("cli", "ubfmpc --help start-up", "help_s", "s", "<=", 0.5),
    Row("cli", "ubfmpc run configs/exp1.yaml, end to end", "run_exp1_s", "s", "<=", 3.0),
    Row(
        "cli", "ubfmpc run configs/exp1.yaml, peak RSS", "run_exp1_maxrss_bytes", "MB", "<=", 250e6
    ),
    Row("cli", "make paper: sweep (80 runs, --jobs 2) + report", "sweep_paper_s", "s", "<=", 60.0),
    Row("cli", "  of which the report", "sweep_paper_report_s", "s"),
    Row(
        "cli",
        "  Σ of the 80 runs' own wall times",
        "sweep_paper_run_wall_sum_s",
        "s",
        note="the sweep's CPU work; details in bench.json",
    ),
    Row("cli", "  peak RSS (largest process)", "sweep_paper_maxrss_bytes", "MB"),
    Row("cli", "ubfmpc report of a 1000-run archive", "report_1000_s", "s", "<=", 30.0),
    Row("cli", "  peak RSS", "report_1000_maxrss_bytes", "MB"),
    Row("cli", "  bytes per run in the archive", "report_1000_bytes_per_run", "MB"),
)

SCALE = {"µs": 1e6, "ms": 1e3, "s": 1.0, "MB": 1e-6, "x": 1.0, "": 1.0, "%": 100.0, "rel": 1.0}


def fmt(value: float | None, unit: str) -> str:
    """``value`` (SI) in ``unit``, e.g. ``41.8 µs``, ``0.249×``, ``279 MB``."""
    if value is None:
        return "—"
    v = value * SCALE[unit]
    if unit == "x":
        return f"{v:.3f}×"
    if unit == "%":
        return f"{v:.0f} %"
    if unit == "rel":  # a relative difference
        return f"{v:.1e}"
    digits = 0 if abs(v) >= 1000 else (1 if abs(v) >= 100 else 2)
    return f"{v:.{digits}f} {unit}".rstrip()


def verdict(row: Row, figures: dict[str, float]) -> str:
    """``PASS``, ``MISS``, ``—`` (no target) or ``not run`` (figure missing)."""
    value = figures.get(row.key)
    if value is None:
        return "not run"
    if row.op is None or row.target is None:
        return "—"
    ok = value <= row.target if row.op == "<=" else value >= row.target
    return "PASS" if ok else "MISS"


def target_text(row: Row) -> str:
    """``≤ 60 µs``, ``≥ 20``, ``≤ 0.333×``, or an empty string."""
    if row.op is None or row.target is None:
        return ""
    return f"{'≤' if row.op == '<=' else '≥'} {fmt(row.target, row.unit)}"


def table_rows(figures: dict[str, float]) -> list[dict[str, str]]:
    """The table as strings: figure, value, target, verdict, note."""
    return [
        {
            "figure": r.label,
            "value": fmt(figures.get(r.key), r.unit),
            "target": target_text(r),
            "verdict": verdict(r, figures),
            "note": r.note,
            "key": r.key,
        }
        for r in ROWS
    ]


# --------------------------------------------------------------------------------------------
# measuring


def _timed_section(name: str, log: Callable[[str], None], sections: dict, fn: Callable[[], None]):
    load0 = load_average()
    t0 = time.perf_counter()
    log(f"[bold]{name}[/] (load {load0[0]:.2f}) …")
    fn()
    sections[name] = {
        "load_before": load0,
        "load_after": load_average(),
        "seconds": time.perf_counter() - t0,
    }


def collect(
    reps: Reps,
    *,
    skip_paper: bool = False,
    skip_cli: bool = False,
    skip_closed_loop: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, object]:
    """Measure everything; returns ``{"figures": {key: SI value}, "details": {...}, ...}``."""
    figures: dict[str, float] = {}
    details: dict[str, object] = {}
    sections: dict[str, object] = {}
    rec_box: list = []

    def record() -> None:
        rec_box.append(record_closed_loop())

    def model() -> None:
        t = bench_model.run(rec_box[0], reps.kernel, reps.warmup)
        details["model"] = {k: v.as_dict() for k, v in t.items()}
        for k, v in t.items():
            figures[f"{k}_s"] = v.median_s

    def mpc() -> None:
        r = bench_mpc.run(rec_box[0], reps.kernel, reps.osqp, reps.warmup)
        details["mpc"] = {
            "timings": {k: v.as_dict() for k, v in r.timings.items()},
            "ratios": r.ratios,
            "checks": r.checks,
            "horizons": r.horizons,
        }
        figures.update(r.horizons)
        for k, v in r.timings.items():
            figures[f"{k}_s"] = v.median_s
        figures["ratio_mpc_osqp_loop"] = r.ratios["mpc_over_osqp_loop"]
        figures["ratio_mpc_osqp_loop_solver_only"] = r.ratios["mpc_over_osqp_loop_solver_only"]
        figures["ratio_mpc_osqp_q_only"] = r.ratios["mpc_fixed_over_osqp_q_only"]
        figures["ratio_mpc_lstsq"] = r.ratios["mpc_over_lstsq"]

    def constrained() -> None:
        r = bench_constrained.run(rec_box[0])
        figures.update(r.figures)
        details["constrained"] = r.details

    def estimators() -> None:
        r = bench_estimators.run(rec_box[0], reps.estimator, reps.warmup, reps_win=reps.win)
        details["estimators"] = {
            k: {"timing": v.timing.as_dict(), "events": v.events} for k, v in r.items()
        }
        for k, v in r.items():
            figures[f"est_{k}_s"] = v.timing.median_s
        fill = max(bench_estimators.WIN_WINDOWS) + 20  # time full windows only
        sc = bench_estimators.run_win_scaling(rec_box[0], reps.win, max(reps.warmup, fill))
        details["win_scaling"] = sc.as_dict()
        for sv, per_m in sc.median_s.items():
            for M, t in per_m.items():
                figures[f"est_win_{sv}_m{M}_s"] = t
        for sv, g in sc.growth.items():
            figures[f"est_win_{sv}_growth"] = g
        figures["ratio_win_dual_highs_m20"] = sc.dual_over_highs[20]

    def closed_loop() -> None:
        r = bench_closed_loop.run()
        details["closed_loop"] = r
        for case, fig in r.items():
            figures[f"loop_{case}_step_s"] = fig["step_median_s"]
            figures[f"loop_{case}_step_mean_s"] = fig["step_mean_s"]
            figures[f"loop_{case}_wall_per_step_s"] = fig["wall_per_step_s"]
            figures[f"loop_{case}_rtf"] = fig["real_time_factor"]

    def threads() -> None:
        r = bench_closed_loop.threads_under_load()
        figures["threads_one_s"] = r["one_thread_s"]
        figures["threads_two_s"] = r["two_threads_s"]
        figures["threads_ratio"] = r["ratio"]
        details["threads_under_load"] = r

    def cli() -> None:
        h = bench_cli.help_startup(reps.help, 1)
        figures["help_s"] = h.median_s
        t, rss = bench_cli.run_exp1(reps.run, reps.run_warmup)
        figures["run_exp1_s"] = t.median_s
        figures["run_exp1_maxrss_bytes"] = float(rss)
        details["cli"] = {"help": h.as_dict(), "run_exp1": t.as_dict(), "run_exp1_maxrss": rss}

    def report_scale() -> None:
        t, rss, per_run = bench_cli.report_at_scale(1000)
        figures["report_1000_s"] = t.median_s
        figures["report_1000_maxrss_bytes"] = float(rss)
        figures["report_1000_bytes_per_run"] = per_run
        details["report_1000"] = {"timing": t.as_dict(), "maxrss": rss, "bytes_per_run": per_run}

    def sweep() -> None:
        t, report_s, rss, by_kind = bench_cli.paper_sweep(jobs=2)
        figures["sweep_paper_s"] = t.median_s
        figures["sweep_paper_report_s"] = report_s
        figures["sweep_paper_maxrss_bytes"] = float(rss)
        figures["sweep_paper_run_wall_sum_s"] = sum(d["wall_s"] for d in by_kind.values())
        details["sweep"] = {
            "timing": t.as_dict(),
            "report_s": report_s,
            "maxrss": rss,
            "jobs": 2,
            "runs": by_kind,
        }

    plan: list[tuple[str, Callable[[], None]]] = [
        ("recording (exp1, UBF & InCF)", record),
        ("model update and RK4", model),
        ("MPC vs OSQP, DAQP and lstsq; N = 5 … 80", mpc),
        ("constrained MPC vs DAQP, OSQP and Clarabel; N = 10 … 80", constrained),
        ("estimators", estimators),
    ]
    if not skip_closed_loop:
        plan.append(("closed loop (UBF & InCF, WIN & InCF)", closed_loop))
        plan.append(("BLAS threads under a 2-job load", threads))
    if not skip_cli:
        plan.append(("ubfmpc --help and ubfmpc run", cli))
        plan.append(("ubfmpc report of a 1000-run archive", report_scale))
    if not skip_paper:
        plan.append(("paper sweep, 80 runs, --jobs 2", sweep))
    started = datetime.now(UTC).isoformat()
    for name, fn in plan:
        _timed_section(name, log, sections, fn)
    return {
        "format": "ubfmpc-bench",
        "format_version": 1,
        "started_utc": started,
        "finished_utc": datetime.now(UTC).isoformat(),
        "reps": reps.__dict__,
        "machine": machine_info(),
        "sections": sections,
        "figures": figures,
        "details": details,
    }


# --------------------------------------------------------------------------------------------
# reporting


def _git_commit() -> str:
    import subprocess

    try:
        out = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True
        )
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
        )
        return out.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except OSError:
        return "?"


def load_summary(results: dict) -> str:
    """``1-min load 1.2 → 2.3 (min … max over the sections)`` for the record."""
    sections = results.get("sections", {})
    loads = [s["load_before"][0] for s in sections.values()] + [
        s["load_after"][0] for s in sections.values()
    ]
    if not loads:
        return "not recorded"
    return f"1-minute load average {min(loads):.2f} … {max(loads):.2f} during the run"


def render_markdown(results: dict) -> str:
    """``docs/benchmarks.md``: how to run, what is measured, the machine, the table."""
    m = results["machine"]
    blas = m.get("blas", {}).get("blas", "?") if isinstance(m.get("blas"), dict) else "?"
    rows = table_rows(results["figures"])
    lines = [
        "# Benchmarks",
        "",
        "Speed and memory of ubfmpc against its targets, measured by `make bench`",
        "(`.venv/bin/python benchmarks/bench.py`; `--quick` for fewer repetitions, `--skip-paper`",
        "to leave out the 80-run sweep). The script writes this file and `results/bench.json`",
        "(every figure with its p10/p90 and repetitions, the machine, the load); this file is",
        "committed as generated by a real run.",
        "",
        "What is measured, all on the PKM at the paper's settings (configs/exp1.yaml, N = 10,",
        "InCF): each time is the median of `time.perf_counter_ns` samples after a warm-up",
        "(`benchmarks/bench_harness.py: median_time`). The MPC and the estimators replay a real",
        "closed-loop run (its recorded `A_k, B_k, u_k, y_{k+1}, x̂_k` and reference previews).",
        "OSQP and `numpy.linalg.lstsq` are solved in the same run on the same stacked problem",
        "`𝒜U = b` (eq. 24). In the closed loop A and B change every step, so OSQP has to",
        "refactorise every step: the target *MPC step ≤ 1/3 of OSQP warm-started* is judged",
        'against "OSQP warm, new P each step" (prediction matrices, 𝒜, b, P = 𝒜ᵀ𝒜,',
        '`update(Px, q)`, `solve()` — the work `MPC.solve` does); "only q changes" (P set up',
        "once) is shown beside it. The closed-loop step is the median over the steps of a real",
        "run of the sum of `RunResult.timing` parts (model, controller, plant, estimator). The",
        "CLI figures run `.venv/bin/ubfmpc` in subprocesses; peak memory is the child's max RSS",
        "(`os.wait4`), MB = 10⁶ bytes.",
        "",
        f"Machine: {m['cpu']}, {m['cores']} cores, {m['os']}; Python {m['python']}, numpy "
        f"{m['numpy']}, scipy {m['scipy']}, numba {m['numba']}, OSQP {m['osqp']}, HiGHS "
        f"{m['highspy']}; BLAS {blas}.",
        f"Run {results['started_utc'][:19]} UTC at commit {results.get('git_commit', '?')}, "
        f"repetitions {results['reps']['kernel']} (kernels), {results['reps']['osqp']} (OSQP), "
        f"{results['reps']['estimator']} (UBF, KF), {results['reps']['win']} (WIN); "
        f"{load_summary(results)} (the machine is shared, 2 cores; the load counts the "
        "benchmark's own process, and the sweep's 2 workers while it runs).",
        "",
        "| figure | median | target | verdict | note |",
        "|---|---:|---:|:---:|---|",
    ]
    for r in rows:
        label = (
            r["figure"].replace("  ", "&nbsp;&nbsp;", 1)
            if r["figure"].startswith("  ")
            else r["figure"]
        )
        verdict_md = {"PASS": "PASS", "MISS": "**MISS**"}.get(r["verdict"], r["verdict"])
        lines.append(f"| {label} | {r['value']} | {r['target']} | {verdict_md} | {r['note']} |")
    lines += ["", *constrained_markdown(results)]
    return "\n".join(lines)


def constrained_tables(figures: dict[str, float]) -> dict[str, list[list[str]]]:
    """The per-horizon tables of the constrained MPC section, one per case: rows of
    [figure, value at each N of ``bench_constrained.HORIZONS``]."""
    return {
        case: [
            [label, *(fmt(figures.get(key.format(N=N)), unit) for N in bench_constrained.HORIZONS)]
            for label, key, unit in bench_constrained.matrix(case)
        ]
        for case in bench_constrained.CASES
    }


def constrained_markdown(results: dict) -> list[str]:
    """The section of ``docs/benchmarks.md`` with the constrained step's per-horizon tables."""
    c = bench_constrained
    head = "| figure | " + " | ".join(f"N = {N}" for N in c.HORIZONS) + " |"
    rule = "|---|" + "---:|" * len(c.HORIZONS)
    lines = [
        "## Constrained MPC step, N = 10 … 80",
        "",
        "The rows *mpc constrained* above, in full (`benchmarks/bench_constrained.py`): the",
        f"recorded Exp. I run replayed on {c.BLOCKS} blocks of {c.BLOCK} consecutive steps spread",
        "over the path, a hard torque box binding on "
        f"{100 * c.BINDING:.0f} % of the steps' unconstrained plans (its",
        "limit per N), and the soft corridor of configs/exp1-corridor.yaml. Medians over the",
        "steps of the whole controller step (`ubfmpc.mpc.MPCSolver.solve`) and of each peer",
        "on the same problems in the same run: DAQP's set-up and solve alone on the condensed",
        "QP (H given,",
        "primal tolerance 1e-12, cold; the corridor in DAQP's soft form, one solve), OSQP on",
        "the sparse stage-wise QP (warm, `update(q, l, u, Ax)` + `solve()`, eps 1e-8, polished,",
        f"at most {c.OSQP_MAX_ITER} iterations), Clarabel on the same QP (`update` + `solve`,",
        "gap and feasibility 1e-10); ours: DAQP at 1e-12 (`qr`), residuals 1e-10 (`riccati`).",
        "Iterations are means a step (DAQP's are its active-set changes; `qr`'s include the",
        "soft rows' weight corrections). *First move off qr's*: the largest difference over",
        "the steps, relative to the largest |u| (OSQP at its cap on the corridor is far off).",
        "",
    ]
    for case, table in constrained_tables(results["figures"]).items():
        lines += [f"**{c.CASE_LABELS[case]}**", "", head, rule]
        lines += [f"| {' | '.join(row)} |" for row in table]
        lines.append("")
    return lines


def print_table(results: dict) -> None:
    """The table in the terminal, with rich."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    t = Table(title="ubfmpc benchmarks (medians)", box=box.SIMPLE_HEAD)
    t.add_column("figure")
    t.add_column("median", justify="right", no_wrap=True)
    t.add_column("target", justify="right", no_wrap=True)
    t.add_column("verdict", justify="center")
    t.add_column("note", style="dim")
    style = {"PASS": "[green]PASS[/]", "MISS": "[bold red]MISS[/]"}
    for r in table_rows(results["figures"]):
        t.add_row(
            r["figure"], r["value"], r["target"], style.get(r["verdict"], r["verdict"]), r["note"]
        )
    console = Console()
    if not console.is_terminal:
        console = Console(width=140)  # piped or logged: do not wrap the table at 80 columns
    console.print(t)
    for case, table in constrained_tables(results["figures"]).items():
        tc = Table(title=f"constrained MPC, {bench_constrained.CASE_LABELS[case]} (medians)",
                   box=box.SIMPLE_HEAD)  # fmt: skip
        tc.add_column("figure")
        for N in bench_constrained.HORIZONS:
            tc.add_column(f"N = {N}", justify="right", no_wrap=True)
        for row in table:
            tc.add_row(*row)
        console.print(tc)
    console.print(f"[dim]{load_summary(results)}; machine: {results['machine']['cpu']}[/]")


def write_outputs(results: dict, json_path: Path, md_path: Path | None) -> None:
    """``results/bench.json`` and (unless ``md_path`` is None) ``docs/benchmarks.md``."""
    json_path.parent.mkdir(parents=True, exist_ok=True)
    results = dict(results, table=table_rows(results["figures"]))
    json_path.write_text(json.dumps(results, indent=2, default=float) + "\n")
    if md_path is not None:
        md_path.parent.mkdir(parents=True, exist_ok=True)
        md_path.write_text(render_markdown(results))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="fewer repetitions (a rough look)")
    p.add_argument("--skip-paper", action="store_true", help="leave out the 80-run paper sweep")
    p.add_argument("--json", type=Path, default=ROOT / "results" / "bench.json")
    p.add_argument("--md", type=Path, default=ROOT / "docs" / "benchmarks.md")
    p.add_argument("--no-md", action="store_true", help="do not rewrite docs/benchmarks.md")
    p.add_argument(
        "--render",
        type=Path,
        metavar="BENCH_JSON",
        help="measure nothing: re-render the table and --md from a bench.json of an earlier run",
    )
    args = p.parse_args(argv)

    from rich.console import Console

    err = Console(stderr=True)
    if args.render is not None:
        results = json.loads(args.render.read_text())
        if not args.no_md:
            args.md.write_text(render_markdown(results))
        print_table(results)
        err.print("" if args.no_md else f"[green]wrote[/] {args.md}")
        return 0
    results = collect(QUICK if args.quick else FULL, skip_paper=args.skip_paper, log=err.print)
    results["git_commit"] = _git_commit()
    results["mode"] = "quick" if args.quick else "full"
    write_outputs(results, args.json, None if args.no_md else args.md)
    print_table(results)
    err.print(f"[green]wrote[/] {args.json}" + ("" if args.no_md else f" and {args.md}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
