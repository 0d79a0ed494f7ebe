"""PWM buck converter with parameter uncertainty and a delayed output, eqs. (1a)-(1b).

State `x = [i_L, v_C]` (the paper's (1a) prints `di_L/dt` in the state vector:
a typo). With `R = R_nom + Delta(t)`:

    di_L/dt = -(R_L + R R_C/(R+R_C))/L i_L - R/(L (R+R_C)) v_C
              - (R_M i_L - V_in - V_D)/L u - V_D/L
    dv_C/dt = R/(C (R+R_C)) i_L - 1/(C (R+R_C)) v_C
    v_o(t)  = c(R)^T x(t) + zeta v_o(t - tau(t)),   c(R) = [R R_C, R] / (R+R_C)

`Delta(t) = 0.52 sin(2 pi t / 3)`, `tau(t) = 1e-2 (1 + sin 10 t)`, `zeta = 0.1`.
The nominal model (1a) is `uncertainty=False, delay=False`.

Two integrators over each hold interval:

* ``zoh`` (default): `u` is constant and `R` is frozen at mid-interval (its
  period is 3 s), so `dx/dt = A x + b` is affine-linear and the exact step is
  `x(t+h) = x_ss + e^{A h} (x(t) - x_ss)`, `x_ss = -A^{-1} b`, with the 2x2
  exponential in closed form; compiled together with the delayed output into
  one call (`kernels.buck_step`: the arithmetic of interpreted Python to the
  last bit, several times faster).
* ``solve_ivp``: scipy's `solve_ivp` with `R(t)` varying continuously; the
  reference that tests compare against.

Both feed the same history of `w = c(R)^T x` (spacing `history_dt`, not tied
to `Ts`, so accuracy does not depend on the controller's period) from which
`DelayedOutput` evaluates the delayed term.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .. import arguments as arg
from ..echo import DelaySchedule
from .base import Plant, history_points, history_size, measurement_rng
from .delay import DelayedOutput, unrolled_terms

INTEGRATORS = ("zoh", "solve_ivp")


@dataclass(frozen=True)
class BuckParams:
    """Circuit and disturbance parameters (Section 2 of the paper)."""

    L: float = 98.58e-6  # inductance [H]
    C: float = 202.5e-6  # capacitance [F]
    R_nom: float = 6.0  # nominal load R-bar [Ohm]
    R_L: float = 48.5e-3  # inductor resistance [Ohm]
    R_C: float = 162e-3  # capacitor series resistance [Ohm]
    R_M: float = 0.27  # MOSFET on-resistance [Ohm]
    V_in: float = 30.0  # supply [V]
    V_D: float = 0.82  # diode forward voltage [V]
    delta_amp: float = 0.52  # amplitude of Delta(t) [Ohm]
    delta_period: float = 3.0  # period of Delta(t) [s]
    zeta: float = 0.1  # gain of the delayed output term
    tau0: float = 1e-2  # tau(t) = tau0 (1 + sin(tau_omega t)) [s]
    tau_omega: float = 10.0  # [rad/s]

    def check(self) -> None:
        for f in dataclasses.fields(self):
            arg.number(getattr(self, f.name), f.name)
        for name in ("L", "C", "R_nom", "V_in", "delta_period"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0 (got {getattr(self, name)})")
        for name in ("R_L", "R_C", "R_M", "V_D", "delta_amp", "tau0"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"{name} must be >= 0 (got {getattr(self, name)})")
        if self.delta_amp >= self.R_nom:
            raise ValueError("delta_amp must be below R_nom (the load must stay positive)")
        if not 0.0 <= self.zeta < 1.0:
            raise ValueError(f"zeta must lie in [0, 1) (got {self.zeta})")


class BuckConverter(Plant):
    """The paper's buck converter behind the `Plant` interface.

    Keyword arguments beyond the listed ones override `BuckParams` fields.
    """

    state_names = ("i_L", "v_C")
    output_name = "v_o"
    input_scale = 1.0  # the paper's S_u = 1
    output_scale = 24.0  # the paper's S_y = 1/24
    time_scale = 0.0125  # 2 % settling after a step from rest, the echo at tau(0) = 10 ms included (about 12 ms)

    def __init__(
        self,
        Ts: float = 1e-4,
        *,
        integrator: str = "zoh",
        uncertainty: bool = True,
        delay: bool = True,
        noise_std: float = 0.0,
        seed: int | None = None,
        history_dt: float = 2.5e-5,
        delay_rtol: float = 1e-9,
        x0: Sequence[float] = (0.0, 0.0),
        ivp_method: str = "DOP853",
        ivp_rtol: float = 1e-12,
        ivp_atol: float = 1e-12,
        load_step: tuple[float, float] | None = None,
        vin_step: tuple[float, float] | None = None,
        params: BuckParams | None = None,
        **overrides: float,
    ) -> None:
        super().__init__(Ts)
        arg.choice(integrator, "integrator", INTEGRATORS)
        uncertainty, delay = arg.flag(uncertainty, "uncertainty"), arg.flag(delay, "delay")
        noise_std, seed = arg.nonnegative(noise_std, "noise_std"), arg.seed(seed, optional=True)
        arg.positive(history_dt, "history_dt")
        arg.within(delay_rtol, "delay_rtol", 0.0, 1.0, closed=(False, False))
        x0 = arg.pair(x0, "x0", "two numbers [i_L, v_C]")
        for name, tol in (("ivp_rtol", ivp_rtol), ("ivp_atol", ivp_atol)):
            arg.positive(tol, name)
        arg.instance(ivp_method, "ivp_method", str, "the name of a solve_ivp method")
        params = arg.instance(params, "params", BuckParams | None, "a BuckParams or None") or BuckParams()
        unknown = set(overrides) - {f.name for f in dataclasses.fields(BuckParams)}
        if unknown:
            raise ValueError(f"unknown BuckConverter parameter(s): {sorted(unknown)}")
        self.p = dataclasses.replace(params, **overrides)
        self.p.check()
        self.integrator = integrator
        self.uncertainty = bool(uncertainty)
        self.delay = bool(delay)
        self.zeta = self.p.zeta if self.delay else 0.0
        self.noise_std = float(noise_std)
        self.seed = seed
        self.x0 = (float(x0[0]), float(x0[1]))
        # changes the identification data never saw (the mismatch scenario): (time, new value)
        for name, step in (("load_step", load_step), ("vin_step", vin_step)):
            if step is not None:
                at, value = arg.pair(step, name, "[time >= 0, value > 0]")
                arg.require(at >= 0 and value > 0, name, "[time >= 0, value > 0]", list(step))
        self.load_step = None if load_step is None else (float(load_step[0]), float(load_step[1]))
        self.vin_step = None if vin_step is None else (float(vin_step[0]), float(vin_step[1]))
        self.ivp = {"method": ivp_method, "rtol": ivp_rtol, "atol": ivp_atol}
        # fine history grid: an integer number of points per period
        self.n_sub = history_points(self.Ts, history_dt)
        self.h = self.Ts / self.n_sub
        # the unrolled chain reaches back at most n_terms * tau_max (refused before it is allocated)
        history_size(unrolled_terms(self.zeta, delay_rtol) * 2.0 * self.p.tau0, self.Ts, history_dt, self.n_sub)
        self._hist = DelayedOutput(self.h, self.zeta, self.tau, tau_max=2.0 * self.p.tau0, rtol=delay_rtol)
        if integrator == "zoh":
            from . import kernels  # here: numba loads with the first plant, not with the configuration's schema

            self._kernel = kernels.buck_step
            par = np.zeros(kernels.N_PAR)
            par[[kernels.P_L, kernels.P_C, kernels.P_R_L, kernels.P_R_C, kernels.P_R_M, kernels.P_V_D]] = (
                self.p.L, self.p.C, self.p.R_L, self.p.R_C, self.p.R_M, self.p.V_D)  # fmt: skip
            par[[kernels.P_H, kernels.P_ZETA, kernels.P_TAU0, kernels.P_TAU_OMEGA]] = (
                self.h, self.zeta, self.p.tau0, self.p.tau_omega)  # fmt: skip
            self._par = par
        self.reset()

    # -- time-varying parameters -------------------------------------------------
    def load(self, t: float) -> float:
        """`R(t) = R_nom + Delta(t)` (just `R_nom` without uncertainty; `R_nom` steps with `load_step`)."""
        p = self.p
        R = p.R_nom if self.load_step is None or t < self.load_step[0] else self.load_step[1]
        if not self.uncertainty:
            return R
        return R + p.delta_amp * math.sin(2.0 * math.pi * t / p.delta_period)

    def vin(self, t: float) -> float:
        """Supply voltage `V_in(t)` (steps with `vin_step`)."""
        return self.p.V_in if self.vin_step is None or t < self.vin_step[0] else self.vin_step[1]

    def tau(self, t: float) -> float:
        """Output delay `tau(t)` [s]."""
        return self.p.tau0 * (1.0 + math.sin(self.p.tau_omega * t))

    def output_delay(self) -> DelaySchedule | None:
        """`tau(t)` as a schedule, where the delayed term is on."""
        return DelaySchedule(self.p.tau0, self.p.tau0, self.p.tau_omega) if self.zeta != 0 else None

    # -- model pieces --------------------------------------------------------------
    def system(self, R: float, u: float, V_in: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """`A(R, u)`, `b(u)` of `dx/dt = A x + b` for a constant input `u`."""
        p = self.p
        V_in = p.V_in if V_in is None else V_in
        den = R + p.R_C
        A = np.array(
            [
                [-(p.R_L + R * p.R_C / den) / p.L - p.R_M * u / p.L, -R / (p.L * den)],
                [R / (p.C * den), -1.0 / (p.C * den)],
            ]
        )
        b = np.array([((V_in + p.V_D) * u - p.V_D) / p.L, 0.0])
        return A, b

    def output_map(self, R: float) -> np.ndarray:
        """`c(R)` with `w = c(R)^T x`, the undelayed part of `v_o`."""
        den = R + self.p.R_C
        return np.array([R * self.p.R_C / den, R / den])

    def f(self, t: float, x: np.ndarray, u: float) -> np.ndarray:
        """Right-hand side `dx/dt` of eq. (1b) at time `t` (continuous `R(t)`)."""
        A, b = self.system(self.load(t), u, self.vin(t))
        return A @ x + b

    def steady_output(self, u: np.ndarray | float, R: float | None = None) -> np.ndarray | float:
        """DC output for a constant input: `v_C = R((V_in+V_D)u - V_D)/(R + R_L + R_M u)`,
        `v_o = v_C / (1 - zeta)`."""
        p = self.p
        R = p.R_nom if R is None else R
        v_c = R * ((p.V_in + p.V_D) * np.asarray(u) - p.V_D) / (R + p.R_L + p.R_M * np.asarray(u))
        return v_c / (1.0 - self.zeta)

    def steady_input(self, y: np.ndarray | float, R: float | None = None) -> np.ndarray | float:
        """Inverse of `steady_output`: the duty ratio that holds `v_o = y`."""
        p = self.p
        R = p.R_nom if R is None else R
        v_c = np.asarray(y) * (1.0 - self.zeta)
        return (v_c * (R + p.R_L) + R * p.V_D) / (R * (p.V_in + p.V_D) - v_c * p.R_M)

    # -- Plant interface -------------------------------------------------------------
    @property
    def t(self) -> float:
        return self._k * self.Ts

    @property
    def state(self) -> tuple[float, float]:
        return (self._x1, self._x2)

    def reset(self) -> float:
        self._k = 0
        self._x1, self._x2 = self.x0
        c1, c2 = self.output_map(self.load(0.0))
        self._w = float(c1 * self._x1 + c2 * self._x2)
        self._hist.reset(self._w)
        self._rng = measurement_rng(self.seed)
        return self.measured(self._w, self._rng)

    def step(self, u: float) -> float:
        u, k, hist = float(u), self._k, self._hist
        if self.integrator == "zoh":  # R (and V_in) frozen at mid-interval
            t_mid = (k + 0.5) * self.Ts
            R = self.load(t_mid)
            V_in = self.vin(t_mid) if self.vin_step is not None else self.p.V_in
            v, self._x1, self._x2, self._w = self._kernel(
                self._par, hist.buf, hist.newest, self.n_sub, hist.n_terms, u, R, V_in, (k + 1) * self.Ts, self._x1,
                self._x2)  # fmt: skip
            hist.newest += self.n_sub
            self._k = k + 1
            return self.measured(v, self._rng)
        self._step_ivp(u)
        self._k = k + 1
        v = hist.output(self._k * self.Ts, self._w) if self.zeta else self._w
        return self.measured(v, self._rng)

    def _step_ivp(self, u: float) -> None:
        """Reference step: `solve_ivp` with continuous `R(t)` and dense output."""
        from scipy.integrate import solve_ivp  # here: the configuration's schema imports this module

        k, n, hist = self._k, self.n_sub, self._hist
        t0, t1 = k * self.Ts, (k + 1) * self.Ts
        x = np.array([self._x1, self._x2])
        sol = solve_ivp(self.f, (t0, t1), x, args=(u,), dense_output=True, **self.ivp)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed at t = {t0:.6g} s: {sol.message}")
        hist.set_right_slope(self._w_dot(t0, x, u))
        for j in range(1, n + 1):
            tj = (k * n + j) * self.h
            xj = sol.y[:, -1] if j == n else sol.sol(tj)
            hist.append(float(self.output_map(self.load(tj)) @ xj), self._w_dot(tj, xj, u))
        self._x1, self._x2 = float(sol.y[0, -1]), float(sol.y[1, -1])
        self._w = float(self.output_map(self.load(t1)) @ sol.y[:, -1])

    def _w_dot(self, t: float, x: np.ndarray, u: float) -> float:
        """`dw/dt = c'(R) R'(t) x + c(R) dx/dt` with continuous `R(t)`."""
        p = self.p
        R = self.load(t)
        dR = 0.0
        if self.uncertainty:
            omega = 2.0 * math.pi / p.delta_period
            dR = p.delta_amp * omega * math.cos(omega * t)
        dc = np.array([p.R_C**2, p.R_C]) / (R + p.R_C) ** 2
        return float(dR * (dc @ x) + self.output_map(R) @ self.f(t, x, u))
