"""A damped pendulum driven by a torque at its pivot, written as a user of ubfmpc would.

Load it from a config with ``plant.model: "pendulum:Pendulum"`` (the config file's directory
is on ``sys.path``, so this file beside ``pendulum.yaml`` is found); ``plant.params`` become the
keyword arguments of ``Pendulum``. Plain numpy, no numba; its picture is a ubfmpc ``Drawing``.

Dynamics (θ from the downward vertical [rad], ω = θ̇ [rad/s], u the pivot torque [N·m]):

    θ̇ = ω,    ω̇ = −(g/l) sin θ − b/(m l²) ω + u/(m l²)

Linear-like form (paper eq. 30 for this plant): sin θ = sinc(θ) θ, so
A_c(x) = [[0, 1], [−(g/l) sinc θ, −b/(m l²)]], B_c = [[0], [1/(m l²)]], exact for every x.

Run it:  ubfmpc run examples/pendulum.yaml
"""

from __future__ import annotations

import numpy as np

from ubfmpc.plants.drawing import Drawing, Line, Marks


class Pendulum:
    state_names = ("θ", "ω")
    state_units = ("rad", "rad/s")
    input_names = ("τ",)
    input_units = ("N·m",)
    output_names = ("θ",)
    output_units = ("rad",)

    def __init__(self, length: float = 0.5, mass: float = 0.2, damping: float = 0.01) -> None:
        if length <= 0 or mass <= 0 or damping < 0:
            raise ValueError("length and mass must be positive, damping ≥ 0")
        self.length, self.mass, self.damping = length, mass, damping
        self.C = np.array([[1.0, 0.0]])
        self._inertia = mass * length**2  # m l² [kg m²]
        self.state_bound = np.array([np.inf, 100.0])  # |ω| beyond 100 rad/s: diverged

    def linear_like(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        theta = x[0]
        sinc = np.sinc(theta / np.pi)  # sin θ / θ, 1 at θ = 0
        A = np.array([[0.0, 1.0], [-9.81 / self.length * sinc, -self.damping / self._inertia]])
        B = np.array([[0.0], [1.0 / self._inertia]])
        return A, B

    def derivative(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        theta, omega = x
        alpha = (-9.81 * self._inertia / self.length * np.sin(theta) - self.damping * omega
                 + u[0]) / self._inertia  # fmt: skip
        return np.array([omega, alpha])

    def check(self, x: np.ndarray) -> None:
        if abs(x[0]) > 4 * np.pi:
            raise ValueError(f"the pendulum wound up more than two turns (θ = {x[0]:.3g} rad)")

    def drawing(self, x: np.ndarray) -> Drawing:
        """The rod from the pivot to the bob at angle θ = x[0], in m."""
        tip = self.length * np.array([np.sin(x[0]), -np.cos(x[0])])
        return Drawing(
            lines=(Line("rod", [[0.0, 0.0], tip]),),
            marks=(Marks("pivot", [0.0, 0.0], "drive"), Marks("bob", tip, "tool")),
            unit="m",
        )
