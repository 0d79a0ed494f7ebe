"""Case 2: the adaptive single neuron of eq. (39).

    u_k = a (1 - exp(-b net)) / (1 + exp(-b net)) = a tanh(b net / 2),   net = e - phi,

with `e` the latest measured tracking error `r(t_k) - y(t_k)`. The paper takes
the neuron from its ref. [30] (not available) with `P_2 = 1200` and learning
rate `eta = 1`, but gives no adaptation law. Ours: the gradient flow of
`e^2 / 2` with a known positive control direction (`de/du < 0`),

    d theta / dt = eta P_2 e du/d theta,   theta in {a, b, phi},

Euler-discretised with the controller period `Ts`:

    du/da   = tanh(b net / 2)
    du/db   = a (1 - tanh^2) net / 2
    du/dphi = -a (1 - tanh^2) b / 2

`phi` then integrates the error (it is what holds a non-zero `u` at `e = 0`).
Initial values `a = b = 1`, `phi = 0`.
"""

from __future__ import annotations

import math

from .. import arguments as arg
from .base import Controller, Observation


class SingleNeuron(Controller):
    """Adaptive single-neuron controller (Case 2)."""

    signal_names = ("a", "b", "phi")

    def __init__(self, Ts: float, eta: float = 1.0, P2: float = 1200.0, a0: float = 1.0, b0: float = 1.0,
                 phi0: float = 0.0) -> None:  # fmt: skip
        super().__init__(Ts)
        self.eta, self.P2 = arg.positive(eta, "eta"), arg.positive(P2, "P2")
        self.init = (arg.number(a0, "a0"), arg.number(b0, "b0"), arg.number(phi0, "phi0"))
        self.reset()

    def reset(self) -> None:
        self.a, self.b, self.phi = self.init

    def step(self, obs: Observation) -> float:
        e = obs.r_prev - obs.y_prev
        net = e - self.phi
        th = math.tanh(0.5 * self.b * net)
        g = self.eta * self.P2 * e * self.Ts
        da, db, dphi = th, 0.5 * self.a * (1 - th * th) * net, -0.5 * self.a * (1 - th * th) * self.b
        self.a += g * da
        self.b += g * db
        self.phi += g * dphi
        return self.a * math.tanh(0.5 * self.b * (e - self.phi))

    def signals(self) -> tuple[float, ...]:
        return (self.a, self.b, self.phi)
