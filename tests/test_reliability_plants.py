"""User plants as a hostile user writes them (issue 22): a plant's own failure — an exception of
any kind or a ``sys.exit`` in its constructor, hooks or dynamics — is one line and the right exit
status (2 while the config is checked, 1 and a failed run once it runs), never a traceback or a
silent exit 0; a config cannot name any callable (``subprocess:getoutput``); the run identity
covers the modules a plant imports; names, sizes and divergence are checked; the size limits
of a config tell an alias bomb from a large matrix."""

from __future__ import annotations

import textwrap
import uuid
from pathlib import Path
from typing import Any

import h5py
import numpy as np
import pytest
import yaml
from typer.testing import CliRunner

from ubfmpc.archive import canonical_json, run_id
from ubfmpc.cli import app
from ubfmpc.config import ConfigError, load_config, reference_of, resolved_dict

runner = CliRunner()

#: A user's plant module: a spring–mass (2 states, 1 input, 1 output) whose subclasses break.
#: ``calls`` counts each instance's calls, so a fault can wait until the run is under way
#: (validation builds its own instance and calls the dynamics once at x0).
PLANT = """
import sys
import numpy as np


class Spring:
    state_names = ("pos", "vel")
    input_names = ("force",)
    output_names = ("pos",)

    def __init__(self, k=4.0, after=10**9):
        self.A = np.array([[0.0, 1.0], [-k, -0.4]])
        self.B = np.array([[0.0], [1.0]])
        self.C = np.array([[1.0, 0.0]])
        self.after = after
        self.calls = 0

    def late(self):
        self.calls += 1
        return self.calls > self.after

    def linear_like(self, x):
        return self.A, self.B

    def derivative(self, x, u):
        return self.A @ x + self.B @ u
"""


def _module(tmp_path: Path, body: str = "", prefix: str = "plant") -> str:
    """Write the plant module (with ``body`` appended) beside the config; its unique name."""
    name = f"{prefix}_{uuid.uuid4().hex[:10]}"
    (tmp_path / f"{name}.py").write_text(PLANT + textwrap.dedent(body))
    return name


def _config(model: str, **params: Any) -> dict[str, Any]:
    return {
        "name": "spring",
        "plant": {"model": model, "params": params},
        "sensor": {"noise_bound": [1e-3]},
        "reference": {
            "points": [[0.0], [0.05]],
            "segment_time": 0.3,
            "dwell": 0.0,
            "lead_in": 0.05,
            "tail": 0.1,
        },
        "estimator": {"rho": [1e-6, 1e-6], "r": [1e-3], "prior_halfwidth": [1e-3, 1e-4]},
        "controller": {"q_u": 1e-3, "horizon": 5},
    }


def _write(tmp_path: Path, data: dict[str, Any], name: str = "c.yaml") -> Path:
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def _errors(output: str) -> list[str]:
    return [line for line in output.splitlines() if line.startswith("error:")]


def _one_line(res: Any, code: int, *expected: str) -> str:
    """The command exited ``code`` with one error line holding ``expected``, no traceback."""
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == code, res.output
    assert "Traceback" not in res.output
    (line,) = _errors(res.output)
    for text in expected:
        assert text in line, line
    return line


def _validate(cfg: Path) -> Any:
    return runner.invoke(app, ["validate", str(cfg)])


def _run(cfg: Path, out: Path, *extra: str) -> Any:
    out.mkdir(exist_ok=True)
    return runner.invoke(app, ["run", str(cfg), "--out", str(out), "--no-plot", *extra])


def _only_run(archive: Path) -> h5py.AttributeManager:
    with h5py.File(archive) as f:
        (group,) = f["runs"].values()
        return dict(group.attrs)


# ============================================================ 4, 15: the plant's constructor
@pytest.mark.parametrize(
    ("raise_", "shown"),
    [
        ("raise RuntimeError('no licence')", "RuntimeError: no licence"),
        ("raise KeyError('gain')", "KeyError: 'gain'"),
        ("raise LookupError('table')", "LookupError: table"),
        ("raise OSError('disk')", "OSError: disk"),
        ("sys.exit(3)", "SystemExit(3)"),
        ("sys.exit(0)", "SystemExit(0)"),
        ("sys.exit('bye')", "SystemExit('bye')"),
    ],
)
def test_a_plant_whose_constructor_fails_is_one_line_exit_2(
    tmp_path: Path, raise_: str, shown: str
) -> None:
    body = f"""
    class Broken(Spring):
        def __init__(self, **kw):
            {raise_}
    """
    model = f"{_module(tmp_path, body)}:Broken"
    cfg = _write(tmp_path, _config(model))
    expected = (f"plant.model: '{model}' failed to build: {shown}",)
    _one_line(_validate(cfg), 2, *expected)
    _one_line(_run(cfg, tmp_path / "out"), 2, *expected)
    assert list((tmp_path / "out").iterdir()) == []


@pytest.mark.parametrize(
    "body",
    [
        # the dynamics, a hook or a member fail while the config is checked
        "class P(Spring):\n    def derivative(self, x, u):\n        sys.exit(0)\n",
        "class P(Spring):\n    def linear_like(self, x):\n        raise KeyError('A')\n",
        "class P(Spring):\n    def check(self, x):\n        raise TypeError('x is ' + str(x))\n",
        "class P(Spring):\n    def check(self, x):\n        sys.exit(2)\n",
        "class P(Spring):\n    def check_output(self, y):\n        raise IndexError('y')\n",
        "class P(Spring):\n    @property\n    def output_names(self):\n"
        "        raise KeyError('o')\n",
    ],
)
def test_a_plant_failing_while_the_config_is_checked_is_one_line_exit_2(
    tmp_path: Path, body: str
) -> None:
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:P"))
    _one_line(_validate(cfg), 2, "plant.model: ")
    _one_line(_run(cfg, tmp_path / "out"), 2, "plant.model: ")
    assert list((tmp_path / "out").iterdir()) == []


# ============================================================ 4, 16: the plant failing mid-run
MID_RUN = {
    "exit 0 in derivative": (
        "def derivative(self, x, u):\n    if self.late(): sys.exit(0)\n"
        "    return self.A @ x + self.B @ u",
        "the plant: SystemExit(0)",
    ),
    "exit 3 in derivative": (
        "def derivative(self, x, u):\n    if self.late(): sys.exit(3)\n"
        "    return self.A @ x + self.B @ u",
        "the plant: SystemExit(3)",
    ),
    "KeyError in derivative": (
        "def derivative(self, x, u):\n    if self.late(): raise KeyError('k')\n"
        "    return self.A @ x + self.B @ u",
        "the plant: KeyError: 'k'",
    ),
    "IndexError in derivative": (
        "def derivative(self, x, u):\n    if self.late(): raise IndexError('i')\n"
        "    return self.A @ x + self.B @ u",
        "the plant: IndexError: i",
    ),
    "MemoryError in derivative": (
        "def derivative(self, x, u):\n    if self.late(): raise MemoryError()\n"
        "    return self.A @ x + self.B @ u",
        "the plant: MemoryError",
    ),
    "derivative of the wrong shape": (
        "def derivative(self, x, u):\n    d = self.A @ x + self.B @ u\n"
        "    return d[:, None] if self.late() else d",
        "step 0: the plant: ",
    ),
    "linear_like returning None": (
        "def linear_like(self, x):\n    return None if self.late() else (self.A, self.B)",
        "the model update at the estimate: TypeError: linear_like(x) must return (A_c, B_c)",
    ),
    "linear_like exiting": (
        "def linear_like(self, x):\n    if self.late(): sys.exit(1)\n    return self.A, self.B",
        "the model update at the estimate: SystemExit(1)",
    ),
    "string matrices": (
        "def linear_like(self, x):\n    if self.late(): return self.A.astype(str), self.B\n"
        "    return self.A, self.B",
        "linear_like(x) must return a real (2, 2) A_c",
    ),
    "complex matrices": (
        "def linear_like(self, x):\n    if self.late(): return self.A + 1j, self.B\n"
        "    return self.A, self.B",
        "linear_like(x) must return a real (2, 2) A_c, got complex128",
    ),
    "TypeError in check": (
        "def check(self, x):\n    if self.late(): raise TypeError('bad x')",
        "the plant: TypeError: bad x",
    ),
    "state_bound as strings": ("state_bound = ('big', 'big')", "the plant's state_bound"),
}


@pytest.mark.parametrize("fault", list(MID_RUN))
def test_a_plant_failing_mid_run_is_archived_as_a_failed_run_exit_1(
    tmp_path: Path, fault: str
) -> None:
    member, shown = MID_RUN[fault]
    body = "class P(Spring):\n" + textwrap.indent(member, "    ") + "\n"
    model = f"{_module(tmp_path, body)}:P"
    cfg = _write(tmp_path, _config(model, after=8))
    assert _validate(cfg).exit_code == 0
    out = tmp_path / "out"
    line = _one_line(_run(cfg, out), 1, "the run failed at step ", shown)
    assert "\n" not in line
    (archive,) = out.glob("*.h5")
    attrs = _only_run(archive)
    assert attrs["status"] == "failed" and shown in attrs["error"]


def test_a_drawing_that_fails_after_the_archive_is_a_warning(tmp_path: Path) -> None:
    body = "class P(Spring):\n    def drawing(self, x):\n        raise KeyError('no axes')\n"
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:P"))
    res = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path)])
    assert res.exit_code == 0 and res.exception is None, res.output
    assert "warning:" in res.output and "the plant's drawing failed: KeyError" in res.output
    assert (tmp_path / "spring-ubf-incf-s0.h5").is_file()
    assert (tmp_path / "spring-ubf-incf-s0-outputs.png").is_file()
    assert not (tmp_path / "spring-ubf-incf-s0-plant.png").exists()


@pytest.mark.parametrize("jobs", ["1", "2"])
def test_a_sweep_records_a_plants_sys_exit_as_failed_and_goes_on(tmp_path: Path, jobs: str) -> None:
    body = (
        "class P(Spring):\n    def derivative(self, x, u):\n        if self.late(): sys.exit(0)\n"
        "        return self.A @ x + self.B @ u\n"
    )
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:P"))
    archive = tmp_path / "s.h5"
    res = runner.invoke(
        app,
        ["sweep", str(cfg), "--estimators", "ubf", "--costs", "incf", "--seeds", "0:2",
         "--grid", "plant.params.after=8,1000000000", "--jobs", jobs, "--out", str(archive)],
    )  # fmt: skip
    assert res.exit_code == 1, res.output
    assert "4 runs" in res.output and "2 computed, 2 failed" in res.output
    with h5py.File(archive) as f:
        status = sorted(
            (g.attrs["status"], "SystemExit(0)" in g.attrs["error"]) for g in f["runs"].values()
        )
    assert status == [("complete", False)] * 2 + [("failed", True)] * 2


def test_ctrl_c_in_a_plant_is_not_a_plant_failure() -> None:
    from ubfmpc.plants import PLANT_ERRORS

    assert not isinstance(KeyboardInterrupt(), PLANT_ERRORS)
    assert isinstance(SystemExit(0), PLANT_ERRORS) and isinstance(MemoryError(), PLANT_ERRORS)


# ============================================================ 6: a config cannot run any callable
@pytest.mark.parametrize(
    ("model", "params"),
    [
        ("subprocess:getoutput", {"cmd": "touch {sentinel}"}),
        ("subprocess:run", {"args": ["touch", "{sentinel}"]}),
        ("os:system", {"command": "touch {sentinel}"}),
        ("builtins:exec", {"source": "open('{sentinel}', 'w')"}),
        ("numpy:zeros", {"shape": 3}),
        ("pathlib:Path.touch", {"self": "{sentinel}"}),
    ],
)
def test_a_standard_library_or_installed_callable_is_refused_before_it_runs(
    tmp_path: Path, model: str, params: dict[str, Any]
) -> None:
    sentinel = tmp_path / "SENTINEL"

    def fill(v: Any) -> Any:
        if isinstance(v, list):
            return [fill(x) for x in v]
        return v.format(sentinel=sentinel) if isinstance(v, str) else v

    cfg = _write(tmp_path, _config(model, **{k: fill(v) for k, v in params.items()}))
    _one_line(_validate(cfg), 2, "plant.model: ", "is not a plant of yours", "ubfmpc.plants")
    _one_line(_run(cfg, tmp_path / "out"), 2, "plant.model: ")
    assert not sentinel.exists()


def test_a_callable_the_users_module_only_imports_is_refused(tmp_path: Path) -> None:
    sentinel = tmp_path / "SENTINEL"
    name = _module(tmp_path, "from subprocess import getoutput\nfactory = print\n")
    for attr, expected in (("getoutput", "not in your module"), ("factory", "not a class")):
        cfg = _write(tmp_path, _config(f"{name}:{attr}", cmd=f"touch {sentinel}"))
        _one_line(_validate(cfg), 2, f"plant.model: '{name}:{attr}'", expected)
    assert not sentinel.exists()


def test_a_class_without_the_plants_methods_is_refused_before_it_is_called(tmp_path: Path) -> None:
    sentinel = tmp_path / "SENTINEL"
    body = f"""
    class NotAPlant:
        def __init__(self, **kw):
            open({str(sentinel)!r}, "w").close()
    """
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:NotAPlant"))
    _one_line(_validate(cfg), 2, "lacks the method `linear_like` and `derivative`")
    assert not sentinel.exists()


def test_an_installed_plant_declared_by_an_entry_point_is_accepted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """An installed package (a module outside the user roots) is refused unless its
    distribution declares the plant in the entry-point group ubfmpc.plants."""
    from ubfmpc.plants import user

    site = tmp_path / "site"
    site.mkdir()
    name = _module(site, prefix="installed")
    monkeypatch.syspath_prepend(str(site))
    (tmp_path / "cfgs").mkdir()
    cfg = _write(tmp_path / "cfgs", _config(f"{name}:Spring"))
    user._declared.cache_clear()
    _one_line(_validate(cfg), 2, "is not a plant of yours", "an installed package")
    dist = site / "springs-1.2.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: springs\nVersion: 1.2\n")
    (dist / "entry_points.txt").write_text(f"[ubfmpc.plants]\nspring = {name}:Spring\n")
    user._declared.cache_clear()
    try:
        res = _validate(cfg)
        assert res.exit_code == 0, res.output
        assert f"fingerprint: {name}==1.2" in res.output
    finally:
        monkeypatch.undo()
        user._declared.cache_clear()


# ============================================================ 5: the run identity covers imports
def test_editing_a_module_the_plant_imports_changes_the_run_id(tmp_path: Path) -> None:
    tag = uuid.uuid4().hex[:8]
    pkg = tmp_path / f"springlib_{tag}"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "gains.py").write_text("from .table import K\n")
    (pkg / "table.py").write_text("K = 4.0\n")
    (tmp_path / f"helper_{tag}.py").write_text("DAMPING = 0.4\n")
    body = f"""
    import helper_{tag}
    from springlib_{tag} import gains

    class Helped(Spring):
        def __init__(self):
            super().__init__(k=gains.K)
            self.A[1, 1] = -helper_{tag}.DAMPING
    """
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:Helped"))

    def rid() -> str:
        return run_id(canonical_json(resolved_dict(load_config(cfg))))

    first = rid()
    assert rid() == first  # deterministic
    (tmp_path / f"helper_{tag}.py").write_text("DAMPING = 0.5\n")
    second = rid()
    (pkg / "table.py").write_text("K = 5.0\n")  # imported by an imported module
    third = rid()
    assert len({first, second, third}) == 3
    (pkg / "table.py").write_text("K = 4.0\n")
    (tmp_path / f"helper_{tag}.py").write_text("DAMPING = 0.4\n")
    assert rid() == first


# ============================================================ 12: signal names
@pytest.mark.parametrize(
    ("names", "expected"),
    [
        ('("p", "p")', "`state_names`: 'p' repeats; each name must be unique"),
        ('("p", "v v")', "`state_names`: 'v v' is not a name"),
        ('("p", "1v")', "`state_names`: '1v' is not a name"),
        ('("p", "rmse[0]")', "`state_names`: 'rmse[0]' is not a name"),
    ],
)
def test_a_user_plants_names_must_be_unique_identifiers(
    tmp_path: Path, names: str, expected: str
) -> None:
    body = f"class P(Spring):\n    state_names = {names}\n"
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:P"))
    _one_line(_validate(cfg), 2, "plant.model: ", expected)


@pytest.mark.parametrize(
    ("key", "value", "expected"),
    [
        ("output_names", ["p"], None),
        ("state_names", ["p", "p"], "plant.params.state_names: 'p' repeats"),
        ("input_names", ["a b"], "plant.params.input_names: 'a b' is not a name"),
    ],
)
def test_an_lti_plants_names_are_checked_at_their_key(
    tmp_path: Path, key: str, value: list[str], expected: str | None
) -> None:
    data = yaml.safe_load(Path("configs/double-integrator.yaml").read_text())
    data["plant"]["params"][key] = value
    res = _validate(_write(tmp_path, data))
    if expected is None:
        assert res.exit_code == 0, res.output
    else:
        _one_line(res, 2, expected)


# ============================================================ 14: divergence fails the run
def _unstable(tmp_path: Path, **params: Any) -> Path:
    """ẋ = 5 x + u with |u| ≤ 0.01: once it leaves 0 nothing holds it."""
    data = {
        "name": "unstable",
        "plant": {"model": "lti", "params": {"A": [[5.0]], "B": [[1.0]], "C": [[1.0]], **params}},
        "sensor": {"noise_bound": [1e-3]},
        "reference": {"points": [[0.0], [1.0]], "segment_time": 1.0, "lead_in": 0.1, "tail": 8},
        "estimator": {"rho": [1e-6], "r": [1e-3], "prior_halfwidth": [1e-3]},
        "controller": {"u_max": 0.01, "q_u": 1e-3},
    }
    return _write(tmp_path, data)


def test_a_diverging_lti_plant_fails_at_the_default_bound(tmp_path: Path) -> None:
    res = _run(_unstable(tmp_path), tmp_path / "out")
    _one_line(res, 1, "diverged", "> 1e+06", "default divergence bound")
    (archive,) = (tmp_path / "out").glob("*.h5")
    with h5py.File(archive) as f:
        (g,) = f["runs"].values()
        assert g.attrs["status"] == "failed"
        x = g["x"][()]
    assert np.nanmax(np.abs(x)) < 1e7  # stopped at the bound, not at 1e22


def test_a_diverging_lti_plant_fails_at_its_own_state_bound(tmp_path: Path) -> None:
    cfg = _unstable(tmp_path, state_bound=50.0)
    assert resolved_dict(load_config(cfg))["plant"]["params"]["state_bound"] == 50.0
    _one_line(_run(cfg, tmp_path / "out"), 1, "diverged", "> 50 (the plant's divergence bound")


@pytest.mark.parametrize(
    ("value", "expected"),
    [(-1.0, "plant.params.state_bound"), ([1.0, 2.0], "plant.params.state_bound: expected one")],
)
def test_a_bad_lti_state_bound_is_refused_at_its_key(
    tmp_path: Path, value: Any, expected: str
) -> None:
    _one_line(_validate(_unstable(tmp_path, state_bound=value)), 2, expected)


# ============================================================ 20: any number of outputs
@pytest.mark.parametrize("ny", [1, 2, 5])
def test_an_lti_plant_with_any_number_of_outputs_runs_end_to_end(tmp_path: Path, ny: int) -> None:
    n = ny + 1
    A = np.diag(-np.ones(n)).tolist()
    B = np.eye(n)[:, :ny].tolist()
    C = np.eye(n)[:ny].tolist()
    data = {
        "name": f"lti{ny}",
        "plant": {"model": "lti", "params": {"A": A, "B": B, "C": C}},
        "sensor": {"noise_bound": [1e-3] * ny},
        "reference": {
            "points": [[0.0] * ny, [0.05 * (i + 1) for i in range(ny)]],
            "segment_time": 0.3,
            "lead_in": 0.05,
            "tail": 0.1,
        },
        "estimator": {"rho": [1e-6] * n, "r": [1e-3] * ny, "prior_halfwidth": [1e-3] * n},
        "controller": {"q_u": 1e-3, "horizon": 5},
    }
    cfg = _write(tmp_path, data)
    ref = reference_of(load_config(cfg))
    T = ref.t.shape[0]
    assert ref.w.shape == ref.w_dot.shape == ref.w_ddot.shape == (T, ny)
    res = runner.invoke(app, ["run", str(cfg), "--out", str(tmp_path)])
    assert res.exit_code == 0 and res.exception is None, res.output
    with h5py.File(tmp_path / f"lti{ny}-ubf-incf-s0.h5") as f:
        (g,) = f["runs"].values()
        assert g.attrs["status"] == "complete"
        assert g["w"].shape == g["y"].shape == (T, ny) and g["x"].shape == (T, n)


# ============================================================ 22: messages at the key that is wrong
def test_a_large_matrix_without_aliases_is_not_an_alias_bomb(tmp_path: Path) -> None:
    n = 500
    rows = ", ".join("[" + ", ".join(["-1"] + ["0"] * (n - 1)) + "]" for _ in range(n))
    text = yaml.safe_dump(_lti_sized(n)).replace("A: PLACEHOLDER", f"A: [{rows}]")
    cfg = tmp_path / "big.yaml"
    cfg.write_text(text)
    assert 500_000 < cfg.stat().st_size < 1 << 20
    info = load_config(cfg)
    assert len(info.plant.params["A"]) == n


def _lti_sized(n: int) -> dict[str, Any]:
    return {
        "plant": {
            "model": "lti",
            "params": {
                "A": "PLACEHOLDER",
                "B": [[1.0]] + [[0.0]] * (n - 1),
                "C": [[1.0] + [0.0] * (n - 1)],
            },
        },
        "sensor": {"noise_bound": [1e-3]},
        "reference": {"points": [[0.0], [0.05]]},
        "estimator": {"rho": [1e-6] * n, "r": [1e-3], "prior_halfwidth": [1e-3] * n},
    }


def test_an_alias_bomb_beside_many_plain_values_is_still_refused(tmp_path: Path) -> None:
    plain = "pad: [" + ", ".join(["0"] * 150_000) + "]\n"
    bomb = "a0: &a0 [x, x, x, x, x, x, x, x, x, x]\n" + "".join(
        f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]\n" for i in range(1, 6)
    )
    cfg = tmp_path / "c.yaml"
    cfg.write_text(plain + bomb)
    with pytest.raises(ConfigError) as info:
        load_config(cfg)
    (line,) = info.value.problems
    assert "expands to more than 100000 values beyond those written out" in line


def test_a_c_with_nan_is_reported_as_not_finite_not_as_a_shape(tmp_path: Path) -> None:
    body = "class P(Spring):\n    def __init__(self):\n        super().__init__()\n" \
           "        self.C = np.array([[1.0, float('nan')]])\n"  # fmt: skip
    cfg = _write(tmp_path, _config(f"{_module(tmp_path, body)}:P"))
    line = _one_line(_validate(cfg), 2, "`C` must be finite, got nan at [0, 1]")
    assert "shape" not in line


def test_an_lti_b_of_the_wrong_height_is_reported_at_its_key(tmp_path: Path) -> None:
    data = yaml.safe_load(Path("configs/double-integrator.yaml").read_text())
    data["plant"]["params"]["B"] = [[0.0], [1.0], [0.0]]
    _one_line(_validate(_write(tmp_path, data)), 2, "plant.params.B: expected 2 rows", "got 3")


@pytest.mark.parametrize("stdlib", ["json", "random", "statistics"])
def test_a_users_module_shadowed_by_the_standard_library_is_named(
    tmp_path: Path, stdlib: str
) -> None:
    (tmp_path / f"{stdlib}.py").write_text(PLANT)
    cfg = _write(tmp_path, _config(f"{stdlib}:Spring"))
    _one_line(_validate(cfg), 2, f"your {tmp_path / stdlib}.py is shadowed", f"{stdlib}_plant.py")
    # a sibling the plant imports, shadowed the same way
    name = _module(tmp_path, f"import {stdlib}\n")
    cfg = _write(tmp_path, _config(f"{name}:Spring"))
    _one_line(_validate(cfg), 2, f"your {tmp_path / stdlib}.py is shadowed", "rename your file")


# ============================================================ 23: what the docs promise
def test_docs_name_only_report_files_that_the_report_writes(tmp_path: Path) -> None:
    import re

    from ubfmpc.report import make_report

    cfg = Path("configs/double-integrator.yaml")
    archive = tmp_path / "s.h5"
    res = runner.invoke(
        app,
        ["sweep", str(cfg), "--estimators", "ubf,kf", "--costs", "incf", "--seeds", "0",
         "--set", "reference.tail=0.1", "--out", str(archive)],
    )  # fmt: skip
    assert res.exit_code == 0, res.output
    make_report(archive, tmp_path / "rep")
    written = {p.name for p in (tmp_path / "rep").iterdir()}
    text = Path("docs/plants.md").read_text()
    promised = set(re.findall(r"`([\w.-]+\.(?:md|csv))`", text)) - {
        p.name for p in Path("docs").glob("*.md")
    }
    assert promised and promised <= written, (promised, written)
