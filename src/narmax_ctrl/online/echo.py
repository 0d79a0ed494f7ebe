"""`EchoFilter`: Case 3 on the undelayed output of a model that carries the plant's echo (`narmax_ctrl.echo`).

The model and the controller were trained on `w = y - zeta y(t - tau(t))`; online the filter turns each
measured output into `w` and each target `r` into the `w*` that gives it, `w* = r - zeta y(t - tau(t))`
with the echo taken from the measured outputs (interpolated towards the target itself where the delay is
under one period). The past outputs are the plant's own convention before the start: zero.
"""

from __future__ import annotations

import math

import numpy as np

from ..echo import Echo


class EchoFilter:
    """The measured outputs the echo reaches back to, and the maps between the output and `w`."""

    def __init__(self, echo: Echo) -> None:
        self.echo = echo
        s = echo.schedule
        self._tau = (s.tau0, s.tau1, s.omega, s.phi)
        self.reset()

    def reset(self) -> None:
        self.h = np.zeros(self.echo.span + 2)  # h[i]: the output measured at t_k - i Ts (row 0: now)

    def _taps(self, t: float) -> tuple[int, float]:
        tau0, tau1, omega, phi = self._tau
        a = max((tau0 + tau1 * math.sin(omega * t + phi)) / self.echo.Ts, 0.0)  # tau0 >= |tau1|: only rounding
        j = int(a)
        return j, a - j

    def observe(self, t: float, y: float) -> float:
        """`w` of the output `y` measured at `t` (= `t_k`); it joins the history."""
        h = self.h
        h[1:] = h[:-1]
        h[0] = y
        j, f = self._taps(t)
        return y - self.echo.zeta * ((1.0 - f) * h[j] + f * h[j + 1])

    def target(self, t: float, r: float) -> float:
        """`w*` that gives the output `r` at `t` (= `t_{k+1}`, one period after the latest `observe`)."""
        j, f = self._taps(t)
        if j == 0:  # the echo lies between the latest measured output and the target
            return r - self.echo.zeta * ((1.0 - f) * r + f * self.h[0])
        return r - self.echo.zeta * ((1.0 - f) * self.h[j - 1] + f * self.h[j])

    def output(self, t: float, w: float) -> float:
        """The output at `t` (= `t_{k+1}`) that the undelayed `w` gives, the echo from the measured outputs."""
        j, f = self._taps(t)
        z = self.echo.zeta
        if j == 0:
            return (w + z * f * self.h[0]) / (1.0 - z * (1.0 - f))
        return w + z * ((1.0 - f) * self.h[j - 1] + f * self.h[j])
