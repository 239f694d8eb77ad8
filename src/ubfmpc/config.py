"""Experiment configuration: the YAML schema of DESIGN §4 as frozen pydantic models.

This is the only module that imports pydantic and yaml. ``load_config`` turns a YAML file and
``--set key.path=value`` overrides into a validated :class:`Config`; the ``*_settings``
functions convert it once into the numeric dataclasses the numerical modules take.

Every problem is reported as one line naming the file, the key path, what was expected and what
was found, collected in a :class:`ConfigError`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)

from .estimators.base import EstimatorSettings
from .mpc import MPCSettings
from .pkm import C_OUT, PKM, KinematicsError, PKMParams
from .reference import Reference, build_reference


class ConfigError(ValueError):
    """One or more configuration problems; ``problems`` holds one line per problem."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = list(problems)
        super().__init__("\n".join(self.problems))


# --------------------------------------------------------------------------- field types
def _number(v: Any, positive: bool) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float | str):
        raise ValueError(f"expected a number, got {type(v).__name__} {v!r}")
    try:
        x = float(v)
    except ValueError:
        raise ValueError(f"expected a number, got {v!r}") from None
    if not math.isfinite(x):
        raise ValueError(f"expected a finite number, got {v!r}")
    if positive and x <= 0:
        raise ValueError(f"expected a positive number, got {v!r}")
    return x


def _vector(n: int, positive: bool = False, scalar: bool = False) -> Callable[[Any], Any]:
    """A before-validator: a list of ``n`` finite numbers (or, with ``scalar``, one number)."""

    def check(v: Any) -> Any:
        if scalar and not isinstance(v, list | tuple):
            return _number(v, positive)
        if not isinstance(v, list | tuple):
            raise ValueError(f"expected a list of {n} numbers, got {v!r}")
        if len(v) != n:
            what = f"one number or {n} values" if scalar else f"{n} values"
            raise ValueError(f"expected {what}, got {len(v)}")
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
Vec3 = Annotated[list[float], BeforeValidator(_vector(3))]
Vec6 = Annotated[list[float], BeforeValidator(_vector(6))]
PosVec3 = Annotated[list[float], BeforeValidator(_vector(3, positive=True))]
PosVec6 = Annotated[list[float], BeforeValidator(_vector(6, positive=True))]
Weight3 = Annotated[
    float | list[float], BeforeValidator(_vector(3, scalar=True)), AfterValidator(_non_negative)
]
# Q_u > 0: with N·4 inputs and only N·3 outputs, R₁ of eq. 27 is singular without it.
PosWeight4 = Annotated[float | list[float], BeforeValidator(_vector(4, positive=True, scalar=True))]


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


# --------------------------------------------------------------------------- schema
class RobotParams(_Model):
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


class Integrator(_Model):
    method: Literal["rk4", "discrete"] = Field(
        "rk4",
        description="rk4: RK4 of the nonlinear model (eq. 29); discrete: the model's own "
        "discretised linear-like model at the true state (no model mismatch)",
    )
    substeps: int = Field(10, ge=1, description="RK4 sub-steps per sampling period [-]")


class Plant(_Model):
    params: RobotParams = Field(default_factory=RobotParams, description="robot parameters")
    x0: Vec6 = Field(
        [0.0] * 6, description="initial state [x m, y m, psi rad, vx m/s, vy m/s, wpsi rad/s]"
    )
    integrator: Integrator = Field(default_factory=Integrator)
    process_noise: PosVec6 | None = Field(
        None, description="bound of uniform noise added to the true state each step (6), or null"
    )


NonNegVec3 = Annotated[list[float], BeforeValidator(_vector(3)), AfterValidator(_non_negative)]


class Sensor(_Model):
    noise_bound: NonNegVec3 = Field(
        [1.0e-3] * 3,
        description="bound of the simulated uniform measurement noise [m, m, rad] (0: none)",
    )


class ReferenceSpec(_Model):
    points: Annotated[list[Vec3], Field(min_length=2)] = Field(
        [
            [0.0, 0.0, 0.0],
            [0.08, 0.05, 0.10],
            [0.08, -0.06, -0.10],
            [-0.06, -0.06, 0.05],
            [-0.07, 0.06, -0.05],
            [0.0, 0.0, 0.0],
        ],
        description="turning points [x m, y m, psi rad], the first is the start",
    )
    segment_time: PosFloat = Field(2.0, description="rest-to-rest quintic per segment [s]")
    dwell: NonNegFloat = Field(0.2, description="rest at each turning point [s]")
    lead_in: NonNegFloat = Field(0.5, description="rest before the first segment [s]")
    tail: NonNegFloat = Field(0.5, description="rest after the last point [s]")
    stop_at: int | None = Field(
        None, ge=1, description="Exp. II: index of the turning point to stop and hold at, or null"
    )
    hold: NonNegFloat = Field(4.0, description="Exp. II: time held at the stop point [s]")

    @model_validator(mode="after")
    def _stop_in_range(self) -> ReferenceSpec:
        if self.stop_at is not None and self.stop_at >= len(self.points):
            raise ValueError(
                f"stop_at: expected a turning-point index 1…{len(self.points) - 1}, "
                f"got {self.stop_at}"
            )
        return self


class Model(_Model):
    discretization: Literal["zoh", "euler"] = Field(
        "zoh", description="discretisation of the linear-like model (paper eq. 30)"
    )


class UBFSpec(_Model):
    update: Literal["paper", "joint"] = Field(
        "paper", description="paper: two-stage time + data update; joint: one-step posterior box"
    )
    on_empty: Literal["inflate_r", "skip", "raise"] = Field(
        "inflate_r", description="policy when the data contradict the box"
    )


class WINSpec(_Model):
    window: int = Field(20, ge=1, description="M: the window holds M+1 samples [-]")


class Estimator(_Model):
    kind: Literal["ubf", "win", "kf"] = Field("ubf", description="state estimator")
    rho: PosVec6 = Field([1.0e-6] * 6, description="state disturbance bound rho (eq. 1)")
    r: PosVec3 = Field([1.0e-3] * 3, description="measurement noise bound r (eq. 1) [m, m, rad]")
    prior_halfwidth: PosVec6 = Field(
        [1.0e-3, 1.0e-3, 1.0e-3, 1.0e-6, 1.0e-6, 1.0e-6],
        description="half-widths of the prior box around plant.x0",
    )
    ubf: UBFSpec = Field(default_factory=UBFSpec)
    win: WINSpec = Field(default_factory=WINSpec)


class Controller(_Model):
    horizon: int = Field(10, ge=1, description="N, prediction = control horizon [steps]")
    cost: Literal["stcf", "incf"] = Field(
        "incf", description="stcf: standard cost; incf: also penalises output increments"
    )
    q_yw: Weight3 = Field(1.0, description="Q_yw, scalar (x I) or diagonal (3), inside the norm")
    q_dy: Weight3 = Field(3.0, description="Q_dy, InCF only (StCF means 0), inside the norm")
    q_u: PosWeight4 = Field(
        1.0e-2, description="Q_u > 0, scalar (x I) or diagonal (4), inside the norm"
    )
    u_max: PosWeight4 | None = Field(None, description="optional torque bound |u| <= u_max [N m]")


class Config(_Model):
    name: str = Field("exp1", min_length=1, description="experiment name (archive file names)")
    seed: int = Field(0, ge=0, description="seed of the run's random generator")
    sampling_period: PosFloat = Field(0.01, description="Ts [s]")
    plant: Plant = Field(default_factory=Plant)
    sensor: Sensor = Field(default_factory=Sensor)
    reference: ReferenceSpec = Field(default_factory=ReferenceSpec)
    model: Model = Field(default_factory=Model)
    estimator: Estimator = Field(default_factory=Estimator)
    controller: Controller = Field(default_factory=Controller)

    @model_validator(mode="after")
    def _reachable(self) -> Config:
        """Every turning point, the path between them and x0 must be reachable, non-singular."""
        robot = PKM(pkm_params(self))
        problems = []
        for i, point in enumerate(self.reference.points):
            try:
                robot.check_pose(np.asarray(point))
            except KinematicsError as exc:
                problems.append(f"reference.points[{i}]: expected a reachable pose, {exc}")
        if not problems:
            pts = np.asarray(self.reference.points)
            for i in range(len(pts) - 1):
                for s in np.linspace(0.0, 1.0, 21)[1:-1]:
                    try:
                        robot.check_pose(pts[i] + s * (pts[i + 1] - pts[i]))
                    except KinematicsError as exc:
                        problems.append(
                            f"reference.points: the segment from point {i} to {i + 1} "
                            f"crosses a singular or unreachable pose: {exc}"
                        )
                        break
        try:
            robot.check_pose(np.asarray(self.plant.x0[:3]))
        except KinematicsError as exc:
            problems.append(f"plant.x0: expected a reachable pose, {exc}")
        if problems:
            raise ValueError("\n".join(problems))
        return self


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


def _problems(exc: ValidationError, source: str) -> list[str]:
    lines = []
    for err in exc.errors():
        msg = str(err["msg"]).removeprefix("Value error, ")
        loc = _format_loc(err["loc"])
        if err["type"] == "extra_forbidden":
            msg = "unknown key (check the spelling: `ubfmpc validate` prints every key)"
        elif err["type"] == "missing":
            msg = "required key is missing"
        found = err.get("input")
        detail = ""
        if err["type"] not in ("extra_forbidden", "missing", "value_error") and not isinstance(
            found, dict
        ):
            detail = f" (found {found!r})"
        # Cross-field checks name their own keys ("stop_at: …", "reference.points[2]: …"),
        # relative to the model they validate; one problem per line.
        for part in msg.split("\n"):
            key = re.match(r"^([A-Za-z_][\w.\[\]]*): ", part)
            where = loc
            if key:
                where = f"{loc}.{key.group(1)}" if loc else key.group(1)
                part = part[key.end() :]
            lines.append(f"{source}: {where + ': ' if where else ''}{part}{detail}")
    return lines


def parse_override(item: str) -> tuple[list[str], Any]:
    """``"a.b.c=value"`` → (["a", "b", "c"], value parsed as YAML)."""
    key, sep, raw = item.partition("=")
    if not sep or not key.strip():
        raise ConfigError([f"--set {item!r}: expected key.path=value, e.g. controller.horizon=20"])
    try:
        value = yaml.safe_load(raw) if raw.strip() else None
    except yaml.YAMLError:
        raise ConfigError([f"--set {item!r}: the value is not valid YAML"]) from None
    return key.strip().split("."), value


def apply_overrides(data: dict[str, Any], overrides: Sequence[str]) -> dict[str, Any]:
    """Apply ``--set key.path=value`` items to a (nested) dict; returns a new dict."""
    data = yaml.safe_load(yaml.safe_dump(data)) or {}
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
                node[key] = value
            else:
                node = node[key]
    return data


def read_yaml(path: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file, with a :class:`ConfigError` for every failure."""
    if not path.is_file():
        raise ConfigError([f"{path}: no such config file (check the path)"])
    try:
        text = path.read_text(encoding="utf-8")
        data = yaml.safe_load(text)
    except UnicodeDecodeError:
        raise ConfigError([f"{path}: not a text file; expected a YAML config"]) from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise ConfigError([f"{path}: not valid YAML{where}"]) from None
    if data is None:
        raise ConfigError([f"{path}: the file is empty; expected a YAML mapping of config keys"])
    if not isinstance(data, dict):
        raise ConfigError(
            [f"{path}: expected a YAML mapping of config keys, got {type(data).__name__}"]
        )
    return data


def validate_config(data: dict[str, Any], source: str = "<config>") -> Config:
    """Validate a config mapping; every problem becomes one line of a :class:`ConfigError`."""
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_problems(exc, source)) from None


def load_config(path: str | Path, overrides: Sequence[str] = ()) -> Config:
    """YAML file + ``--set key.path=value`` overrides → validated :class:`Config`."""
    path = Path(path)
    data = apply_overrides(read_yaml(path), overrides)
    source = f"{path}" + (" (with --set)" if overrides else "")
    return validate_config(data, source)


def resolved_dict(cfg: Config) -> dict[str, Any]:
    """The fully resolved config as plain data (what archives store and the run id hashes)."""
    return cfg.model_dump(mode="json")


def resolved_yaml(cfg: Config) -> str:
    """The fully resolved config as YAML, keys in schema order."""
    return yaml.safe_dump(resolved_dict(cfg), sort_keys=False, default_flow_style=None)


# --------------------------------------------------------------------------- numeric settings
def _diag(v: float | list[float], n: int) -> np.ndarray:
    return np.full(n, float(v)) if isinstance(v, int | float) else np.asarray(v, dtype=float)


def pkm_params(cfg: Config) -> PKMParams:
    """The robot parameters as the numeric dataclass of :mod:`ubfmpc.pkm`."""
    return PKMParams(**cfg.plant.params.model_dump())


def estimator_settings(cfg: Config) -> EstimatorSettings:
    """Estimator settings; the prior box is centred on ``plant.x0`` (DESIGN §1)."""
    est = cfg.estimator
    x0 = np.asarray(cfg.plant.x0, dtype=float)
    half = np.asarray(est.prior_halfwidth, dtype=float)
    return EstimatorSettings(
        rho=np.asarray(est.rho, dtype=float),
        r=np.asarray(est.r, dtype=float),
        prior_lo=x0 - half,
        prior_hi=x0 + half,
        C=C_OUT.copy(),
        ubf_update=est.ubf.update,
        on_empty=est.ubf.on_empty,
        win_window=est.win.window,
    )


def mpc_settings(cfg: Config) -> MPCSettings:
    """MPC weights (diagonals, inside the norms); StCF sets Q_Δy = 0 (paper Sec. IV-B)."""
    c = cfg.controller
    q_dy = _diag(c.q_dy, 3) if c.cost == "incf" else np.zeros(3)
    return MPCSettings(
        horizon=c.horizon,
        q_yw=_diag(c.q_yw, 3),
        q_dy=q_dy,
        q_u=_diag(c.q_u, 4),
        u_max=None if c.u_max is None else _diag(c.u_max, 4),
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
