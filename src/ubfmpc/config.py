"""Experiment configuration: the YAML schema (docs/configuration.md) as frozen pydantic models.

This is the only module that imports pydantic and yaml. ``load_config`` turns a YAML file and
``--set key.path=value`` overrides into a validated :class:`Config`; ``build_plant`` and the
``*_settings`` functions convert it once into the numeric objects the closed loop takes.

The plant comes first: ``plant.model`` names it, its own schema validates ``plant.params``
(:data:`PLANT_PARAMS`; a user plant's factory validates its own), its ``defaults`` fill the
plant-sized keys (:data:`SIZED_KEYS`) left out, and every length is checked against its n, nu
and ny.

Every problem is reported as one line naming the file, the key path, what was expected and what
was found, collected in a :class:`ConfigError`.
"""

from __future__ import annotations

import copy
import dataclasses
import difflib
import functools
import math
import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    StrictBool,
    StrictInt,
    StrictStr,
    ValidationError,
    create_model,
    model_validator,
)

from .discretize import discretizer
from .estimators import ESTIMATORS, make_estimator
from .estimators.base import EstimatorSettings
from .loop import LoopSetup
from .mpc import Constraint, InputBox, MPCSettings, make_mpc, support_problem
from .options import option_types
from .plants import (
    LTI,
    PLANT_ERRORS,
    PlantInfo,
    add_search_path,
    describe,
    fingerprint,
    make_plant,
    shape_problems,
)
from .reference import Reference, build_reference


class ConfigError(ValueError):
    """One or more configuration problems; ``problems`` holds one line per problem."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


# --------------------------------------------------------------------------- field types
def _number(v: Any, positive: bool) -> float:
    """A finite number (not a boolean, not a quoted string: ``"1e-3"`` is text in YAML)."""
    if isinstance(v, bool) or not isinstance(v, int | float):
        shown = f"{v!r:.40}" if isinstance(v, str) else type(v).__name__
        raise ValueError(f"expected a number, got {shown}")
    x = float(v)
    if not math.isfinite(x):
        raise ValueError(f"expected a finite number, got {v!r}")
    if positive and x <= 0:
        raise ValueError(f"expected a positive number, got {v!r}")
    return x


def _vector(positive: bool = False, scalar: bool = False) -> Callable[[Any], Any]:
    """A before-validator: a non-empty list of finite numbers (or, with ``scalar``, one number).

    The length a key needs depends on the plant (n, nu or ny): :meth:`Config._fits_the_plant`
    checks it once the plant is known.
    """

    def check(v: Any) -> Any:
        if scalar and not isinstance(v, list | tuple):
            return _number(v, positive)
        if not isinstance(v, list | tuple) or not v:
            raise ValueError(f"expected a list of numbers, got {v!r:.80}")
        return [_number(x, positive) for x in v]

    return check


def _scalar(positive: bool) -> Callable[[Any], float]:
    return lambda v: _number(v, positive)


def _non_negative(v: Any) -> Any:
    """An after-validator: a number or a list of numbers, each ≥ 0."""
    values = v if isinstance(v, list) else [v]
    if any(x < 0 for x in values):
        raise ValueError(f"expected numbers ≥ 0, got {v}")
    return v


PosFloat = Annotated[float, BeforeValidator(_scalar(True))]
NonNegFloat = Annotated[float, BeforeValidator(_scalar(False)), Field(ge=0)]
Vec = Annotated[list[float], BeforeValidator(_vector())]
PosVec = Annotated[list[float], BeforeValidator(_vector(positive=True))]
NonNegVec = Annotated[list[float], BeforeValidator(_vector()), AfterValidator(_non_negative)]
Weight = Annotated[
    float | list[float], BeforeValidator(_vector(scalar=True)), AfterValidator(_non_negative)
]
# Q_u > 0: with N·nu inputs and only N·ny outputs, R₁ of eq. 27 is singular without it.
PosWeight = Annotated[float | list[float], BeforeValidator(_vector(positive=True, scalar=True))]
Matrix = Annotated[list[Vec], Field(min_length=1)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


# --------------------------------------------------------------------------- plants' params
class RobotParams(_Model):
    """``plant.params`` of ``model: pkm4rrr``, the paper's 4-RRR robot (docs/robot.md §8)."""

    b: PosFloat = Field(0.30, description="half side of the square frame [m]")
    r_p: PosFloat = Field(0.10, description="radius of the platform joint circle [m]")
    l1: PosFloat = Field(0.25, description="driven link length [m]")
    l2: PosFloat = Field(0.25, description="passive link length [m]")
    m1: PosFloat = Field(0.5, description="driven link mass [kg]")
    m2: PosFloat = Field(0.4, description="passive link mass [kg]")
    mp: PosFloat = Field(2.0, description="platform and tool mass [kg]")
    J_m: NonNegFloat = Field(1.0e-5, description="drive rotor inertia [kg m^2]")
    N_g: PosFloat = Field(10.0, description="gear ratio [-]")
    b_v: NonNegFloat = Field(0.0, description="viscous drive friction [N m s/rad]")


class LTIParams(_Model):
    """``plant.params`` of ``model: lti``: ẋ = A x + B u, y = C x (continuous time)."""

    A: Matrix = Field(description="state matrix A (n × n) [1/s], a list of rows")
    B: Matrix = Field(description="input matrix B (n × nu), a list of rows")
    C: Matrix = Field(description="output matrix C (ny × n), a list of rows")
    state_names: list[str] | None = Field(None, description="n state names (default x1 …)")
    input_names: list[str] | None = Field(None, description="nu input names (default u1 …)")
    output_names: list[str] | None = Field(None, description="ny output names (default y1 …)")
    state_units: list[str] | None = Field(None, description="n state units (default none)")
    input_units: list[str] | None = Field(None, description="nu input units (default none)")
    output_units: list[str] | None = Field(None, description="ny output units (default none)")
    # null is left out of the resolved config: the run ids of configs without it stay as they were
    state_bound: PosWeight | None = Field(
        None,
        exclude_if=lambda v: v is None,
        description="|x_i| beyond which the run stops as diverged, one number or n (default: "
        "10^6 × the largest |value| of the reference and x0, at least 1)",
    )

    @model_validator(mode="after")
    def _builds(self) -> LTIParams:
        """The sizes agree (B has n rows, C n columns, n/nu/ny names and units): the plant's own
        checks, each reported at its key (``B: expected 2 rows …``)."""
        LTI(**self.model_dump())
        return self


#: The schema of ``plant.params`` for each built-in plant; a user plant's params go to its
#: factory as keywords, which validates them itself.
PLANT_PARAMS: dict[str, type[_Model]] = {"pkm4rrr": RobotParams, "lti": LTIParams}

#: Config keys whose length depends on the plant and that a plant may give defaults for
#: (its ``defaults``); without one they must be in the config. Key → the size it needs.
SIZED_KEYS: dict[str, str] = {
    "plant.x0": "n",
    "sensor.noise_bound": "ny",
    "reference.points": "ny",
    "estimator.rho": "n",
    "estimator.r": "ny",
    "estimator.prior_halfwidth": "n",
}


# --------------------------------------------------------------------------- schema
class Integrator(_Model):
    method: Literal["rk4", "discrete"] = Field(
        "rk4",
        description="rk4: RK4 of the nonlinear model (eq. 29); discrete: the model's own "
        "discretised linear-like model at the true state (no model mismatch)",
    )
    substeps: StrictInt = Field(10, ge=1, description="RK4 sub-steps per sampling period [-]")


class Plant(_Model):
    model: str = Field(
        "pkm4rrr",
        min_length=1,
        description="the plant: pkm4rrr (the paper's robot), lti (a linear system), or "
        "module:attr (a class or factory of your own, called with params as keywords)",
    )
    params: dict[str, Any] = Field(
        default_factory=dict, description="the plant's own parameters, validated by its schema"
    )
    x0: Vec | None = Field(
        None, description="initial state (n values; default: the plant's, else zeros)"
    )
    integrator: Integrator = Field(default_factory=Integrator)
    process_noise: PosVec | None = Field(
        None, description="bound of uniform noise added to the true state each step (n), or null"
    )
    fingerprint: str | None = Field(
        None,
        description="set by ubfmpc, not by you: what identifies a module:attr plant's code "
        "(module and a hash of its source and of the modules of yours it imports), so the run "
        "identity changes with the code",
    )


class Sensor(_Model):
    noise_bound: NonNegVec | None = Field(
        None,
        description="bound of the simulated uniform measurement noise (ny values; 0: none)",
    )


class ReferenceSpec(_Model):
    points: Annotated[list[Vec], Field(min_length=2)] | None = Field(
        None, description="turning points in output space (ny values each), the first is the start"
    )
    segment_time: PosFloat = Field(2.0, description="rest-to-rest quintic per segment [s]")
    dwell: NonNegFloat = Field(0.2, description="rest at each turning point [s]")
    lead_in: NonNegFloat = Field(0.5, description="rest before the first segment [s]")
    tail: NonNegFloat = Field(0.5, description="rest after the last point [s]")
    stop_at: StrictInt | None = Field(
        None, ge=1, description="Exp. II: index of the turning point to stop and hold at, or null"
    )
    hold: NonNegFloat = Field(4.0, description="Exp. II: time held at the stop point [s]")

    @model_validator(mode="after")
    def _stop_in_range(self) -> ReferenceSpec:
        points = self.points
        if self.stop_at is not None and points is not None and self.stop_at >= len(points):
            raise ValueError(
                f"stop_at: expected a turning-point index 1…{len(points) - 1}, got {self.stop_at}"
            )
        return self


class Model(_Model):
    discretization: Literal["zoh", "euler"] = Field(
        "zoh", description="discretisation of the linear-like model (paper eq. 30)"
    )


def options_section(cls: type) -> type[BaseModel]:
    """The config section of an options class (:mod:`ubfmpc.options`): each field with its
    type, default, description (``doc``) and bound (``ge``); integers and booleans strict."""
    strict: dict[Any, Any] = {int: StrictInt, bool: StrictBool}
    fields: dict[str, Any] = {
        name: (
            strict.get(kind, kind),
            Field(f.default, description=f.metadata.get("doc"), ge=f.metadata.get("ge")),
        )
        for f, (name, kind) in zip(dataclasses.fields(cls), option_types(cls).items(), strict=True)
    }
    return create_model(f"{cls.__name__}Section", __base__=_Model, **fields)


#: ``estimator.<kind>``: the section of each registered estimator that has options of its own.
ESTIMATOR_SECTIONS = {
    kind: options_section(cls.Options)
    for kind, cls in ESTIMATORS.items()
    if dataclasses.fields(cls.Options)
}


class _EstimatorCommon(_Model):
    kind: Literal[tuple(ESTIMATORS)] = Field(  # type: ignore[valid-type]
        "ubf", description=f"state estimator: {', '.join(ESTIMATORS)}"
    )
    rho: PosVec | None = Field(None, description="state disturbance bound rho (eq. 1), n values")
    r: PosVec | None = Field(None, description="measurement noise bound r (eq. 1), ny values")
    prior_halfwidth: PosVec | None = Field(
        None, description="half-widths of the prior box around its centre (n values)"
    )
    prior_center: Vec | None = Field(
        None, description="centre of the prior box (n values); null: the true x0, plant.x0"
    )


if TYPE_CHECKING:
    Estimator = _EstimatorCommon
else:  # the common keys and one section per estimator with options, from the registry
    Estimator = create_model(
        "Estimator",
        __base__=_EstimatorCommon,
        **{k: (m, Field(default_factory=m)) for k, m in ESTIMATOR_SECTIONS.items()},
    )


class Controller(_Model):
    horizon: StrictInt = Field(10, ge=1, description="N, prediction = control horizon [steps]")
    cost: Literal["stcf", "incf"] = Field(
        "incf", description="stcf: standard cost; incf: also penalises output increments"
    )
    q_yw: Weight = Field(1.0, description="Q_yw, scalar (x I) or diagonal (ny), inside the norm")
    q_dy: Weight = Field(3.0, description="Q_dy, InCF only (StCF means 0), inside the norm")
    q_u: PosWeight = Field(
        1.0e-2, description="Q_u > 0, scalar (x I) or diagonal (nu), inside the norm"
    )
    u_max: PosWeight | None = Field(
        None, description="optional input bound |u| <= u_max, scalar or nu values"
    )
    solver: Literal["auto", "qr", "riccati"] = Field(
        "auto",
        description="qr: the paper's condensed QR (eq. 24-28); riccati: square-root Riccati, "
        "linear in N, no u_max; auto: riccati above N = 10 without u_max, else qr",
    )

    def constraints(self) -> tuple[Constraint, ...]:
        """The constraint values of this section (``u_max``: a symmetric input box)."""
        return () if self.u_max is None else (InputBox.symmetric(self.u_max),)

    @model_validator(mode="after")
    def _solver_supports_constraints(self) -> Controller:
        problem = support_problem(self.solver, self.constraints())
        if problem is not None:
            raise ValueError(f"solver: {problem}")
        return self


def _get(data: dict[str, Any], key: str) -> Any:
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, dict):
            return None
        node = node.get(part)
    return node


def _put(data: dict[str, Any], key: str, value: Any) -> None:
    *parents, last = key.split(".")
    node = data
    for part in parents:
        child = node.get(part)
        if child is None:
            child = node[part] = {}
        elif not isinstance(child, dict):
            return  # a malformed section: field validation reports it
        node = child
    node[last] = value


def _resolve_plant(data: dict[str, Any]) -> dict[str, Any]:
    """Before validation: the plant's params validated by its schema, its defaults filled in
    for the plant-sized keys, and the fingerprint of a user plant's code.

    Problems become a ValueError with one ``key: message`` line each.
    """
    data = copy.deepcopy(data)
    plant_data = data.get("plant")
    if plant_data is None:
        plant_data = data["plant"] = {}
    if not isinstance(plant_data, dict):
        return data  # field validation says what `plant` should be
    model = plant_data.get("model", "pkm4rrr")
    if not isinstance(model, str) or not model:
        return data
    params = plant_data.get("params") or {}
    if not isinstance(params, dict):
        raise ValueError(
            f"plant.params: expected a mapping of the plant's parameters, got {params!r:.80}"
        )
    schema = PLANT_PARAMS.get(model)
    if schema is not None:
        try:
            params = schema.model_validate(params).model_dump(mode="json")
        except ValidationError as exc:
            raise ValueError("\n".join(_error_lines(exc, "plant.params"))) from None
        plant_data["params"] = params
    try:
        plant, info = make_plant(model, params)
        plant_data["fingerprint"] = fingerprint(model)
    except ValueError as exc:
        raise ValueError(f"plant.model: {exc}") from None
    defaults: dict[str, Any] = dict(getattr(plant, "defaults", None) or {})
    defaults.setdefault("plant.x0", [0.0] * info.n)
    missing = []
    for key, size in SIZED_KEYS.items():
        if _get(data, key) is not None:
            continue
        if key in defaults:
            _put(data, key, copy.deepcopy(defaults[key]))
        else:
            each = " each" if key == "reference.points" else ""
            missing.append(
                f"{key}: required for plant {model!r} (it has no default): "
                f"{getattr(info, size)} values{each} ({size})"
            )
    if missing:
        raise ValueError("\n".join(missing))
    return data


class Config(_Model):
    name: StrictStr = Field(
        "exp1",
        pattern=r"^[A-Za-z0-9][A-Za-z0-9._-]{0,63}$",
        description="experiment name (archive file names): 1–64 letters, digits, '.', '_', '-'",
    )
    seed: StrictInt = Field(
        0, ge=0, le=2**63 - 1, description="seed of the run's random generator (0 … 2⁶³−1)"
    )
    sampling_period: PosFloat = Field(0.01, description="Ts [s]")
    plant: Plant = Field(default_factory=Plant)
    sensor: Sensor = Field(default_factory=Sensor)
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    model: Model = Field(default_factory=Model)
    estimator: Estimator = Field(default_factory=Estimator)
    controller: Controller = Field(default_factory=Controller)

    @model_validator(mode="before")
    @classmethod
    def _plant_first(cls, data: Any) -> Any:
        return _resolve_plant(data) if isinstance(data, dict) else data

    @model_validator(mode="after")
    def _fits_the_plant(self) -> Config:
        """Every plant-sized key has the plant's size; the turning points, the segments between
        them and x0 lie in the plant's domain (its ``check_output`` and ``check``)."""
        plant, info = build_plant(self)
        sizes = {"n": info.n, "nu": info.nu, "ny": info.ny}
        problems: list[str] = []

        def need(key: str, value: Any, size: str, scalar: bool = False) -> None:
            if value is None or (scalar and not isinstance(value, list)):
                return
            if len(value) != sizes[size]:
                what = f"one number or {sizes[size]} values" if scalar else f"{sizes[size]} values"
                problems.append(f"{key}: expected {what}, got {len(value)}")

        need("plant.x0", self.plant.x0, "n")
        need("plant.process_noise", self.plant.process_noise, "n")
        need("sensor.noise_bound", self.sensor.noise_bound, "ny")
        need("estimator.rho", self.estimator.rho, "n")
        need("estimator.r", self.estimator.r, "ny")
        need("estimator.prior_halfwidth", self.estimator.prior_halfwidth, "n")
        need("estimator.prior_center", self.estimator.prior_center, "n")
        for i, point in enumerate(self.reference.points or []):
            need(f"reference.points[{i}]", point, "ny")
        c = self.controller
        need("controller.q_yw", c.q_yw, "ny", scalar=True)
        need("controller.q_dy", c.q_dy, "ny", scalar=True)
        need("controller.q_u", c.q_u, "nu", scalar=True)
        need("controller.u_max", c.u_max, "nu", scalar=True)
        if not problems:
            problems = _domain_problems(plant, self)
        if problems:
            raise ValueError("\n".join(problems))
        return self


def _domain_problems(plant: Any, cfg: Config) -> list[str]:
    """Turning points, the straight segments between them (19 inner points each) and x0
    checked by the plant's ``check_output`` and ``check`` hooks (the robot's workspace), and
    the shapes ``linear_like`` and ``derivative`` return at x0.

    A hook that raises ``ValueError`` refuses the point; anything else it raises (or a
    ``sys.exit`` in it) is the plant's own failure, reported once at ``plant.model``."""
    problems: list[str] = []
    check_output = getattr(plant, "check_output", None)
    pts = np.asarray(cfg.reference.points, dtype=float)
    x0 = np.asarray(cfg.plant.x0, dtype=float)
    hook = "check_output on reference.points"
    try:
        if check_output is not None:
            for i, point in enumerate(pts):
                try:
                    check_output(point)
                except ValueError as exc:
                    problems.append(f"reference.points[{i}]: expected a reachable point, {exc}")
            if not problems:
                problems += _segment_problems(check_output, pts)
        check = getattr(plant, "check", None)
        hook = "check at plant.x0"
        if check is not None:
            try:
                check(x0)
            except ValueError as exc:
                problems.append(f"plant.x0: expected a state in the plant's domain, {exc}")
        hook = "its dynamics at plant.x0"
        if not problems:  # the dynamics at x0 return what the contract says
            problems += [f"plant.model: {p}" for p in shape_problems(plant, x0)]
    except PLANT_ERRORS as exc:  # the user's hooks or dynamics failed
        problems.append(f"plant.model: the plant's {hook} failed: {describe(exc)}")
    return problems


def _segment_problems(check_output: Callable[[np.ndarray], Any], pts: np.ndarray) -> list[str]:
    """The first point of each segment between turning points that ``check_output`` refuses."""
    problems = []
    for i in range(len(pts) - 1):
        for s in np.linspace(0.0, 1.0, 21)[1:-1]:
            try:
                check_output(pts[i] + s * (pts[i + 1] - pts[i]))
            except ValueError as exc:
                problems.append(
                    f"reference.points: the segment from point {i} to {i + 1} "
                    f"leaves the plant's domain: {exc}"
                )
                break
    return problems


# --------------------------------------------------------------------------- YAML
#: Largest config or sweep file read [bytes]; larger is refused before parsing.
MAX_FILE_BYTES = 1 << 20
#: Largest number of values YAML aliases may add to a document by expanding (the values written
#: out are bounded by :data:`MAX_FILE_BYTES`).
MAX_NODES = 100_000
#: Deepest nesting of a YAML document.
MAX_DEPTH = 64

#: YAML 1.2 floats that YAML 1.1 (PyYAML) reads as strings: ``1e-3``, ``1E+5``, ``.5e2``.
_FLOAT_12 = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 exponent floats, duplicate keys refused, and a bound
    on the expanded size and depth of the document (an alias bomb of a few hundred bytes
    otherwise expands to gigabytes)."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict[Any, Any]:
        seen: dict[Any, yaml.Node] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if isinstance(key, list | dict):
                continue  # unhashable: the base class says so
            if key in seen:
                first = seen[key].start_mark.line + 1
                raise yaml.constructor.ConstructorError(
                    None, None,
                    f"duplicate key {str(key)[:40]!r} (first at line {first}, again at line "
                    f"{key_node.start_mark.line + 1}); keep one",
                    key_node.start_mark,
                )  # fmt: skip
            seen[key] = key_node
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_12, list("-+0123456789."))


def _expanded(node: yaml.Node) -> tuple[int, int]:
    """(nodes, depth) of ``node`` with every alias expanded, without expanding it; a
    :class:`ConfigError` when the aliases add more than :data:`MAX_NODES` nodes to those
    written out (an alias bomb), or it is nested deeper than :data:`MAX_DEPTH`."""
    memo: dict[int, tuple[int, int]] = {}

    def walk(n: yaml.Node, depth: int) -> tuple[int, int]:
        if depth > MAX_DEPTH:
            raise ConfigError([f"nested deeper than {MAX_DEPTH} levels; a config is flat"])
        if id(n) in memo:
            return memo[id(n)]
        if isinstance(n, yaml.MappingNode):
            children = [c for pair in n.value for c in pair]
        elif isinstance(n, yaml.SequenceNode):
            children = list(n.value)
        else:
            children = []
        size, deepest = 1, 1
        for c in children:
            cs, cd = walk(c, depth + 1)
            size, deepest = size + cs, max(deepest, cd + 1)
            if size > MAX_NODES + len(memo) + 1:  # beyond the nodes written out so far
                raise ConfigError(
                    [f"expands to more than {MAX_NODES} values beyond those written out "
                     "(YAML aliases: an alias bomb?); write the values out"]
                )  # fmt: skip
        memo[id(n)] = (size, deepest)
        return memo[id(n)]

    return walk(node, 0)


def parse_yaml(text: str) -> Any:
    """YAML text → Python values, bounded (:data:`MAX_NODES`, :data:`MAX_DEPTH`), duplicate
    keys refused, exponent floats read as floats (YAML 1.2). Raises ``yaml.YAMLError`` or
    :class:`ConfigError` (a bound)."""
    loader = _Loader(text)
    try:
        node = loader.get_single_node()
        if node is None:
            return None
        _expanded(node)
        return loader.construct_document(node)
    except RecursionError:
        raise ConfigError([f"nested deeper than {MAX_DEPTH} levels; a config is flat"]) from None
    finally:
        loader.dispose()


# --------------------------------------------------------------------------- loading
_UNION_TAG = re.compile(r"^(function-[\w-]+\[.*\]|list\[.*\]|float|int|str|none)$")


def _format_loc(loc: Sequence[int | str]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        elif _UNION_TAG.match(part):
            continue  # pydantic's names for union members and validators, not keys
        else:
            out += f".{part}" if out else part
    return out


def _error_lines(exc: ValidationError, prefix: str = "") -> list[str]:
    """One ``key: message (found …)`` line per problem of ``exc``; keys below ``prefix``."""
    lines = []
    for err in exc.errors():
        msg = str(err["msg"]).removeprefix("Value error, ")
        loc = _format_loc(err["loc"])
        if prefix:
            loc = f"{prefix}.{loc}" if loc else prefix
        if err["type"] == "extra_forbidden":
            near = difflib.get_close_matches(loc, list(schema_order()), n=1, cutoff=0.7)
            hint = f"did you mean {near[0]}?" if near else "`ubfmpc validate` prints every key"
            msg = f"unknown key ({hint})"
        elif err["type"] == "missing":
            msg = "required key is missing"
        found = err.get("input")
        detail = ""
        if err["type"] not in ("extra_forbidden", "missing", "value_error") and not isinstance(
            found, dict
        ):
            detail = f" (found {found!r:.80})"
        # Cross-field checks name their own keys ("stop_at: …", "reference.points[2]: …"),
        # relative to the model they validate; one problem per line.
        for part in msg.split("\n"):
            key = re.match(r"^([A-Za-z_][\w.\[\]]*): ", part)
            where = loc
            if key:
                where = f"{loc}.{key.group(1)}" if loc else key.group(1)
                part = part[key.end() :]
            lines.append(f"{where + ': ' if where else ''}{part}{detail}")
    return lines


def _problems(exc: ValidationError, source: str) -> list[str]:
    return [f"{source}: {line}" for line in _error_lines(exc)]


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b.c=value"`` → (["a", "b", "c"], value parsed as YAML)."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([f"--set {item!r}: expected key.path=value, e.g. controller.horizon=20"])
    try:
        value = parse_yaml(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError([f"--set {item!r:.80}: the value is not valid YAML"]) from None
    except ConfigError as exc:
        raise ConfigError([f"--set {item!r:.80}: {p}" for p in exc.problems]) from None
    return key.strip().split("."), value


def override_item(key: str, value: Any) -> str:
    """``key=value`` as :func:`apply_overrides` reads it, the (plain) value as one-line YAML
    that reads back as exactly ``value`` (floats by their repr, NaN and ±inf as ``.nan``,
    ``.inf``)."""
    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 30)
    return f"{key}=" + text.removesuffix("\n").removesuffix("\n...").strip()


def merged(old: Any, new: Any) -> Any:
    """``new`` laid over ``old``: a mapping over a mapping merges key by key (recursively, as
    Hydra does: ``controller={horizon: 6}`` keeps the section's other keys); anything else —
    a list, a number, null — replaces ``old`` whole."""
    if not (isinstance(old, dict) and isinstance(new, dict)):
        return new
    return {**old, **{key: merged(old.get(key), value) for key, value in new.items()}}


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``--set key.path=value`` items to a (nested) dict; returns a new dict. A mapping
    value merges into the mapping it sets (:func:`merged`); other values replace."""
    data = copy.deepcopy(data)
    for item in overrides:
        path, value = parse_override(item)
        node: Any = data
        for i, part in enumerate(path):
            last = i == len(path) - 1
            where = ".".join(path[: i + 1])
            if isinstance(node, list):
                if not part.isdigit() or int(part) >= len(node):
                    raise ConfigError(
                        [f"--set {item!r}: {where}: expected a list index 0…{len(node) - 1}"]
                    )
                key: int | str = int(part)
            elif isinstance(node, dict):
                key = part
                if not last and node.get(part) is None:
                    node[part] = {}
            else:
                raise ConfigError([f"--set {item!r}: {where}: the parent key is a value"])
            if last:
                node[key] = merged(node.get(key) if isinstance(node, dict) else node[key], value)
            else:
                node = node[key]
    return data


def read_yaml(path: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file, with a :class:`ConfigError` for every failure."""
    if not path.is_file():
        what = "a directory, not a config file" if path.is_dir() else "no such config file"
        raise ConfigError([f"{path}: {what} (check the path)"])
    if path.stat().st_size > MAX_FILE_BYTES:
        raise ConfigError(
            [f"{path}: {path.stat().st_size} bytes, larger than a config can be "
             f"({MAX_FILE_BYTES // 1024} KiB); is it the right file?"]
        )  # fmt: skip
    try:
        text = path.read_text(encoding="utf-8")
        data = parse_yaml(text)
    except UnicodeDecodeError:
        raise ConfigError([f"{path}: not a text file; expected a YAML config"]) from None
    except ConfigError as exc:
        raise ConfigError([f"{path}: {p}" for p in exc.problems]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None)
        detail = f": {problem}" if problem and "duplicate key" in str(problem) else ""
        raise ConfigError([f"{path}: not valid YAML{where}{detail}"]) from None
    if data is None:
        raise ConfigError([f"{path}: the file is empty; expected a YAML mapping of config keys"])
    if not isinstance(data, dict):
        raise ConfigError(
            [f"{path}: expected a YAML mapping of config keys, got {type(data).__name__}"]
        )
    return data


def validate_config(
    data: dict[str, Any], source: str = "<config>", search_path: Sequence[str | Path] = ()
) -> Config:
    """Validate a config mapping; every problem becomes one line of a :class:`ConfigError`.

    ``search_path``: directories where a ``module:attr`` plant is looked for, besides the
    working directory (a config file's own directory)."""
    add_search_path(search_path)
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_problems(exc, source)) from None


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """YAML file + ``--set key.path=value`` overrides → validated :class:`Config`."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    source = f"{path}" + (" (with --set)" if overrides else "")
    return validate_config(data, source, [path.parent])


def resolved_dict(cfg: Config) -> dict[str, Any]:
    """The fully resolved config as plain data (what archives store and the run id hashes)."""
    return cfg.model_dump(mode="json")


def flatten(data: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted keys → leaf values (``{"controller.horizon": 10, …}``)."""
    out: dict[str, Any] = {}
    for k, v in data.items():
        if isinstance(v, Mapping):
            out.update(flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


@functools.cache
def schema_order() -> dict[str, int]:
    """Every dotted key of the default config → its place in the schema (the order of
    ``ubfmpc validate``), for listing keys as a reader expects them."""
    return {key: i for i, key in enumerate(flatten(resolved_dict(Config())))}


def varying_keys(
    configs: Sequence[Mapping[str, Any]], ignore: Sequence[str] = ()
) -> dict[str, list[Any]]:
    """The dotted keys whose values differ between ``configs`` (other than ``ignore``), each
    with its distinct values in order of first appearance; keys in schema order."""
    flat = [flatten(c) for c in configs]
    keys: list[str] = []
    for f in flat:
        keys += [k for k in f if k not in keys]
    out: dict[str, list[Any]] = {}
    for key in keys:
        if key in ignore:
            continue
        values: list[Any] = []
        for f in flat:
            v = f.get(key)
            if v not in values:
                values.append(v)
        if len(values) > 1:
            out[key] = values
    return out


def resolved_yaml(cfg: Config) -> str:
    """The fully resolved config as YAML, keys in schema order."""
    return yaml.safe_dump(resolved_dict(cfg), sort_keys=False, default_flow_style=None)


# --------------------------------------------------------------------------- numeric settings
def _diag(v: float | list[float], n: int) -> np.ndarray:
    return np.full(n, float(v)) if isinstance(v, int | float) else np.asarray(v, dtype=float)


def build_plant(cfg: Config) -> tuple[Any, PlantInfo]:
    """The config's plant object and its :class:`~ubfmpc.plants.PlantInfo` (names, units, C)."""
    return make_plant(cfg.plant.model, cfg.plant.params)


def estimator_settings(cfg: Config, C: np.ndarray | None = None) -> EstimatorSettings:
    """Estimator settings; the prior box is centred on ``estimator.prior_center``, by default
    the true initial state ``plant.x0``. ``C`` (ny, n) is the plant's (built when not given)."""
    est = cfg.estimator
    if C is None:
        C = build_plant(cfg)[1].C
    centre = np.asarray(cfg.plant.x0 if est.prior_center is None else est.prior_center, dtype=float)
    half = np.asarray(est.prior_halfwidth, dtype=float)
    return EstimatorSettings(
        rho=np.asarray(est.rho, dtype=float),
        r=np.asarray(est.r, dtype=float),
        prior_lo=centre - half,
        prior_hi=centre + half,
        C=np.array(C, dtype=float),
    )


def estimator_options(cfg: Config) -> Any:
    """The chosen estimator's own options (its ``Options``) from ``estimator.<kind>``."""
    cls = ESTIMATORS[cfg.estimator.kind].Options
    section = getattr(cfg.estimator, cfg.estimator.kind, None)
    return cls() if section is None else cls(**section.model_dump())


def mpc_settings(cfg: Config, ny: int | None = None, nu: int | None = None) -> MPCSettings:
    """MPC weights (diagonals, inside the norms); StCF sets Q_Δy = 0 (paper Sec. IV-B).

    ``ny``, ``nu``: the plant's sizes (taken from the plant when not given)."""
    if ny is None or nu is None:
        info = build_plant(cfg)[1]
        ny, nu = info.ny, info.nu
    c = cfg.controller
    q_dy = _diag(c.q_dy, ny) if c.cost == "incf" else np.zeros(ny)
    return MPCSettings(
        horizon=c.horizon,
        q_yw=_diag(c.q_yw, ny),
        q_dy=q_dy,
        q_u=_diag(c.q_u, nu),
        constraints=c.constraints(),
        solver=c.solver,
    )


def reference_of(cfg: Config) -> Reference:
    """The sampled reference trajectory of the config."""
    r = cfg.reference
    return build_reference(
        np.asarray(r.points, dtype=float),
        cfg.sampling_period,
        r.segment_time,
        r.dwell,
        r.lead_in,
        r.tail,
        r.stop_at,
        r.hold,
    )


def loop_setup(cfg: Config) -> LoopSetup:
    """The config as the numeric objects of the closed loop (the one place this happens)."""
    plant, info = build_plant(cfg)
    p = cfg.plant
    return LoopSetup(
        plant=plant,
        info=info,
        reference=reference_of(cfg),
        discretize=discretizer(cfg.model.discretization),
        mpc=make_mpc(mpc_settings(cfg, info.ny, info.nu), info.C, info.nu),
        estimator=make_estimator(
            cfg.estimator.kind, estimator_settings(cfg, info.C), estimator_options(cfg)
        ),
        Ts=cfg.sampling_period,
        x0=np.asarray(p.x0, dtype=float),
        noise_bound=np.asarray(cfg.sensor.noise_bound, dtype=float),
        process_noise=None if p.process_noise is None else np.asarray(p.process_noise),
        integrator=p.integrator.method,
        substeps=p.integrator.substeps,
        name=cfg.name,
        estimator_kind=cfg.estimator.kind,
        cost=cfg.controller.cost,
        seed=cfg.seed,
        config_yaml=resolved_yaml(cfg),
    )
