"""The run ids of every shipped config are pinned: a new feature must not change them.

A run's id hashes its resolved config (docs/archive.md), so a new key with a default would
change the id of every existing run, and a resumed sweep would recompute what its archive holds.
The ids below were computed before the features of this round (ubfmpc 0.2.0, commit e8663f9);
each sweep file is pinned by a digest of its tasks' sorted run ids. User plants (examples/) are
left out on purpose: their ids hash the plant's code, which is theirs to change.
"""

import hashlib
from pathlib import Path

import pytest

from ubfmpc.sweep import build_spec, expand

RUN_IDS = {  # one run of the file as it stands (seed, estimator and cost of the file)
    "configs/double-integrator.yaml": "423f9ac1c48a563e",
    "configs/exp1.yaml": "d12265bcad80313d",
    "configs/exp1-corridor.yaml": "194651ea9fdf2144",  # new with the constraints (issue 19)
    "configs/exp1-torque.yaml": "db1421f7c398dcd7",  # new with the constraints (issue 19)
    "configs/exp2.yaml": "8ea9954f73d1e392",
    "configs/mass-spring-damper.yaml": "b5497661d9da6319",  # new with q_du (issue 23)
}
SWEEPS = {  # file → (number of runs, digest of the sorted run ids of its sweep)
    "configs/double-integrator.yaml": (20, "642acf1762ffbe96"),
    "configs/exp1.yaml": (20, "d491bdd011a4af8d"),
    "configs/exp1-corridor.yaml": (20, "f12cca9b571011f1"),  # new with the constraints
    "configs/exp1-torque.yaml": (20, "ceaeff98568f9425"),  # new with the constraints
    "configs/exp2.yaml": (20, "215b5017c4220d40"),
    "configs/mass-spring-damper.yaml": (20, "3256e89ce8faabe3"),  # new with q_du
    "configs/paper.yaml": (80, "5b3dc0f41f207294"),
    "configs/studies/corridor.yaml": (180, "6efb2acf5d5345ec"),  # new with the tightening
    "configs/studies/estimators.yaml": (24, "ef21125e60c91d87"),  # new with the zonotope filter
    "configs/studies/free-choices.yaml": (120, "3aa8f5e494760a38"),
    "configs/studies/horizon.yaml": (100, "8832b0496a30be89"),
    "configs/studies/misspecified.yaml": (120, "9416d00e8081675d"),  # + ρ axis (issue 23)
    "configs/studies/noise.yaml": (50, "503aa51cd91adefa"),
    "configs/studies/path.yaml": (40, "3873b2a2627d267c"),  # new: our path mirrored (issue 23)
    "configs/studies/window.yaml": (20, "d4b1e7a8eacfaefe"),
}


def test_every_shipped_config_is_pinned():
    shipped = {
        str(p) for p in (*Path("configs").glob("*.yaml"), *Path("configs/studies").glob("*.yaml"))
    }
    assert shipped == set(SWEEPS), "a new shipped config: pin its ids here"


@pytest.mark.parametrize("path", sorted(RUN_IDS))
def test_the_run_id_of_a_shipped_config_is_unchanged(path):
    from ubfmpc import Run, config_of
    from ubfmpc.config import resolved_dict

    assert Run(resolved_dict(config_of(path)), {}).run_id == RUN_IDS[path]


@pytest.mark.parametrize("path", sorted(SWEEPS))
def test_the_run_ids_of_a_shipped_sweep_are_unchanged(path):
    ids = sorted(t.run_id for t in expand(build_spec([Path(path)])))
    digest = hashlib.sha256(",".join(ids).encode()).hexdigest()[:16]
    assert (len(ids), digest) == SWEEPS[path]
