"""Health warnings: a run whose data contradict the estimator's assumptions says so, the paper's
runs do not, and the warnings travel with the run (archive, show, sweep summary, validate)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

import ubfmpc
from helpers import only_archive
from ubfmpc.cli import app
from ubfmpc.health import EMPTY_EVENTS_LIMIT, ENCLOSURE_LIMIT

SHORT = {"reference.hold": 1.0}
NOISY = {**SHORT, "sensor.noise_bound": [2e-3, 2e-3, 2e-3]}  # twice the estimator's r


def test_a_run_whose_noise_is_twice_r_is_warned_about() -> None:
    run = ubfmpc.run("configs/exp2.yaml", set=NOISY)
    text = "\n".join(run.warnings)
    assert "estimator.r = [0.001, 0.001, 0.001] is below the simulated sensor.noise_bound" in text
    events = int(run.metrics["empty_events"])
    assert events > EMPTY_EVENTS_LIMIT * (run.result.steps - 1)
    assert f"{events} empty-intersection events" in text
    for i, name in enumerate(run.plant.state_names[:3]):  # the measured states: C reads them
        if run.metrics["enclosure_rate"][i] < ENCLOSURE_LIMIT:
            assert f"encloses the true {name} in only" in text
    assert any("encloses the true" in w for w in run.warnings)


@pytest.mark.slow
@pytest.mark.parametrize("config", ["configs/exp1.yaml", "configs/exp2.yaml"])
@pytest.mark.parametrize("estimator", ["ubf", "win"])
def test_the_papers_runs_are_not_warned_about(config: str, estimator: str) -> None:
    run = ubfmpc.run(config, set={"estimator.kind": estimator})
    assert run.warnings == ()
    assert min(run.metrics["enclosure_rate"][:3]) >= ENCLOSURE_LIMIT


def test_warnings_travel_with_the_run(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(app, ["validate", "configs/exp2.yaml", "--set",
                              "sensor.noise_bound=[2e-3,2e-3,2e-3]"])  # fmt: skip
    assert res.exit_code == 0 and "warning: estimator.r" in res.stderr
    sets = ["--set=reference.hold=1.0", "--set=sensor.noise_bound=[2e-3,2e-3,2e-3]"]
    res = runner.invoke(app, ["run", "configs/exp2.yaml", "--out", str(tmp_path), "--no-plot",
                              *sets])  # fmt: skip
    assert res.exit_code == 0 and "warning:" in res.stderr
    archive = only_archive(tmp_path)
    (stored,) = ubfmpc.load(archive)
    assert stored.warnings and stored.warnings == stored.result.warnings
    shown = runner.invoke(app, ["show", str(archive)])
    assert "warning" in shown.stdout and stored.warnings[0][:40] in shown.stderr
    sweep = ["sweep", "configs/exp2.yaml", "--estimators", "ubf", "--costs", "incf"]
    res = runner.invoke(app, [*sweep, "--seeds", "0", "--out", str(tmp_path / "s.h5"), *sets])
    assert res.exit_code == 0 and "1 run(s) with warnings" in res.stderr
