"""controller.constraints and controller.u_prev: the issue's list validates into the constraint
values of ubfmpc.mpc.constraints, ``.inf`` opens a side in files, --set and --grid and is stored
as null, sizes are checked against the plant with one line naming the key, and the empty list
and null are neutral (left out of the resolved config, so run ids stay)."""

from pathlib import Path

import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from ubfmpc.cli import app
from ubfmpc.config import ConfigError, load_config, loop_setup, resolved_dict, validate_config
from ubfmpc.mpc.constraints import InputBox, InputRate, OutputBound, Soft, StateBound
from ubfmpc.sweep import build_spec, expand

EXP1 = Path("configs/exp1.yaml")

#: The list of the issue's example (the robot: nu = 4, ny = 3, n = 6), as YAML text.
ISSUE_LIST = """
  constraints:
    - {kind: input, lower: -4.0, upper: 4.0}
    - {kind: input_rate, max: 0.5}
    - {kind: output, lower: [-0.07, -.inf, -.inf], upper: [0.075, .inf, .inf]}
    - {kind: output, relative: true, max: [0.002, 0.002, .inf], soft: {weight: 1.0e4}}
    - {kind: state, lower: [-0.1, -0.1, -0.2, -1, -1, -2], upper: 0.1}
"""


def _with(tmp_path: Path, controller_text: str) -> Path:
    """configs/exp1.yaml with ``controller_text`` (YAML lines of the controller section)."""
    text = EXP1.read_text().replace("controller:\n", "controller:" + controller_text, 1)
    path = tmp_path / "c.yaml"
    path.write_text(text)
    return path


def _problems(path: Path, overrides: tuple[str, ...] = ()) -> list[str]:
    with pytest.raises(ConfigError) as info:
        load_config(path, overrides)
    return [line.split(": ", 1)[1] for line in info.value.problems]  # without the file name


def test_the_issues_list_validates_into_constraint_values(tmp_path: Path) -> None:
    cfg = load_config(_with(tmp_path, ISSUE_LIST))
    box, rate, out, corridor, state = cfg.controller.constraint_values()
    inf = np.inf
    assert type(box) is InputBox and box.soft is None
    np.testing.assert_array_equal([box.lower, box.upper], [[-4.0], [4.0]])
    assert type(rate) is InputRate
    np.testing.assert_array_equal([rate.lower, rate.upper], [[-0.5], [0.5]])  # max: ±max
    assert type(out) is OutputBound and not out.relative
    np.testing.assert_array_equal(out.lower, [-0.07, -inf, -inf])
    np.testing.assert_array_equal(out.upper, [0.075, inf, inf])
    assert type(corridor) is OutputBound and corridor.relative
    assert corridor.soft == Soft(weight=1.0e4, quadratic=0.0)
    np.testing.assert_array_equal(corridor.lower, [-0.002, -0.002, -inf])
    assert type(state) is StateBound
    np.testing.assert_array_equal(state.upper, [0.1])


def test_infinities_are_stored_as_null_and_the_resolved_config_round_trips(tmp_path: Path) -> None:
    cfg = load_config(_with(tmp_path, ISSUE_LIST))
    stored = resolved_dict(cfg)["controller"]["constraints"]
    assert stored[2] == {"kind": "output", "lower": [-0.07, None, None],
                         "upper": [0.075, None, None], "relative": False, "soft": None}  # fmt: skip
    assert stored[1]["lower"] == -0.5 and "max" not in stored[1]  # max is stored as its sides
    again = validate_config(yaml.safe_load(yaml.safe_dump(resolved_dict(cfg))))
    assert resolved_dict(again) == resolved_dict(cfg)
    assert str(again.controller.constraint_values()) == str(cfg.controller.constraint_values())
    assert again.controller.constraint_values()[2].lower[1] == -np.inf


def test_inf_is_accepted_by_set_and_by_grid(tmp_path: Path) -> None:
    """``.inf`` in a --set value and in a --grid axis (JSON, the sweep's override text, has no
    infinity: the grid once failed on it)."""
    cfg = load_config(EXP1, ["controller.constraints=[{kind: input, lower: -.inf, upper: 3}]"])
    assert cfg.controller.constraint_values()[0].lower[0] == -np.inf
    path = _with(tmp_path, "\n  constraints: [{kind: input, lower: -4, upper: 4}]\n")
    spec = build_spec([path], grid=["controller.constraints.0.upper=4.0,.inf"], seeds="0",
                      estimators=["ubf"], costs=["incf"])  # fmt: skip
    uppers = [t.config["controller"]["constraints"][0]["upper"] for t in expand(spec)]
    assert uppers == [4.0, None]


def test_sizes_are_checked_against_the_plant_naming_the_key(tmp_path: Path) -> None:
    text = "\n  constraints:\n    - {kind: input, max: 1}\n    - {kind: state, max: 1}\n" \
           "    - {kind: output, lower: -1, upper: [1, 2]}\n"  # fmt: skip
    assert _problems(_with(tmp_path, text)) == [
        "controller.constraints[2].upper: expected one number or 3 values, got 2"
    ]
    problems = _problems(EXP1, ("controller.u_prev=[1, 2]",))
    assert problems == ["controller.u_prev: expected 4 values, got 2"]


@pytest.mark.parametrize(
    ("item", "problem"),
    [
        ("{kind: input}", "controller.constraints[0]: expected a bound: lower, upper, or max"),
        ("{kind: input, max: 1, upper: 2}", "controller.constraints[0].max: give max"),
        ("{kind: input, max: -1}", "controller.constraints[0].max: expected numbers ≥ 0"),
        ("{kind: input, lower: .inf}", "controller.constraints[0].lower: inf bounds nothing"),
        ("{kind: input, upper: [1, 1, -.inf, 1]}", "controller.constraints[0].upper: -inf"),
        ("{kind: input, max: [1, .nan, 1, 1]}", "controller.constraints[0].max: expected a number"),
        ("{kind: state, relative: true, max: 1}", "controller.constraints[0].relative: only an"),
        ("{kind: input, lower: 2, upper: 1}", "controller.constraints[0]: input bounds: lower"),
        ("{kind: torque, max: 1}", "controller.constraints[0].kind: Input should be 'input'"),
        ("{kind: input, max: 1, soft: {weight: 0}}", "controller.constraints[0].soft.weight"),
        ("{kind: input, max: 1, soft: {weight: 1, quadratic: -1}}", "soft.quadratic"),
    ],
)
def test_a_bad_constraint_is_one_line_naming_its_key(item: str, problem: str) -> None:
    (line,) = _problems(EXP1, (f"controller.constraints=[{item}]",))
    assert problem in line


def test_u_max_is_merged_after_the_list_and_must_overlap_its_boxes() -> None:
    cfg = load_config(EXP1, ["controller.constraints=[{kind: input, lower: -1, upper: 5}]",
                             "controller.u_max=2"])  # fmt: skip
    listed, u_max = cfg.controller.constraint_values()
    np.testing.assert_array_equal(listed.upper, [5.0])
    assert type(u_max) is InputBox and u_max.soft is None and float(u_max.upper) == 2.0
    (line,) = _problems(EXP1, ("controller.constraints=[{kind: input, lower: 3}]",
                               "controller.u_max=2"))  # fmt: skip
    assert line.startswith("controller.constraints: input bounds: the input boxes do not overlap")


def test_the_defaults_are_neutral_left_out_of_the_resolved_config() -> None:
    """An empty list and u_prev: null are not written, so every existing run keeps its id
    (tests/test_run_ids.py pins them); an explicit empty list is the same config."""
    plain = resolved_dict(load_config(EXP1))
    assert "constraints" not in plain["controller"] and "u_prev" not in plain["controller"]
    assert resolved_dict(load_config(EXP1, ["controller.constraints=[]",
                                            "controller.u_prev=null"])) == plain  # fmt: skip


def test_u_prev_reaches_the_loop() -> None:
    setup = loop_setup(load_config(EXP1, ["controller.u_prev=[0.1, 0.2, 0.3, 0.4]"]))
    np.testing.assert_array_equal(setup.u_prev, [0.1, 0.2, 0.3, 0.4])
    assert loop_setup(load_config(EXP1)).u_prev is None


def test_validate_refuses_a_bad_constraint_with_exit_2_and_no_traceback() -> None:
    result = CliRunner().invoke(
        app, ["validate", str(EXP1), "--set", "controller.constraints=[{kind: output, max: [1]}]"]
    )
    assert result.exit_code == 2
    assert "controller.constraints[0].max: expected one number or 3 values, got 1" in result.output
    assert "lower" not in result.output  # the key the user wrote, once
    assert "Traceback" not in result.output


def test_the_budget_counts_the_constrained_qp_before_running() -> None:
    """Per stage: 4 input rows, 2 corridor rows (ψ open), 6 state rows = 12, over N = 10;
    variables: 40 inputs and a slack per stage for the 2 soft rows and the 6 hard state rows
    (the fallback softens those; input boxes stay hard); the condensed path's QP adds memory
    and work, none without constraints."""
    from ubfmpc.budget import estimate

    plain = estimate(load_config(EXP1), 6, 4, 3)
    assert (plain.qp_variables, plain.qp_rows) == (0, 0)
    sets = ["controller.constraints=[{kind: input, max: 1}, {kind: output, relative: true, "
            "max: [1e-3, 1e-3, .inf], soft: {weight: 1}}, {kind: state, upper: 1}]"]  # fmt: skip
    constrained = estimate(load_config(EXP1, sets), 6, 4, 3)
    assert (constrained.qp_variables, constrained.qp_rows) == (10 * (4 + 8), 10 * 12)
    assert constrained.memory > plain.memory and constrained.mpc_flops > plain.mpc_flops
