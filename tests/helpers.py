"""Helpers shared by the tests that drive real `ubfmpc` processes."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
from pathlib import Path

EXP2 = Path("configs/exp2.yaml")
SHORT = ["reference.hold=0.3", "reference.segment_time=1.0"]  # 0.5 + 1.0 + 0.3 s: 181 steps


def finished_while_writing(path: Path) -> int:
    """Finished runs in an archive that a live writer holds (HDF5 locks it against readers)."""
    import h5py

    try:
        with h5py.File(path, "r", locking=False) as f:
            return sum("status" in g.attrs for g in f.get("runs", {}).values())
    except Exception:
        return 0


def ubfmpc(*args: str) -> list[str]:
    """The command line of a real `ubfmpc` process (the console script's `main`)."""
    return [sys.executable, "-m", "ubfmpc.cli", *args]


def sets(overrides: list[str]) -> list[str]:
    """`--set` options for overrides."""
    return [a for s in overrides for a in ("--set", s)]


def start(cmd: list[str], stderr_path: Path) -> subprocess.Popen[bytes]:
    """Start ``cmd`` in its own session (so a signal can go to its whole process group, as
    Ctrl-C in a terminal does), stderr to a file."""
    with stderr_path.open("wb") as err:
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)


def wait_for_text(
    path: Path, text: str, proc: subprocess.Popen[bytes], timeout: float = 120
) -> None:
    """Wait until file ``path`` contains ``text`` (or fail if ``proc`` ends first)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            raise AssertionError(
                f"process ended ({proc.returncode}) before printing {text!r}: "
                f"{path.read_text(errors='replace')}"
            )
        time.sleep(0.05)
    raise AssertionError(f"no {text!r} within {timeout} s: {path.read_text(errors='replace')}")


def signal_group(proc: subprocess.Popen[bytes], signum: int) -> None:
    """Send ``signum`` to the process group of ``proc`` (all of a sweep's processes)."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signum)


def only_archive(directory: Path) -> Path:
    """The one archive ``ubfmpc run`` wrote into ``directory`` (its name carries a run-id
    suffix when the run had ``--set`` overrides)."""
    (path,) = [p for p in directory.glob("*.h5") if not p.name.startswith(".")]
    return path


def robot_models(steps: list[int], method: str = "zoh") -> list[tuple]:
    """The robot's frozen models along the path of ``configs/exp1.yaml``: for each step k, the
    discretised ``linear_like`` model (A_k, B_k) at the reference state x_k = [w_k; ẇ_k], and
    x_k (what the MPC sees when it tracks the path exactly)."""
    import numpy as np

    from ubfmpc.config import load_config, reference_of
    from ubfmpc.discretize import discretizer
    from ubfmpc.plants.pkm4rrr import PKM, PKMParams

    cfg = load_config("configs/exp1.yaml")
    ref, robot = reference_of(cfg), PKM(PKMParams(**cfg.plant.params))
    disc = discretizer(method)
    out = []
    for k in steps:
        x = np.r_[ref.w[k], ref.w_dot[k]]
        out.append((*disc(*robot.linear_like(x), cfg.sampling_period), x))
    return out
