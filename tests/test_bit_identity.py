"""The robot's trajectories are bit-identical to those of ubfmpc 0.1 (before the plant contract).

The digests cover x, y, u, x̂, the box, the archived models A, B and the cost J of short
Experiment II runs: every estimator, the joint UBF update, and the linear-like discrete plant with
process noise (which draws from the run's generator before the measurement noise does).

Bits depend on the CPU's kernels, not only on the code: OpenBLAS picks its dgemm/dgemv/LAPACK
kernels per CPU core at load time, and their summation order differs (the first difference is the
ZOH model B₀ of step 0: the compiled Padé ``expm`` multiplies through BLAS; the MPC's QR and the
KF's products follow). On the same machine ``OPENBLAS_CORETYPE=Sandybridge`` changes every digest
below; an AVX-512 machine picks OpenBLAS's SkylakeX kernels by itself, and numpy dispatches its
AVX-512 loops (other transcendental implementations). So the cases run in one child process with
the environment ``PINNED``: OpenBLAS's Haswell kernels (AVX2 + FMA, present on every x86-64 CPU
that has AVX2, Intel or AMD) in numpy's and scipy's OpenBLAS alike, one BLAS thread, and numpy's
AVX-512 dispatch targets disabled (names unknown to the machine are accepted silently). The child
reports the kernels it ran on, so a pin that stops taking effect fails by name, not as a digest.
numba's code generation does not enter (no fastmath: ``NUMBA_CPU_NAME=generic`` gives the same
digests), nor do numpy's AVX2 loops (``NPY_DISABLE_CPU_FEATURES=X86_V3`` neither) or the threads.

The digests were recorded by running the code of commit f5ab940 (the last before the loop took
its plant through the contract; every case below existed there, WIN with HiGHS, its only solver
then) under ``PINNED`` with numpy 2.4.6, scipy 1.17.1 (scipy-openblas 0.3.31) and numba 0.68.1 on
an AMD EPYC (Zen 3); the current code gives the same digests there, and both give the same other
digests under the Sandybridge kernels. The three ``discrete`` digests were re-recorded once, on
purpose, when the discrete plant began to step the model of step 2 itself (A_k, B_k at the
estimate, no mismatch) instead of the model at the true state (CHANGELOG).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from typing import Any

import pytest

SHORT = ["reference.hold=0.5", "reference.segment_time=0.6", "reference.lead_in=0.1", "seed=5"]
DISCRETE = [
    "plant.integrator.method=discrete",
    "plant.process_noise=[1e-7,1e-7,1e-7,1e-6,1e-6,1e-6]",
]
RECORDED = {
    ("ubf", "paper"): "9e1ecd4565e8f1ddb023b3ad1cf8c062a866323b7191d41f83966abbce75cfe3",
    ("ubf", "joint"): "14e08b805719f7349ec2445614c8fea32f3ad062117f571101959984e7ac697a",
    ("ubf", "discrete"): "9a72c12481ee22b029928ecb24175c62f3da5f56fdb313ea803bca99630ec377",
    ("win", "paper"): "329bb78d9c767876abbe4985f579e311b5299de1d00951618e0c8c48c669c06e",
    ("win", "discrete"): "97e2ecbbcdccc7210316bb7d5c37e14cc46c0a18cbf253bb9b1e8a2f3217c356",
    ("kf", "paper"): "00cae3d7bcc1d94269f5c7a7062d191ffa73840c9ba5fc9d135d6cf56c2a0b93",
    ("kf", "discrete"): "20322f3a5dfdd2318e236e65b065208ecf54c27dca44f93b134163844659a9fd",
}
VARIANTS = {"paper": [], "joint": ["estimator.ubf.update=joint"], "discrete": DISCRETE}
HIGHS = ["estimator.win.solver=highs"]
"""WIN's runs of 0.1 used HiGHS (the default LP solver then); its digests pin that path."""
PINNED = {
    "OPENBLAS_CORETYPE": "Haswell",
    "OPENBLAS_NUM_THREADS": "1",
    "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR",
}
"""The numeric environment of the child that runs the cases (see the module's docstring)."""


def _kernels() -> dict[str, list[str]]:
    """The OpenBLAS cores loaded and numpy's dispatch targets above the baseline in use."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    from threadpoolctl import threadpool_info

    blas = {i["architecture"] for i in threadpool_info() if i["user_api"] == "blas"}
    return {"blas": sorted(blas), "numpy": [f for f in __cpu_dispatch__ if __cpu_features__[f]]}


def _digests() -> dict[str, str]:
    """Run every case in this process; their SHA-256 digests keyed ``estimator/variant``."""
    from ubfmpc.config import load_config
    from ubfmpc.experiment import run_experiment

    out = {}
    for estimator, variant in RECORDED:
        overrides = [*SHORT, f"estimator.kind={estimator}", *VARIANTS[variant], *HIGHS]
        r = run_experiment(load_config("configs/exp2.yaml", overrides))
        h = hashlib.sha256()
        for a in (r.x, r.y, r.u, r.x_hat, r.x_lo, r.x_hi, r.A, r.B, r.cost_J):
            h.update(a.tobytes())
        out[f"{estimator}/{variant}"] = h.hexdigest()
    return out


@pytest.fixture(scope="module")
def pinned_child() -> dict[str, Any]:
    """The kernels and the digests of one child process run with ``PINNED``."""
    from numpy._core._multiarray_umath import __cpu_features__

    if not (__cpu_features__.get("AVX2") and __cpu_features__.get("FMA3")):
        pytest.skip("the recorded digests need an x86-64 CPU with AVX2 and FMA (Haswell kernels)")
    proc = subprocess.run(
        [sys.executable, __file__],
        env={**os.environ, **PINNED},
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert proc.returncode == 0, proc.stderr
    result: dict[str, Any] = json.loads(proc.stdout.splitlines()[-1])
    return result


@pytest.mark.slow
def test_the_runs_use_the_pinned_kernels(pinned_child: dict[str, Any]) -> None:
    assert pinned_child["kernels"] == {"blas": ["Haswell"], "numpy": ["X86_V3"]}


@pytest.mark.slow
@pytest.mark.parametrize(("estimator", "variant"), list(RECORDED))
def test_robot_runs_are_bit_identical_to_the_recorded_ones(
    pinned_child: dict[str, Any], estimator: str, variant: str
) -> None:
    assert pinned_child["digests"][f"{estimator}/{variant}"] == RECORDED[(estimator, variant)]


if __name__ == "__main__":
    print(json.dumps({"kernels": _kernels(), "digests": _digests()}))
