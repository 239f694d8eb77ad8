"""Any plant behind the contract: a plant written here runs through run → archive → show →
sweep → report; contract breaches and plant-sized keys are one-line config errors; the Python
API and the command line write the same archive; a user plant's code is in the run identity."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

import ubfmpc
from helpers import only_archive
from ubfmpc.cli import app
from ubfmpc.config import ConfigError, load_config, resolved_dict
from ubfmpc.plants import LTI, PlantInfo, contract_problems


class SpringMass:
    """m ẍ = −k x − c ẋ + u, measured in position: a plant of the contract in plain numpy."""

    state_names = ("pos", "vel")
    state_units = ("m", "m/s")
    input_names = ("force",)
    output_names = ("pos",)

    def __init__(self, k: float = 4.0, c: float = 0.4, m: float = 1.0) -> None:
        self.A = np.array([[0.0, 1.0], [-k / m, -c / m]])
        self.B = np.array([[0.0], [1.0 / m]])
        self.C = np.array([[1.0, 0.0]])

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        return self.A @ x + self.B @ u


class WrongShapes(SpringMass):
    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.A, self.B.T  # B_c of shape (1, 2), not (2, 1)


class NoDerivative:
    state_names, input_names, output_names = ("a",), ("u",), ("y",)
    C = np.eye(1)

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros((1, 1)), np.ones((1, 1))


def _config(model: str = "test_plants:SpringMass", **extra: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "name": "spring",
        "plant": {"model": model, "params": {"k": 4.0}},
        "sensor": {"noise_bound": [1e-3]},
        "reference": {
            "points": [[0.0], [0.05], [0.0]],
            "segment_time": 0.5,
            "dwell": 0.1,
            "lead_in": 0.1,
            "tail": 0.2,
        },
        "estimator": {"rho": [1e-6, 1e-6], "r": [1e-3], "prior_halfwidth": [1e-3, 1e-4]},
        "controller": {"q_u": 1e-3},
    }
    cfg.update(extra)
    return cfg


def _write(tmp_path: Path, data: dict[str, Any]) -> Path:
    path = tmp_path / "spring.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_the_contract_is_kept_by_the_built_in_plants_and_the_test_plant() -> None:
    from ubfmpc.plants import PKM

    for plant in (PKM(), LTI([[0, 1], [0, 0]], [[0], [1]], [[1, 0]]), SpringMass()):
        assert contract_problems(plant) == []
    assert any("derivative" in p for p in contract_problems(NoDerivative()))


def test_a_plant_of_a_test_file_goes_through_run_show_sweep_and_report(tmp_path: Path) -> None:
    runner = CliRunner()
    config = _write(tmp_path, _config())
    res = runner.invoke(app, ["run", str(config), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    archive = tmp_path / "spring-ubf-incf-s0.h5"
    with h5py.File(archive) as f:
        (g,) = f["runs"].values()
        assert g.attrs["plant"] == "test_plants:SpringMass"
        assert g["x"].shape[1:] == (2,) and g["u"].shape[1:] == (1,) and g["y"].shape[1:] == (1,)
        np.testing.assert_array_equal(g.attrs["C"], [[1.0, 0.0]])
        rmse = g["metrics/rmse_y"][()]
        assert rmse.shape == (1,) and 0 < rmse[0] < 0.05
    assert (tmp_path / "spring-ubf-incf-s0-estimate.png").is_file()
    assert not (tmp_path / "spring-ubf-incf-s0-path.png").exists()  # it does not draw itself
    assert "complete" in runner.invoke(app, ["show", str(archive)]).output
    sweep = tmp_path / "sweep.h5"
    res = runner.invoke(app, ["sweep", str(config), "--estimators", "ubf,kf", "--costs", "incf",
                              "--seeds", "0:2", "--out", str(sweep)])  # fmt: skip
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["report", str(sweep), "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    text = (tmp_path / "rep" / "study.csv").read_text()
    runs = ubfmpc.load(sweep)
    assert len(runs) == 4
    mean = np.mean([r.metrics["rmse_y"][0] for r in runs if r.estimator == "ubf"])
    assert text.splitlines()[0] == "estimator.kind,metric,component,mean,std,ci95,n"
    row = next(line for line in text.splitlines() if line.startswith("ubf,rmse_y,pos,"))
    assert float(row.split(",")[3]) == pytest.approx(mean, rel=1e-12)


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"plant": {"model": "no_such_module:Plant"}}, "plant.model: cannot import module"),
        ({"plant": {"model": "test_plants:Missing"}}, "has no attribute 'Missing'"),
        ({"plant": {"model": "test_plants:NoDerivative"}}, "lacks the method `derivative`"),
        ({"plant": {"model": "test_plants:SpringMass", "params": {"q": 1}}}, "rejected its params"),
        ({"plant": {"model": "pendulum2"}}, "unknown plant 'pendulum2'"),
        (
            {"plant": {"model": "test_plants:WrongShapes"}},
            "(2, 2) and (2, 1), got (2, 2) and (1, 2)",
        ),
    ],
)
def test_a_plant_that_cannot_be_built_is_one_config_error(
    tmp_path: Path, change: dict[str, Any], expected: str
) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, _config() | change))
    (line,) = info.value.problems
    assert expected in line and "\n" not in line


@pytest.mark.parametrize(
    ("override", "expected"),
    [
        ("estimator.rho=[1e-6]", "estimator.rho: expected 2 values, got 1"),
        ("estimator.r=[1e-3, 1e-3]", "estimator.r: expected 1 values, got 2"),
        ("reference.points.1=[0.1, 0.2]", "reference.points[1]: expected 1 values, got 2"),
        ("controller.q_u=[1, 2]", "controller.q_u: expected one number or 1 values, got 2"),
        ("plant.x0=[0, 0, 0]", "plant.x0: expected 2 values, got 3"),
    ],
)
def test_lengths_are_checked_against_the_plants_sizes(
    tmp_path: Path, override: str, expected: str
) -> None:
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, _config()), [override])
    assert any(expected in p for p in info.value.problems), info.value.problems


def test_plant_sized_keys_without_defaults_must_be_given(tmp_path: Path) -> None:
    data = _config()
    del data["estimator"]["rho"], data["sensor"]
    with pytest.raises(ConfigError) as info:
        load_config(_write(tmp_path, data))
    text = "\n".join(info.value.problems)
    assert "estimator.rho: required for plant 'test_plants:SpringMass'" in text
    assert "sensor.noise_bound: required" in text and "1 values" in text


def test_the_run_identity_follows_a_user_plants_source(tmp_path: Path) -> None:
    module = tmp_path / "myplant_fp.py"
    source = Path(__file__).read_text()
    module.write_text(source)
    path = _write(tmp_path, _config("myplant_fp:SpringMass"))
    first = resolved_dict(load_config(path))
    assert first["plant"]["fingerprint"].startswith("myplant_fp@")
    module.write_text(source + "\n# changed\n")
    import sys

    del sys.modules["myplant_fp"]
    assert resolved_dict(load_config(path))["plant"]["fingerprint"] != first["plant"]["fingerprint"]


def test_the_api_and_the_command_line_write_the_same_archive(tmp_path: Path) -> None:
    """`ubfmpc run` goes through ubfmpc.run: identical arrays and metrics, wall clock aside."""
    config = _write(tmp_path, _config())
    res = CliRunner().invoke(app, ["run", str(config), "--out", str(tmp_path), "--no-plot"])
    assert res.exit_code == 0, res.output
    ubfmpc.run(config).save(tmp_path / "api.h5")
    (cli,) = ubfmpc.load(tmp_path / "spring-ubf-incf-s0.h5")
    (api,) = ubfmpc.load(tmp_path / "api.h5")
    assert cli.run_id == api.run_id and cli.config == api.config
    for name in ("t", "w", "x", "y", "u", "x_hat", "x_lo", "x_hi"):
        np.testing.assert_array_equal(getattr(cli, name), getattr(api, name))
    clock = {k for k in cli.metrics if k.startswith(("timing_", "step_", "real_time"))}
    assert set(cli.metrics) == set(api.metrics)
    for key in set(cli.metrics) - clock:
        np.testing.assert_array_equal(cli.metrics[key], api.metrics[key])


def test_python_values_in_set_and_labelled_outputs(tmp_path: Path) -> None:
    run = ubfmpc.run(_config(), set={"controller.horizon": 4, "estimator.r": [2e-3]}, seed=3)
    assert run.config["controller"]["horizon"] == 4 and run.seed == 3
    ds = run.to_xarray()
    assert list(ds["state"].values) == ["pos", "vel"] and ds["x"].shape == run.x.shape
    np.testing.assert_array_equal(ds["x_hat"].sel(state="vel").values, run.x_hat[:, 1])
    df = ubfmpc.metrics_table([run])
    assert df.loc[0, "controller.horizon"] == 4
    assert df.loc[0, "rmse_y[pos]"] == pytest.approx(run.metrics["rmse_y"][0])
    assert isinstance(run.plant, PlantInfo) and run.plant.ny == 1


def test_the_pendulum_example_runs_from_its_own_directory(tmp_path: Path) -> None:
    """examples/pendulum.yaml loads `pendulum:Pendulum` from beside itself, draws the plant."""
    res = CliRunner().invoke(
        app,
        ["run", "examples/pendulum.yaml", "--out", str(tmp_path),
         "--set", "reference.points=[[0.1], [0.4]]", "--set", "reference.tail=0.1"],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    archive = only_archive(tmp_path)
    assert (tmp_path / f"{archive.stem}-plant.png").is_file()
    (run,) = ubfmpc.load(archive)
    assert run.plant.state_names == ("θ", "ω") and run.status == "complete"
    assert run.metrics["rmse_y"][0] < 0.05


def test_two_runs_racing_into_one_file_never_lose_one_silently(tmp_path: Path, monkeypatch) -> None:
    """Regression: two `ubfmpc run` of one config name with different settings into one --out
    both passed the replace check before either finished, and the second rename silently
    replaced the first run. The publish is now exclusive: the second is refused, the first
    kept. (With --set their names differ by the run id; here two config files share a name.)"""
    import ubfmpc.api

    first_cfg = _write(tmp_path, _config())
    second_cfg = tmp_path / "other.yaml"
    second_cfg.write_text(yaml.safe_dump(_config(controller={"q_u": 1e-3, "horizon": 8})))
    runner = CliRunner()
    first = runner.invoke(app, ["run", str(first_cfg), "--out", str(tmp_path), "--no-plot"])
    assert first.exit_code == 0, first.output
    path = tmp_path / "spring-ubf-incf-s0.h5"
    (kept,) = ubfmpc.load(path)
    # the second run's early check ran before the first published: let it pass
    monkeypatch.setattr(ubfmpc.api, "check_replace", lambda path, cfg: None)
    second = runner.invoke(app, ["run", str(second_cfg), "--out", str(tmp_path), "--no-plot"])
    assert second.exit_code == 2
    assert "already holds another run" in second.output and "--force" in second.output
    (still,) = ubfmpc.load(path)
    assert still.run_id == kept.run_id and still.config["controller"]["horizon"] == 10
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []
    # the same run recomputed replaces itself; --force replaces another
    again = runner.invoke(app, ["run", str(first_cfg), "--out", str(tmp_path), "--no-plot"])
    assert again.exit_code == 0, again.output
    forced = runner.invoke(
        app, ["run", str(second_cfg), "--out", str(tmp_path), "--no-plot", "--force"]
    )
    assert forced.exit_code == 0, forced.output
    assert ubfmpc.load(path)[0].config["controller"]["horizon"] == 8
