"""The plant contract: what the loop, the estimators, the MPC and the archive need of a plant.

A plant is any object with

``state_names``, ``input_names``, ``output_names`` : sequences of str
    They fix the sizes n, nu, ny.
``C`` : ndarray, shape (ny, n)
    The output map ``y = C x`` (the estimators and the MPC use it).
``linear_like(x) -> (A_c, B_c)`` : ndarrays (n, n) and (n, nu)
    The state-dependent linear-like form ``ẋ = A_c(x) x + B_c(x) u`` (paper eq. 30); the model
    update discretises it at the estimate x̂_k (ZOH or Euler).
``derivative(x, u) -> ẋ`` : ndarray (n,)
    The true dynamics (paper eq. 29), which the simulated plant integrates.

and optionally

``state_units``, ``input_units``, ``output_units`` : sequences of str (default ``""``)
``check(x)``
    Raise ``ValueError`` with a message when x leaves the plant's domain (the robot's
    workspace, a singular pose); the loop turns it into a failed run.
``check_output(y)``
    Raise ``ValueError`` when the output y (a reference point) cannot be reached; the config
    checks every turning point and the segments between them with it.
``drawing(x) -> Drawing``
    The plant at state x as data (:class:`~ubfmpc.plants.drawing.Drawing`: named polylines and
    marks in the plane); ``ubfmpc.plots`` draws it (figures that need it are skipped without).
``step(x, u, Ts, substeps) -> x_next``
    The plant's own integration over one sampling period with u held (the robot's compiled
    RK4); plants without it get :func:`ubfmpc.discretize.rk4` over ``derivative``.
``state_bound`` : ndarray (n,)
    ``|x_i|`` beyond which the loop stops as diverged (``inf``: no bound).
``defaults`` : mapping of dotted config keys to values
    Defaults for the keys whose size depends on the plant (``estimator.rho``, ``sensor.
    noise_bound``, ``reference.points``, …); plants without them must be given those keys.

:func:`contract_problems` checks an object against this contract; :class:`PlantInfo` is what a
run records of its plant (names, units, ``C``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from ..discretize import rk4

#: Optional members of the contract and what they must be.
OPTIONAL_METHODS = ("check", "check_output", "drawing", "step")


@runtime_checkable
class Plant(Protocol):
    """The required part of the plant contract (see the module docstring for the optional one)."""

    state_names: Sequence[str]
    input_names: Sequence[str]
    output_names: Sequence[str]
    C: np.ndarray

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A_c(x) (n, n), B_c(x) (n, nu) with ẋ = A_c(x) x + B_c(x) u (paper eq. 30)."""
        ...

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ẋ (n,) of the true dynamics at state x (n,) and input u (nu,) (paper eq. 29)."""
        ...


def _names(plant: Any, attr: str, problems: list[str]) -> tuple[str, ...]:
    value = getattr(plant, attr, None)
    if value is None:
        problems.append(f"lacks `{attr}` (a sequence of str)")
        return ()
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        problems.append(f"`{attr}` must be a sequence of str, got {value!r:.80}")
        return ()
    names = tuple(value)
    if not all(isinstance(v, str) for v in names):
        problems.append(f"`{attr}` must be a sequence of str, got {value!r:.80}")
        return ()
    if not names:
        problems.append(f"`{attr}` is empty")
    problem = name_problem(names)
    if problem:
        problems.append(f"`{attr}`: {problem}")
    return names


def name_problem(names: Sequence[str]) -> str | None:
    """What is wrong with signal names (each an identifier — letters, digits and ``_``, not
    starting with a digit — and unique, as the columns and labels named after them need), or
    ``None``."""
    for name in names:
        if not name.isidentifier():
            return (
                f"{name!r} is not a name (letters, digits and _, not starting with a digit); "
                "rename it"
            )
    repeated = [name for i, name in enumerate(names) if name in names[:i]]
    if repeated:
        return f"{repeated[0]!r} repeats; each name must be unique"
    return None


def _units(plant: Any, attr: str, size: int, problems: list[str]) -> tuple[str, ...]:
    value = getattr(plant, attr, None)
    if value is None:
        return ("",) * size
    if isinstance(value, str) or not all(isinstance(v, str) for v in value) or len(value) != size:
        problems.append(f"`{attr}` must be {size} str, got {value!r:.80}")
        return ("",) * size
    return tuple(value)


@dataclass(frozen=True, eq=False)
class PlantInfo:
    """What a run records of its plant: its name, signal names and units, and ``C`` (ny, n).

    Two records are equal when every name, unit and entry of ``C`` is."""

    name: str
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_units: tuple[str, ...]
    input_units: tuple[str, ...]
    output_units: tuple[str, ...]
    C: np.ndarray

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, PlantInfo):
            return NotImplemented
        names = ("name", "state_names", "input_names", "output_names", "state_units",
                 "input_units", "output_units")  # fmt: skip
        same = all(getattr(self, a) == getattr(other, a) for a in names)
        return same and np.array_equal(self.C, other.C)

    __hash__ = None  # type: ignore[assignment]  # mutable array inside: not hashable

    @property
    def n(self) -> int:
        """Number of states."""
        return len(self.state_names)

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return len(self.input_names)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return len(self.output_names)

    @property
    def measured(self) -> np.ndarray:
        """Indices of the states that ``C`` reads (a nonzero column), shape (≤ n,)."""
        return np.flatnonzero(np.any(self.C != 0.0, axis=0))

    @classmethod
    def unknown(cls, name: str = "?") -> PlantInfo:
        """The record of a plant that could not be read or built: no signals, sizes 0."""
        return cls(name, (), (), (), (), (), (), np.zeros((0, 0)))

    @classmethod
    def of(cls, plant: Any, name: str) -> PlantInfo:
        """The record of ``plant`` (named ``name``); :class:`ValueError` if it breaks the
        contract (all problems in one message)."""
        problems = contract_problems(plant)
        if problems:
            raise ValueError(f"plant {name!r} " + "; ".join(problems))
        n, nu, ny = len(plant.state_names), len(plant.input_names), len(plant.output_names)
        return cls(
            name=name,
            state_names=tuple(plant.state_names),
            input_names=tuple(plant.input_names),
            output_names=tuple(plant.output_names),
            state_units=_units(plant, "state_units", n, []),
            input_units=_units(plant, "input_units", nu, []),
            output_units=_units(plant, "output_units", ny, []),
            C=np.array(plant.C, dtype=float),
        )


def contract_problems(plant: Any) -> list[str]:
    """What ``plant`` lacks of the contract, one phrase per problem (empty: it keeps it).

    Checks the names, units, ``C`` (shape (ny, n), finite), the required methods and the
    optional members' types; it does not call the dynamics (see :func:`shape_problems`).
    """
    problems: list[str] = []
    states = _names(plant, "state_names", problems)
    inputs = _names(plant, "input_names", problems)
    outputs = _names(plant, "output_names", problems)
    for attr, names in (
        ("state_units", states),
        ("input_units", inputs),
        ("output_units", outputs),
    ):
        _units(plant, attr, len(names), problems)
    C = getattr(plant, "C", None)
    if C is None:
        problems.append("lacks `C` (the (ny, n) output matrix)")
    else:
        try:
            Cm = np.asarray(C, dtype=float)
        except (TypeError, ValueError):
            problems.append("`C` is not a numeric matrix")
        else:
            if Cm.shape != (len(outputs), len(states)):
                problems.append(
                    f"`C` must be a ({len(outputs)}, {len(states)}) matrix (outputs × states), "
                    f"got shape {Cm.shape}"
                )
            elif not np.all(np.isfinite(Cm)):
                where = tuple(int(i) for i in np.argwhere(~np.isfinite(Cm))[0])
                problems.append(f"`C` must be finite, got {Cm[where]} at {list(where)}")
    for method in ("linear_like", "derivative"):
        if not callable(getattr(plant, method, None)):
            problems.append(f"lacks the method `{method}`")
    for method in OPTIONAL_METHODS:
        if getattr(plant, method, None) is not None and not callable(getattr(plant, method)):
            problems.append(f"`{method}` must be a method")
    if callable(getattr(plant, "draw", None)) and getattr(plant, "drawing", None) is None:
        problems.append(
            "has `draw(ax, x)`, which ubfmpc no longer calls: return the picture as data from "
            "`drawing(x)` instead (a ubfmpc.plants.drawing.Drawing, docs/plants.md)"
        )
    bound = getattr(plant, "state_bound", None)
    if bound is not None and np.shape(bound) != (len(states),):
        problems.append(f"`state_bound` must have {len(states)} values")
    return problems


def shape_problems(plant: Any, x: np.ndarray) -> list[str]:
    """Call the dynamics once at ``x`` (n,) with u = 0 and check the shapes they return."""
    n, nu = len(plant.state_names), len(plant.input_names)
    problems: list[str] = []
    Ac, Bc = plant.linear_like(np.array(x, dtype=float))
    if np.shape(Ac) != (n, n) or np.shape(Bc) != (n, nu):
        problems.append(
            f"`linear_like(x)` must return arrays of shapes ({n}, {n}) and ({n}, {nu}), "
            f"got {np.shape(Ac)} and {np.shape(Bc)}"
        )
    xd = plant.derivative(np.array(x, dtype=float), np.zeros(nu))
    if np.shape(xd) != (n,):
        problems.append(f"`derivative(x, u)` must return shape ({n},), got {np.shape(xd)}")
    return problems


Stepper = Callable[[np.ndarray, np.ndarray, float, int], np.ndarray]


def stepper(plant: Any) -> Stepper:
    """The plant's integration over one sampling period: its own ``step``, or RK4 of
    ``derivative`` (``x_next = stepper(x, u, Ts, substeps)``)."""
    own = getattr(plant, "step", None)
    if own is not None:
        return own
    derivative = plant.derivative
    return lambda x, u, Ts, substeps: rk4(derivative, x, u, Ts, substeps)


def state_bound(plant: Any) -> np.ndarray | None:
    """The plant's divergence bound ``|x_i|`` (n,), or ``None`` when it states none.

    ``ValueError`` unless it is n numbers > 0 (``inf``: no bound for that state)."""
    bound = getattr(plant, "state_bound", None)
    if bound is None:
        return None
    raw = np.asarray(bound)
    n = len(plant.state_names)
    if raw.shape != (n,) or raw.dtype.kind not in "biuf" or not np.all(raw > 0):
        raise ValueError(f"the plant's state_bound must be {n} numbers > 0, got {bound!r:.80}")
    return raw.astype(float)


#: The default divergence bound of a plant without ``state_bound``, as a multiple of the run's
#: scale (the largest ``|value|`` of the reference and of x0, at least 1).
DEFAULT_BOUND_FACTOR = 1e6


def default_state_bound(w: np.ndarray, x0: np.ndarray) -> np.ndarray:
    """The divergence bound (n,) of a plant that states none: :data:`DEFAULT_BOUND_FACTOR` ×
    the largest ``|value|`` of the reference ``w`` (T, ny) and of ``x0`` (n,), at least 1."""
    scale = max(1.0, float(np.max(np.abs(w), initial=0.0)), float(np.max(np.abs(x0), initial=0.0)))
    return np.full(np.shape(x0), DEFAULT_BOUND_FACTOR * scale)


#: What the plant's own code may raise that is the plant's failure (an error, or a
#: ``sys.exit`` inside it): never Ctrl-C (KeyboardInterrupt) or a generator's close.
PLANT_ERRORS = (Exception, SystemExit)


def describe(exc: BaseException) -> str:
    """``Type: message`` of an exception from plant code, saying so for a ``sys.exit``."""
    if isinstance(exc, SystemExit):
        return f"SystemExit({exc.code!r}): the plant's code called sys.exit"
    return f"{type(exc).__name__}: {exc}"
