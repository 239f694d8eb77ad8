"""The command line, end to end, in subprocesses (not a test).

- ``help``: start-up time of ``.venv/bin/ubfmpc --help`` (Python start, imports, typer);
- ``run``: ``ubfmpc run configs/exp1.yaml --out <tmp>`` — wall time end to end (simulation,
  archive, figures, summary) and peak memory, the child's max RSS from ``os.wait4``;
- ``sweep``: ``ubfmpc sweep configs/paper.yaml --jobs 2 --out <tmp>/sweep.h5`` — the 80 runs of
  ``make paper`` from an empty archive, then ``ubfmpc report`` of that archive (timed apart and
  together); the max RSS is the largest of the processes and their waited-for workers.

Every wall time goes through ``bench_harness.median_time``; each call gets a fresh output
directory so no run is skipped as already done.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench_harness import ROOT, Timing, median_time

UBFMPC = Path(sys.executable).with_name("ubfmpc")


#: A small launcher that runs the command and prints the command's own max RSS [kB]: the
#: benchmark process is large, and a child forked from it carries its resident pages in
#: ``ru_maxrss`` (Linux keeps the high-water mark across ``execve``), so the child is started by
#: this small interpreter instead and its RUSAGE_CHILDREN measured there.
_LAUNCHER = (
    "import resource, subprocess, sys; "
    "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode; "
    "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss); sys.exit(rc)"
)


def run_child(args: list[str]) -> int:
    """Run ``args`` (output discarded) and return its max RSS in bytes; raise if it fails."""
    done = subprocess.run(
        [sys.executable, "-c", _LAUNCHER, *args], cwd=ROOT, capture_output=True, text=True
    )
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} exited {done.returncode}:\n{done.stderr[-2000:]}")
    return int(done.stdout.strip().splitlines()[-1]) * 1024  # Linux: kilobytes


def time_command(make_args, reps: int, warmup: int = 0) -> tuple[Timing, int]:
    """``median_time`` of ``run_child(make_args(tmpdir))`` and the largest max RSS [bytes]."""
    rss = [0]

    def call(i: int) -> None:
        with tempfile.TemporaryDirectory(prefix="ubfmpc-bench-") as tmp:
            rss[0] = max(rss[0], run_child(make_args(Path(tmp))))

    return median_time(call, reps, warmup), rss[0]


def help_startup(reps: int = 10, warmup: int = 1) -> Timing:
    """Median wall time of ``ubfmpc --help``."""
    return time_command(lambda tmp: [str(UBFMPC), "--help"], reps, warmup)[0]


def run_exp1(reps: int = 3, warmup: int = 1) -> tuple[Timing, int]:
    """Wall time and peak RSS of ``ubfmpc run configs/exp1.yaml --out <tmp>``."""
    return time_command(
        lambda tmp: [str(UBFMPC), "run", "configs/exp1.yaml", "--out", str(tmp)], reps, warmup
    )


def paper_sweep(jobs: int = 2) -> tuple[Timing, float, int, dict[str, dict[str, float]]]:
    """Wall time of the paper sweep (80 runs) with ``jobs`` processes from an empty archive and
    its report together, the report's share [s], the peak RSS, and the runs' own wall times
    summed by experiment & estimator (where the sweep's time goes)."""
    from ubfmpc.archive import list_runs

    by_kind: dict[str, dict[str, float]] = {}

    def args(tmp: Path) -> list[str]:
        out = tmp / "sweep.h5"
        return [str(UBFMPC), "sweep", "configs/paper.yaml", "--jobs", str(jobs), "--out", str(out)]

    rss = [0]
    report_s = [0.0]

    def call(i: int) -> None:
        with tempfile.TemporaryDirectory(prefix="ubfmpc-bench-") as tmp:
            rss[0] = max(rss[0], run_child(args(Path(tmp))))
            started = time.perf_counter()
            report = [str(UBFMPC), "report", str(Path(tmp) / "sweep.h5"), "--out", tmp]
            rss[0] = max(rss[0], run_child(report))
            report_s[0] = time.perf_counter() - started
            for r in list_runs(Path(tmp) / "sweep.h5"):
                d = by_kind.setdefault(f"{r.name}-{r.estimator}", {"runs": 0, "wall_s": 0.0})
                d["runs"] += 1
                d["wall_s"] += r.wall_s

    timing = median_time(call, reps=1)
    return timing, report_s[0], rss[0], by_kind


#: The archive of the report at scale, cached between benchmark runs (≈ 255 MB).
LARGE_ARCHIVE = ROOT / "results" / "bench-1000-runs.h5"


def large_archive(runs: int = 1000) -> Path:
    """An archive of ``runs`` Exp. II runs (UBF & InCF, a 1 s hold): one simulated run stored
    under ``runs`` seeds — what a report reads of a large sweep, made in ≈ 30 s, not an hour.
    Cached at :data:`LARGE_ARCHIVE` while it holds ``runs`` runs."""
    import copy

    from ubfmpc.archive import Archive, list_runs
    from ubfmpc.config import load_config, reference_of, resolved_dict
    from ubfmpc.experiment import run_experiment
    from ubfmpc.health import with_warnings
    from ubfmpc.metrics import compute_metrics

    if LARGE_ARCHIVE.is_file() and len(list_runs(LARGE_ARCHIVE)) == runs:
        return LARGE_ARCHIVE
    LARGE_ARCHIVE.unlink(missing_ok=True)
    cfg = load_config(ROOT / "configs" / "exp2.yaml", ["reference.hold=1.0"])
    base = resolved_dict(cfg)
    result = with_warnings(run_experiment(cfg), base)
    metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    with Archive(LARGE_ARCHIVE, "a") as a:
        for seed in range(runs):
            config = copy.deepcopy(base)
            config["seed"] = seed
            a.add_run(result, config=config, metrics=metrics)
    return LARGE_ARCHIVE


def report_at_scale(runs: int = 1000) -> tuple[Timing, int, float]:
    """Wall time and peak RSS of ``ubfmpc report`` of :func:`large_archive`, and its bytes
    per run."""
    path = large_archive(runs)
    timing, rss = time_command(
        lambda tmp: [str(UBFMPC), "report", str(path), "--out", str(tmp), "--no-archive-tables"],
        reps=1,
    )
    return timing, rss, path.stat().st_size / runs


if __name__ == "__main__":
    print("help", help_startup().median_s)
    t, rss = run_exp1()
    print("run", t.median_s, rss / 2**20, "MiB")
