"""The practitioner's line: a discrete PI on the latest measured error, with conditional integration.

e_k = r(t_k) - y(t_k),   I_k = I_{k-1} + Ki Ts e_k  (frozen while u is saturated
and e_k would push further into the bound),   u_k = Kp e_k + I_k.
"""

from __future__ import annotations

from .. import arguments as arg
from .base import Controller, Observation


class DiscretePI(Controller):
    signal_names = ("integral",)

    def __init__(self, Ts: float, Kp: float = 0.03, Ki: float = 100.0,
                 u_bounds: tuple[float, float] = (-1.0, 1.0)) -> None:  # fmt: skip
        super().__init__(Ts)
        self.Kp, self.Ki = arg.nonnegative(Kp, "Kp"), arg.nonnegative(Ki, "Ki")
        self.lo, self.hi = arg.bounds(u_bounds, "u_bounds")
        self.reset()

    def reset(self) -> None:
        self.integral = 0.0

    def step(self, obs: Observation) -> float:
        e = obs.r_prev - obs.y_prev
        candidate = self.integral + self.Ki * self.Ts * e
        u = self.Kp * e + candidate
        if not ((u > self.hi and e > 0) or (u < self.lo and e < 0)):  # anti-windup
            self.integral = candidate
        return self.Kp * e + self.integral

    def signals(self) -> tuple[float, ...]:
        return (self.integral,)
