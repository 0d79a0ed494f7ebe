"""A plug-in for narmax-ctrl written outside the package: a DC motor, a reference and a controller.

Run from this folder (README.md here) with `PYTHONPATH=.` and `hydra.searchpath=[file://conf]`; nothing in
the package is edited. Each class derives from the package's interface and takes its settings as keyword
arguments (the YAML files in `conf/` give them); the run hands `Ts` (and `seed`, `u_bounds`, `plant`,
`reference` where a constructor names them) to the constructor.
"""

from __future__ import annotations

import math

import numpy as np

from narmax_ctrl import Controller, Observation, Plant, Reference
from narmax_ctrl.plants import measurement_rng


class DCMotor(Plant):
    """Speed of a PWM-driven DC motor with quadratic drag: `J dw/dt = Kt (V u - Ke w) / R - b w - c w |w|`.

    The input `u` is the duty ratio, the output the speed `w` [rad/s], integrated by RK4 (`n_sub` steps
    per period, `u` held).
    """

    state_names = ("w",)
    output_name = "w"

    def __init__(self, Ts: float, *, J: float = 1e-3, Kt: float = 0.05, Ke: float = 0.05, R: float = 1.0,
                 V: float = 12.0, b: float = 1e-3, c: float = 2e-5, n_sub: int = 4, noise_std: float = 0.0,
                 seed: int | None = None) -> None:  # fmt: skip
        super().__init__(Ts)
        if not min(J, Kt, Ke, R, V) > 0 or b < 0 or c < 0 or n_sub < 1 or noise_std < 0:
            raise ValueError("J, Kt, Ke, R, V must be > 0; b, c, noise_std >= 0; n_sub >= 1")
        self.J, self.Kt, self.Ke, self.R, self.V, self.b, self.c = J, Kt, Ke, R, V, b, c
        self.n_sub, self.noise_std = n_sub, noise_std
        self.rng = measurement_rng(seed)  # not default_rng(seed): the excitation draws from that one
        self.reset()

    def _dw(self, w: float, u: float) -> float:
        return (self.Kt * (self.V * u - self.Ke * w) / self.R - self.b * w - self.c * w * abs(w)) / self.J

    def reset(self) -> float:
        self.w, self._t = 0.0, 0.0
        return 0.0

    def step(self, u: float) -> float:
        h = self.Ts / self.n_sub
        w = self.w
        for _ in range(self.n_sub):
            k1 = self._dw(w, u)
            k2 = self._dw(w + 0.5 * h * k1, u)
            k3 = self._dw(w + 0.5 * h * k2, u)
            k4 = self._dw(w + h * k3, u)
            w += h * (k1 + 2 * k2 + 2 * k3 + k4) / 6
        self.w, self._t = w, self._t + self.Ts
        return w + (self.noise_std * float(self.rng.standard_normal()) if self.noise_std else 0.0)

    @property
    def t(self) -> float:
        return self._t

    @property
    def state(self) -> tuple[float, ...]:
        return (self.w,)

    def steady_input(self, y: np.ndarray | float) -> np.ndarray | float:
        w = np.asarray(y, dtype=float)
        return (self.R * (self.b * w + self.c * w * np.abs(w)) / self.Kt + self.Ke * w) / self.V


class SmoothSquare(Reference):
    """`offset + amplitude tanh(sharpness sin(omega t)) / tanh(sharpness)`: a square wave with rounded edges."""

    def __init__(self, offset: float = 50.0, amplitude: float = 20.0, omega: float = 2.0,
                 sharpness: float = 3.0) -> None:  # fmt: skip
        if not (omega > 0 and sharpness > 0):
            raise ValueError(f"omega and sharpness must be > 0 (got {omega}, {sharpness})")
        self.offset, self.amplitude, self.omega, self.sharpness = offset, amplitude, omega, sharpness
        self.period = 2 * math.pi / omega

    def __call__(self, t: np.ndarray) -> np.ndarray:
        s = np.tanh(self.sharpness * np.sin(self.omega * np.asarray(t, float)))
        return self.offset + self.amplitude * s / math.tanh(self.sharpness)


class FeedforwardP(Controller):
    """The plant's steady-state inverse of the target plus a proportional correction."""

    signal_names = ("u_ff",)

    def __init__(self, Ts: float, plant: Plant, gain: float = 0.002) -> None:
        super().__init__(Ts)
        if gain < 0:
            raise ValueError(f"gain must be >= 0 (got {gain})")
        self.plant, self.gain = plant, gain
        self.reset()

    def reset(self) -> None:
        self.u_ff = 0.0

    def step(self, obs: Observation) -> float:
        self.u_ff = float(self.plant.steady_input(obs.r))
        return self.u_ff + self.gain * (obs.r_prev - obs.y_prev)

    def signals(self) -> tuple[float, ...]:
        return (self.u_ff,)
