"""A second plant, to show "bring your own plant": a heated tank with a transport delay.

The water temperature `T` of a stirred tank heated by a power stage `u in [0, 1]`
(a nonlinear heater, `q(u) = u (1 + c u) / (1 + c)`) and cooled to the
ambient `T_a`, measured downstream after a transport delay `d`:

    dT/dt = ( -(T - T_a) + K q(u) ) / tau,     y(t) = T(t - d)   (T = T_0 before t = 0)

With `u` held over a period the step is exact (first-order linear in `T`),
`T(t+h) = T_a + K q(u) + (T(t) - T_a - K q(u)) e^{-h/tau}`. The delayed output
is read from a history kept every `history_dt` seconds (independent of the
controller's period), linearly interpolated; `T` is smooth, so that is exact
to second order.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from .. import arguments as arg
from .base import Plant, history_points, history_size, measurement_rng


class HeatedTank(Plant):
    state_names = ("T",)
    output_name = "y"

    def __init__(
        self,
        Ts: float = 2.0,
        *,
        tau: float = 60.0,
        K: float = 50.0,
        T_a: float = 20.0,
        c: float = 0.8,
        delay: float = 1.0,
        history_dt: float = 0.1,
        noise_std: float = 0.0,
        seed: int | None = None,
    ) -> None:
        super().__init__(Ts)
        self.tau, self.K, self.T_a = arg.positive(tau, "tau"), arg.positive(K, "K"), arg.number(T_a, "T_a")
        self.c, self.delay = arg.nonnegative(c, "c"), arg.nonnegative(delay, "delay")
        self.noise_std, self.seed = arg.nonnegative(noise_std, "noise_std"), arg.seed(seed, optional=True)
        self.n_sub = history_points(self.Ts, history_dt)
        self.h = self.Ts / self.n_sub
        self._size = history_size(self.delay, self.Ts, history_dt, self.n_sub) + 3
        self.reset()

    def heater(self, u: np.ndarray | float) -> np.ndarray | float:
        """Normalised heating power `q(u)`, monotone on [0, 1]."""
        return u * (1.0 + self.c * u) / (1.0 + self.c)

    def steady_output(self, u: np.ndarray | float) -> np.ndarray | float:
        return self.T_a + self.K * self.heater(np.asarray(u))

    def steady_input(self, y: np.ndarray | float) -> np.ndarray | float:
        """Invert `q`: `c u^2 + u - (1 + c) q = 0`, the root with `q' > 0`."""
        q = (np.asarray(y, dtype=float) - self.T_a) / self.K * (1.0 + self.c)
        if self.c == 0:
            return q
        return (-1.0 + np.sqrt(np.maximum(1.0 + 4.0 * self.c * q, 0.0))) / (2.0 * self.c)

    @property
    def t(self) -> float:
        return self._k * self.Ts

    @property
    def state(self) -> tuple[float]:
        return (self._T,)

    def reset(self) -> float:
        self._k, self._T = 0, self.T_a
        size = self._size
        self._hist: deque[float] = deque([self.T_a] * size, maxlen=size)  # T every h, newest last
        self._rng = measurement_rng(self.seed)
        return self.measured(self.T_a, self._rng)

    def step(self, u: float) -> float:
        T_inf = self.T_a + self.K * float(self.heater(u))
        a = math.exp(-self.h / self.tau)
        for _ in range(self.n_sub):
            self._T = T_inf + (self._T - T_inf) * a
            self._hist.append(self._T)
        self._k += 1
        back = self.delay / self.h  # grid points back from the newest
        i = int(back)
        frac = back - i
        newest = len(self._hist) - 1
        y = (1 - frac) * self._hist[newest - i] + frac * self._hist[newest - i - 1]
        return self.measured(y, self._rng)
