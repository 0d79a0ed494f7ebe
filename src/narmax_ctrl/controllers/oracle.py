"""The oracle line: the exact quasi-static inverse of the known buck converter, as pure feed-forward.

The undelayed output the target needs is `w*(t) = r(t) - zeta r(t - tau(t))`;
the input is the steady-state duty ratio that holds `v_C = w*` at the current
load `R(t)`:

    u = (w* (R + R_L) + R V_D) / (R (V_in + V_D) - w* R_M).

No controller a user could build without the plant's equations; it shows how
far a case is from what a perfect model-based feed-forward achieves. Step `k`
aims at `t_{k+1}`, the instant its output sample is taken.
"""

from __future__ import annotations

from .. import arguments as arg
from ..plants import BuckConverter
from ..signals import Reference
from .base import Controller, Observation


class QuasiStaticInverse(Controller):
    signal_names = ("w_star",)

    def __init__(self, Ts: float, plant: BuckConverter, reference: Reference) -> None:
        super().__init__(Ts)
        if not isinstance(plant, BuckConverter):
            raise TypeError("case=oracle needs the buck converter plant (it inverts its known equations)")
        arg.instance(reference, "reference", Reference, "a Reference (Sine, Step, Tabulated or a subclass)")
        self.plant, self.reference = plant, reference
        self.reset()

    def reset(self) -> None:
        self.w = 0.0

    def step(self, obs: Observation) -> float:
        t = obs.t + self.Ts
        p, plant = self.plant.p, self.plant
        s = t - plant.tau(t)
        r_delayed = float(self.reference(s)) if s >= 0 else 0.0
        self.w = obs.r - plant.zeta * r_delayed
        R, V_in = plant.load(t), plant.vin(t)
        return (self.w * (R + p.R_L) + R * p.V_D) / (R * (V_in + p.V_D) - self.w * p.R_M)

    def signals(self) -> tuple[float, ...]:
        return (self.w,)
