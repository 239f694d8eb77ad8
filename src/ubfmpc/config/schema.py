"""The configuration schema (docs/configuration.md) as frozen pydantic models, and what a config
builds once and hands on: its plant and its reference.

``load_config`` turns a YAML file and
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
import functools
import math
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Annotated, Any, Literal, cast

import numpy as np
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    PrivateAttr,
    StrictBool,
    StrictInt,
    StrictStr,
    ValidationError,
    create_model,
    model_validator,
)

from ..estimators import ESTIMATORS
from ..mpc import Constraint, InputBox, support_problem
from ..mpc.base import SOLVER_NAMES
from ..mpc.constraints import CONSTRAINT_TYPES, Soft, input_bounds
from ..mpc.tightening import ROBUST_MODES
from ..options import option_types
from ..plants import (
    LTI,
    PLANT_ERRORS,
    PlantInfo,
    describe,
    fingerprint,
    make_plant,
    shape_problems,
)
from ..reference import Reference, build_reference
from .errors import _error_lines
from .overrides import _get, _put, flatten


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
# Q_u > 0 for an input that Q_du does not weigh: with N·nu inputs and only N·ny outputs, R₁ of
# eq. 27 is singular without one of them (Config checks it against the plant).


PosWeight = Annotated[float | list[float], BeforeValidator(_vector(positive=True, scalar=True))]


Matrix = Annotated[list[Vec], Field(min_length=1)]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


class RobotParams(_Model):
    """``plant.params`` of ``model: pkm4rrr``: our 4-RRR robot (docs/robot.md §8)."""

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


class Integrator(_Model):
    method: Literal["rk4", "discrete"] = Field(
        "rk4",
        description="rk4: RK4 of the nonlinear model (eq. 29); discrete: x' = A_k x + B_k u "
        "with the very A_k, B_k the MPC and the estimator use (no model mismatch)",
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


def _open_side(value: Any, key: str, sign: int) -> float | list[float | None] | None:
    """A side of a constraint as the resolved config stores it: a number or a non-empty list of
    numbers, ``null`` where it is open. ``sign`` is the side's open end: −1 for a lower side
    (``-.inf`` or null open it), +1 for an upper side or ``max`` (``.inf`` or null)."""
    end = "-.inf" if sign < 0 else ".inf"

    def one(x: Any) -> float | None:
        if x is None:
            return None
        if isinstance(x, bool) or not isinstance(x, int | float) or math.isnan(x):
            shown = f"{x!r:.40}" if isinstance(x, str) else repr(x)
            raise ValueError(f"{key}: expected a number, {end} or null, got {shown}")
        if math.isinf(x):
            if x * sign > 0:
                return None
            raise ValueError(f"{key}: {x:g} bounds nothing; leave the side open with {end} or null")
        return float(x)

    if isinstance(value, list | tuple):
        if not value:
            raise ValueError(f"{key}: expected a number or a list of numbers, got []")
        return [one(x) for x in value]
    return one(value)


def _negated(side: float | list[float | None] | None) -> float | list[float | None] | None:
    """−side, an open side (null) staying open."""
    if isinstance(side, list):
        return [None if x is None else -x for x in side]
    return None if side is None else -side


Side = float | list[float | None] | None


class SoftSpec(_Model):
    weight: PosFloat = Field(
        description="ℓ1 weight of the slack s ≥ 0 of each row, added to the cost as weight·s"
    )
    quadratic: NonNegFloat = Field(0.0, description="weight of s² added to the cost (default 0)")


class ConstraintSpec(_Model):
    """One item of ``controller.constraints`` (docs/constraints.md)."""

    kind: Literal[tuple(CONSTRAINT_TYPES)] = Field(  # type: ignore[valid-type]
        description=f"what is bounded: {', '.join(CONSTRAINT_TYPES)}"
    )
    lower: Side = Field(None, description="lower side: a number or a list, null / -.inf: open")
    upper: Side = Field(None, description="upper side: a number or a list, null / .inf: open")
    max: Side = Field(
        None,
        exclude=True,
        description="symmetric bound, lower = -max and upper = max (stored as those)",
    )
    relative: StrictBool = Field(False, description="output only: bound C x - w (a corridor)")
    soft: SoftSpec | None = Field(None, description="hard when null; else its slack penalty")

    @model_validator(mode="before")
    @classmethod
    def _sides(cls, data: Any) -> Any:
        """``max`` resolved into ``lower`` and ``upper``; ``±.inf`` stored as null (open)."""
        if not isinstance(data, dict):
            return data
        data = dict(data)
        if "max" in data:
            if "lower" in data or "upper" in data:
                raise ValueError("max: give max (symmetric) or lower and upper, not both")
            side = data["max"] = _open_side(data["max"], "max", +1)
            if any(x is not None and x < 0 for x in (side if isinstance(side, list) else [side])):
                raise ValueError(f"max: expected numbers ≥ 0, got {side}")
            data["lower"], data["upper"] = _negated(side), side
        elif "lower" not in data and "upper" not in data:
            raise ValueError("expected a bound: lower, upper, or max (lower = -max, upper = max)")
        else:
            data["lower"] = _open_side(data.get("lower"), "lower", -1)
            data["upper"] = _open_side(data.get("upper"), "upper", +1)
        return data

    @model_validator(mode="after")
    def _relative_outputs_only(self) -> ConstraintSpec:
        if self.relative and self.kind != "output":
            raise ValueError(f"relative: only an output bound can be relative, not {self.kind}")
        return self

    def value(self) -> Constraint:
        """The constraint value (:mod:`ubfmpc.mpc.constraints`), open sides as ∓inf."""

        def side(v: Side, open_at: float) -> np.ndarray:
            items = v if isinstance(v, list) else [v]
            return np.array([open_at if x is None else x for x in items], dtype=float)

        soft = None if self.soft is None else Soft(self.soft.weight, self.soft.quadratic)
        extra = {"relative": self.relative} if self.kind == "output" else {}
        lower, upper = side(self.lower, -np.inf), side(self.upper, np.inf)
        return cast(Constraint, CONSTRAINT_TYPES[self.kind](lower, upper, soft, **extra))


#: The plant size each constraint kind's sides have.
CONSTRAINT_SIZES = {"input": "nu", "input_rate": "nu", "output": "ny", "state": "n"}


class Controller(_Model):
    horizon: StrictInt = Field(10, ge=1, description="N, prediction = control horizon [steps]")
    cost: Literal["stcf", "incf"] = Field(
        "incf", description="stcf: standard cost; incf: also penalises output increments"
    )
    q_yw: Weight = Field(1.0, description="Q_yw, scalar (x I) or diagonal (ny), inside the norm")
    q_dy: Weight = Field(3.0, description="Q_dy, InCF only (StCF means 0), inside the norm")
    q_u: Weight = Field(
        1.0e-2,
        description="Q_u, scalar (x I) or diagonal (nu), inside the norm; > 0 for each input "
        "that q_du does not weigh",
    )
    # 0 is eq. 13 as the paper has it: left out of the resolved config, existing run ids stay
    q_du: Weight = Field(
        0.0,
        exclude_if=lambda v: not any(v if isinstance(v, list) else [v]),
        description="Q_du, input-increment weight inside ||Q_du (u_k - u_{k-1})||^2, scalar or "
        "nu values (extension; removes the offset q_u leaves, docs/plants.md); 0: none",
    )
    u_max: PosWeight | None = Field(
        None, description="optional input bound |u| <= u_max, scalar or nu values"
    )
    # the empty list and null are left out of the resolved config: existing run ids stay
    constraints: list[ConstraintSpec] = Field(
        default_factory=list,
        exclude_if=lambda v: not v,
        description="constraints on every step of the horizon: input, input_rate, output or "
        "state, hard or soft (docs/constraints.md); empty: none",
    )
    u_prev: Vec | None = Field(
        None,
        exclude_if=lambda v: v is None,
        description="u_{-1}, the input taken as applied before the first step (nu values; "
        "null: zero), the first input_rate row's reference",
    )
    robust: Literal[ROBUST_MODES] = Field(  # type: ignore[valid-type]
        "none",
        exclude_if=lambda v: v == "none",
        description="tightening of output and state constraints by the estimate's set: none; "
        "estimate (its error set); tube (and the disturbances to come, rho) "
        "(docs/constraints.md)",
    )
    kf_sigma: PosFloat = Field(
        3.0,
        exclude_if=lambda v: v == 3.0,
        description="the Kalman filter's set for the tightening: kf_sigma times the square "
        "root of its covariance [-]",
    )
    solver: Literal[SOLVER_NAMES] = Field(  # type: ignore[valid-type]
        "auto",
        description="qr: the paper's condensed QR (eq. 24-28), constraints by DAQP; riccati: "
        "square-root Riccati, linear in N, constraints by an interior point; auto: riccati "
        "above N = 10 (with constraints above N = 20, or at any N for input boxes alone), "
        "else qr",
    )

    def constraint_values(self) -> tuple[Constraint, ...]:
        """The constraint values of this section (:mod:`ubfmpc.mpc.constraints`): those of
        ``constraints`` in their order, then ``u_max`` (a symmetric hard input box)."""
        boxed = () if self.u_max is None else (InputBox.symmetric(self.u_max),)
        return (*(c.value() for c in self.constraints), *boxed)

    @model_validator(mode="after")
    def _solver_supports_constraints(self) -> Controller:
        problem = support_problem(self.solver, self.constraint_values())
        if problem is not None:
            raise ValueError(f"solver: {problem}")
        tightened = any(c.kind in ("output", "state") for c in self.constraints)
        if self.robust != "none" and not tightened:
            raise ValueError(
                f"robust: {self.robust} tightens output and state constraints, and there is "
                "none; add one to controller.constraints, or set robust: none"
            )
        return self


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
            raise ValueError(
                "\n".join(_error_lines(exc, "plant.params", list(schema_order())))
            ) from None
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
    # what the config builds once and hands on (:func:`build_plant`, :func:`reference_of`)
    _plant: tuple[Any, PlantInfo] | None = PrivateAttr(default=None)
    _reference: Reference | None = PrivateAttr(default=None)

    def __eq__(self, other: object) -> bool:
        """Equal fields (what a config built and carries, its plant and reference, aside)."""
        if not isinstance(other, Config):
            return NotImplemented
        return self.__dict__ == other.__dict__

    __hash__ = _Model.__hash__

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
        need("controller.q_du", c.q_du, "nu", scalar=True)
        need("controller.u_max", c.u_max, "nu", scalar=True)
        need("controller.u_prev", c.u_prev, "nu")
        for i, spec in enumerate(c.constraints):
            for side in ("lower", "upper") if spec.max is None else ("max",):
                key = f"controller.constraints[{i}].{side}"
                need(key, getattr(spec, side), CONSTRAINT_SIZES[spec.kind], scalar=True)
        if not problems:
            problems = _input_weight_problems(c, info.nu)
        if not problems:
            problems = _constraint_problems(c, info.n, info.nu, info.ny)
        if not problems:
            problems = _domain_problems(plant, self)
        if problems:
            raise ValueError("\n".join(problems))
        return self


def _input_weight_problems(c: Controller, nu: int) -> list[str]:
    """Each input weighed by q_u > 0 or q_du > 0: without either, R₁ of eq. 27 is singular."""
    q_u, q_du = np.broadcast_to(c.q_u, nu), np.broadcast_to(c.q_du, nu)
    bare = [i for i in range(nu) if q_u[i] == 0.0 and q_du[i] == 0.0]
    if not bare:
        return []
    which = "" if len(bare) == nu else f" for input(s) {', '.join(map(str, bare))} (0-based)"
    return [
        f"controller.q_u: must be positive{which} where q_du is 0 (without either weight the "
        "MPC's least-squares problem is singular); set q_u > 0, or q_du > 0 to penalise the "
        "input's change instead"
    ]


def _constraint_problems(c: Controller, n: int, nu: int, ny: int) -> list[str]:
    """Each constraint's sides, which must not cross, and the hard input boxes (the list's and
    ``u_max``), which must overlap."""
    problems = []
    for i, spec in enumerate(c.constraints):
        try:
            spec.value().sized(n, nu, ny)
        except ValueError as exc:
            problems.append(f"controller.constraints[{i}]: {exc}")
    if not problems:
        try:
            input_bounds(c.constraint_values(), nu)
        except ValueError as exc:
            problems.append(f"controller.constraints: {exc} (with u_max, if set)")
    return problems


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


#: Largest config or sweep file read [bytes]; larger is refused before parsing.


def resolved_dict(cfg: Config) -> dict[str, Any]:
    """The fully resolved config as plain data (what archives store and the run id hashes)."""
    return cfg.model_dump(mode="json")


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


def build_plant(cfg: Config) -> tuple[Any, PlantInfo]:
    """The config's plant object and its :class:`~ubfmpc.plants.PlantInfo` (names, units, C),
    built once per config object (the validation's check of the sizes builds it) and handed on
    to whoever asks again: the run, its figures."""
    if cfg._plant is None:
        cfg._plant = make_plant(cfg.plant.model, cfg.plant.params)
    return cfg._plant


def reference_of(cfg: Config) -> Reference:
    """The sampled reference trajectory of the config, built once per config object."""
    if cfg._reference is None:
        cfg._reference = _sampled_reference(cfg)
    return cfg._reference


def _sampled_reference(cfg: Config) -> Reference:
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
