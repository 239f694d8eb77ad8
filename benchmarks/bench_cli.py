"""The command line, end to end, in subprocesses (not a test).

- ``help``: start-up time of ``.venv/bin/ubfmpc --help`` (Python start, imports, typer);
- ``run``: ``ubfmpc run configs/exp1.yaml --out <tmp>`` — wall time end to end (simulation,
  archive, figures, summary) and peak memory, the child's max RSS from ``os.wait4``;
- ``sweep``: ``ubfmpc sweep configs/paper.yaml --jobs 2 --out <tmp>/sweep.h5`` — the 80 runs of
  ``make paper`` from an empty archive; its max RSS is the largest of the process and its
  waited-for workers.

Every wall time goes through ``bench_harness.median_time``; each call gets a fresh output
directory so no run is skipped as already done.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

from bench_harness import ROOT, Timing, median_time

UBFMPC = Path(sys.executable).with_name("ubfmpc")


def run_child(args: list[str]) -> int:
    """Run ``args`` (output discarded) and return its max RSS in bytes; raise if it fails."""
    proc = subprocess.Popen(
        args, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=False
    )
    assert proc.stderr is not None
    err = proc.stderr.read()  # drain before waiting, so a chatty child cannot block
    _, status, usage = os.wait4(proc.pid, 0)
    proc.returncode = os.waitstatus_to_exitcode(status)
    proc.stderr.close()
    if proc.returncode != 0:
        tail = err.decode(errors="replace")[-2000:]
        raise RuntimeError(f"{' '.join(args)} exited {proc.returncode}:\n{tail}")
    return int(usage.ru_maxrss) * 1024  # Linux: kilobytes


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


def paper_sweep(jobs: int = 2) -> tuple[Timing, int, dict[str, dict[str, float]]]:
    """Wall time and peak RSS of the paper sweep (80 runs) with ``jobs`` processes, from an
    empty archive, and the runs' own wall times summed by experiment & estimator (where the
    sweep's time goes)."""
    from ubfmpc.archive import list_runs

    by_kind: dict[str, dict[str, float]] = {}

    def args(tmp: Path) -> list[str]:
        out = tmp / "sweep.h5"
        return [str(UBFMPC), "sweep", "configs/paper.yaml", "--jobs", str(jobs), "--out", str(out)]

    rss = [0]

    def call(i: int) -> None:
        with tempfile.TemporaryDirectory(prefix="ubfmpc-bench-") as tmp:
            rss[0] = max(rss[0], run_child(args(Path(tmp))))
            for r in list_runs(Path(tmp) / "sweep.h5"):
                d = by_kind.setdefault(f"{r.name}-{r.estimator}", {"runs": 0, "wall_s": 0.0})
                d["runs"] += 1
                d["wall_s"] += r.wall_s

    return median_time(call, reps=1), rss[0], by_kind


if __name__ == "__main__":
    print("help", help_startup().median_s)
    t, rss = run_exp1()
    print("run", t.median_s, rss / 2**20, "MiB")
