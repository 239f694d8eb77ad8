"""Config schema: defaults of docs/configuration.md, one-line errors naming the key, overrides."""

from pathlib import Path

import numpy as np
import pytest
import yaml

from ubfmpc.config import (
    Config,
    ConfigError,
    estimator_settings,
    load_config,
    mpc_settings,
    resolved_dict,
    resolved_yaml,
)

EXP1 = Path("configs/exp1.yaml")


def _errors(tmp_path: Path, data: object, overrides: tuple[str, ...] = ()) -> list[str]:
    path = tmp_path / "c.yaml"
    path.write_text(data if isinstance(data, str) else yaml.safe_dump(data))
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides)
    assert all("\n" not in line for line in info.value.problems)
    return info.value.problems


def test_paper_configs_equal_the_schema_defaults_where_they_share_keys() -> None:
    """configs/exp1.yaml spells out docs/configuration.md, which the schema defaults also encode."""
    assert resolved_dict(load_config(EXP1)) == resolved_dict(Config())
    exp2 = load_config("configs/exp2.yaml")
    assert exp2.reference.stop_at == 1 and exp2.name == "exp2"


def test_paper_settings() -> None:
    """Paper Sec. IV-B: N = 10, Q_yw = I, Q_Δy = 3I (InCF) or 0 (StCF), Q_u = 1e-2 I, ρ, r."""
    cfg = load_config(EXP1)
    m = mpc_settings(cfg)
    assert m.horizon == 10
    np.testing.assert_array_equal(m.q_yw, np.ones(3))
    np.testing.assert_array_equal(m.q_dy, np.full(3, 3.0))
    np.testing.assert_array_equal(m.q_u, np.full(4, 1e-2))
    np.testing.assert_array_equal(mpc_settings(load_config(EXP1, ["controller.cost=stcf"])).q_dy, 0)
    e = estimator_settings(cfg)
    np.testing.assert_array_equal(e.rho, np.full(6, 1e-6))
    np.testing.assert_array_equal(e.r, np.full(3, 1e-3))
    np.testing.assert_array_equal(e.prior_hi - e.prior_lo, 2 * np.array([1e-3] * 3 + [1e-6] * 3))


def test_resolved_yaml_round_trips() -> None:
    cfg = load_config(EXP1, ["controller.horizon=20"])
    again = Config.model_validate(yaml.safe_load(resolved_yaml(cfg)))
    assert again == cfg and again.controller.horizon == 20


def test_overrides_are_typed_by_the_schema() -> None:
    cfg = load_config(
        EXP1, ["controller.q_u=[0.01, 0.02, 0.03, 0.04]", "seed=7", "model.discretization=euler"]
    )
    assert cfg.controller.q_u == [0.01, 0.02, 0.03, 0.04]
    assert cfg.seed == 7 and cfg.model.discretization == "euler"
    assert load_config(EXP1, ["reference.points.1.0=0.05"]).reference.points[1] == [0.05, 0.05, 0.1]


@pytest.mark.parametrize(
    ("override", "key", "expected"),
    [
        (
            "estimator.rho=[1e-6, 1e-6, 1e-6, 1e-6, 1e-6]",
            "estimator.rho",
            "expected 6 values, got 5",
        ),
        ("estimator.r=[1, 1]", "estimator.r", "expected 3 values, got 2"),
        ("estimator.prior_halfwidth=[1,1,1]", "estimator.prior_halfwidth", "expected 6 values"),
        ("controller.q_u=[1, 2]", "controller.q_u", "expected one number or 4 values, got 2"),
        ("controller.q_yw=[1, 2, 3, 4]", "controller.q_yw", "expected one number or 3 values"),
        ("sampling_period=0", "sampling_period", "expected a positive number"),
        ("sampling_period=-0.01", "sampling_period", "expected a positive number"),
        ("sampling_period=.nan", "sampling_period", "expected a finite number"),
        ("plant.params.mp=-2", "plant.params.mp", "expected a positive number"),
        ("sensor.noise_bound=[-1e-3, 1e-3, 1e-3]", "sensor.noise_bound", "≥ 0"),
        ("estimator.rho=[.inf, 1, 1, 1, 1, 1]", "estimator.rho", "finite"),
        ("controller.horizon=0", "controller.horizon", "greater than or equal to 1"),
        ("plant.integrator.substeps=0", "plant.integrator.substeps", "greater than or equal to 1"),
        ("estimator.kind=pf", "estimator.kind", "'ubf', 'win', 'kf' or 'zono'"),
        ("estimator.rhoo=1", "estimator.rhoo", "unknown key"),
        ("reference.stop_at=6", "reference.stop_at", "expected a turning-point index 1…5, got 6"),
        ("reference.points.3=[0.5, 0.5, 0]", "reference.points[3]", "out of reach of arm"),
        ("reference.points.2=[-0.1242, -0.1242, 0]", "reference.points[2]", "singular"),
        ("controller.u_max=0", "controller.u_max", "positive"),
        ("controller.q_u=0", "controller.q_u", "positive"),
        ("controller.q_dy=-1", "controller.q_dy", "≥ 0"),
    ],
)
def test_each_problem_is_one_line_naming_file_and_key(
    tmp_path: Path, override: str, key: str, expected: str
) -> None:
    data = yaml.safe_load(EXP1.read_text())
    problems = _errors(tmp_path, data, (override,))
    assert len(problems) == 1, problems
    assert problems[0].startswith(f"{tmp_path / 'c.yaml'} (with --set): {key}: "), problems
    assert expected in problems[0]


def test_several_problems_are_all_reported(tmp_path: Path) -> None:
    problems = _errors(tmp_path, {"sampling_period": -1, "controller": {"horizon": 0, "foo": 1}})
    keys = {p.split(": ")[1] for p in problems}
    assert keys == {"sampling_period", "controller.horizon", "controller.foo"}


def test_segment_through_singularity_is_reported(tmp_path: Path) -> None:
    """Both end points reachable, the straight segment between them is not."""
    data = {"reference": {"points": [[0, 0, 0], [-0.1241, -0.1241, 0], [-0.12, -0.13, 0]]}}
    problems = _errors(tmp_path, data)
    assert any("segment from point" in p for p in problems) or any("points[" in p for p in problems)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("", "the file is empty"),
        ("- 1\n- 2\n", "expected a YAML mapping"),
        ("a: [1, 2\n", "not valid YAML at line"),
    ],
)
def test_file_level_problems(tmp_path: Path, text: str, expected: str) -> None:
    (problem,) = _errors(tmp_path, text)
    assert expected in problem


def test_missing_and_binary_files(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="no such config file"):
        load_config(tmp_path / "nope.yaml")
    binary = tmp_path / "b.yaml"
    binary.write_bytes(b"\xff\xfe\x00\x81garbage")
    with pytest.raises(ConfigError, match=r"not a text file|not valid YAML"):
        load_config(binary)


def test_bad_override_syntax() -> None:
    with pytest.raises(ConfigError, match=r"expected key\.path=value"):
        load_config(EXP1, ["controller.horizon"])
    with pytest.raises(ConfigError, match="list index"):
        load_config(EXP1, ["reference.points.9=[0, 0, 0]"])


# --------------------------------------------------------------------------- hostile input
BOMB = "\n".join(
    ["a: &a [lol, lol, lol, lol, lol, lol, lol, lol, lol]"]
    + [
        f"{c}: &{c} [{', '.join([f'*{p}'] * 9)}]"
        for p, c in zip("abcdefgh", "bcdefghi", strict=True)
    ]
)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        (BOMB, "expands to more than"),
        ("a: " + "[" * 300 + "]" * 300, "nested deeper than"),
        ("name: a\nseed: 1\nname: b\n", "duplicate key 'name' (first at line 1, again at line 3)"),
    ],
)
def test_hostile_yaml_is_one_line_and_cheap(tmp_path: Path, text: str, expected: str) -> None:
    (problem,) = _errors(tmp_path, text)
    assert expected in problem and len(problem) < 300


def test_a_huge_file_is_refused_before_parsing(tmp_path: Path) -> None:
    from ubfmpc.config import MAX_FILE_BYTES

    (problem,) = _errors(tmp_path, "# " + "x" * MAX_FILE_BYTES + "\n")
    assert "larger than a config can be" in problem


def test_exponent_floats_read_as_yaml_1_2_numbers(tmp_path: Path) -> None:
    """PyYAML (YAML 1.1) reads an unquoted 1e-3 as text; a config means the number."""
    path = tmp_path / "c.yaml"
    path.write_text("sampling_period: 1e-2\nestimator:\n  r: [1E-3, 2e-3, +3e-3]\n")
    cfg = load_config(path, ["controller.q_u=1e-2"])
    assert cfg.sampling_period == 0.01 and cfg.estimator.r == [1e-3, 2e-3, 3e-3]
    assert cfg.controller.q_u == 0.01


@pytest.mark.parametrize(
    ("override", "key", "expected"),
    [
        ("seed=true", "seed", "valid integer"),
        ('controller.horizon="10"', "controller.horizon", "valid integer"),
        ('sampling_period="0.01"', "sampling_period", "expected a number, got '0.01'"),
        ("seed=9223372036854775808", "seed", "less than or equal to 9223372036854775807"),
        ("name=../escaped", "name", "should match pattern"),
        ("name=" + "n" * 65, "name", "should match pattern"),
    ],
)
def test_values_that_are_not_what_they_look_like_are_refused(
    tmp_path: Path, override: str, key: str, expected: str
) -> None:
    problems = _errors(tmp_path, yaml.safe_load(EXP1.read_text()), (override,))
    assert len(problems) == 1 and f": {key}: " in problems[0] and expected in problems[0]


def test_an_unknown_key_suggests_the_nearest(tmp_path: Path) -> None:
    (problem,) = _errors(tmp_path, {"controller": {"horizn": 5}})
    assert "did you mean controller.horizon?" in problem
