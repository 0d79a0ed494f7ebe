"""`Echo`: the plant's delayed self-term `zeta v_o(t - tau(t))` of eq. (1b), carried by the model.

A black-box model cannot follow an echo whose delay sweeps 0-200 samples (docs/identification.md, "the floor").
Given the delay schedule, the echo is one coefficient: the model's core (network or polynomial) describes
the undelayed output `w_k = y_k - zeta y(t_k - tau(t_k))`, the output between samples interpolated
linearly, and the echo maps the core's predictions back to the output. `estimate_zeta` finds the
coefficient by variable projection; the schedule comes from the plant (`Plant.output_delay`, `model.echo: plant`)
or from the record (`offline.echo_estimate`, `model.echo: estimate`).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

#: `estimate_zeta` looks for the coefficient in `[-ZETA_MAX, ZETA_MAX]`, first on a grid of `ZETA_GRID` points
ZETA_MAX, ZETA_GRID = 0.98, 99


@dataclass(frozen=True)
class DelaySchedule:
    """`tau(t) = tau0 + tau1 sin(omega t + phi)` [s], `t` from the plant's start (a fixed delay: `tau1 = 0`)."""

    tau0: float
    tau1: float = 0.0
    omega: float = 0.0
    phi: float = 0.0

    def __post_init__(self) -> None:
        values = (self.tau0, self.tau1, self.omega, self.phi)
        if not all(math.isfinite(v) for v in values) or self.tau0 - abs(self.tau1) < 0:
            raise ValueError(f"delay schedule: need finite values with tau0 >= |tau1| (got {values})")

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        return self.tau0 + self.tau1 * np.sin(self.omega * np.asarray(t, dtype=float) + self.phi)

    @property
    def max(self) -> float:
        return self.tau0 + abs(self.tau1)


@dataclass(frozen=True)
class Echo:
    """`y_k = w_k + zeta y(t_k - tau(t_k))` on the sample grid of period `Ts`."""

    zeta: float
    schedule: DelaySchedule
    Ts: float

    def __post_init__(self) -> None:
        if not (abs(self.zeta) < 1 and self.Ts > 0):
            raise ValueError(f"echo: need |zeta| < 1 and Ts > 0 (got zeta {self.zeta}, Ts {self.Ts})")

    @property
    def span(self) -> int:
        """How many samples back the echo reaches (the history it needs)."""
        return math.floor(self.schedule.max / self.Ts) + 2

    def taps(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """For samples at times `t`: `(j, f)` with `y(t - tau(t)) = (1 - f) y_{i-j} + f y_{i-j-1}`."""
        a = np.maximum(np.asarray(self.schedule(t), dtype=float) / self.Ts, 0.0)  # tau0 >= |tau1|: only rounding
        j = np.floor(a)
        return j.astype(np.int64), a - j

    def echoes(self, y: np.ndarray, t: np.ndarray) -> np.ndarray:
        """`y(t_i - tau(t_i))` of every sample (`y` at times `t`); NaN where it reaches before the first."""
        y = np.asarray(y, dtype=float)
        i = np.arange(len(y))
        j, f = self.taps(t)
        a, b = i - j, i - j - 1
        ok = b >= 0
        out = np.full(len(y), np.nan)
        out[ok] = (1.0 - f[ok]) * y[a[ok]] + f[ok] * y[b[ok]]
        return out

    def remove(self, y: np.ndarray, t: np.ndarray) -> np.ndarray:
        """The undelayed output `w = y - zeta y(t - tau(t))` of a record (NaN where the echo is unknown)."""
        return np.asarray(y, dtype=float) - self.zeta * self.echoes(y, t)

    def outputs(self, w_hat: np.ndarray, y: np.ndarray, t: np.ndarray, rows: np.ndarray, free: bool) -> np.ndarray:
        """The outputs that the core's predictions `w_hat` (one per row of `rows`, ascending sample indices)
        give: the echo from the measured `y` (one-step) or from these outputs themselves where they are
        predicted (`free`, a free run (30) from the measured samples before). Where the delay is under one
        period the echo holds the predicted sample itself: `y_i (1 - zeta (1 - f)) = w_i + zeta f y_{i-1}`."""
        out = np.array(y, dtype=float)
        rows = np.asarray(rows, dtype=np.int64)
        j, f = self.taps(np.asarray(t, dtype=float)[rows])
        z = self.zeta
        for n, i in enumerate(rows):
            src = out if free else y
            if j[n] == 0:
                out[i] = (w_hat[n] + z * f[n] * src[i - 1]) / (1.0 - z * (1.0 - f[n]))
            else:
                out[i] = w_hat[n] + z * ((1.0 - f[n]) * src[i - j[n]] + f[n] * src[i - j[n] - 1])
        return out[rows]

    def as_dict(self) -> dict[str, Any]:
        return {"zeta": self.zeta, **asdict(self.schedule), "Ts": self.Ts}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Echo:
        schedule = DelaySchedule(float(d["tau0"]), float(d["tau1"]), float(d["omega"]), float(d.get("phi", 0.0)))
        return cls(float(d["zeta"]), schedule, float(d["Ts"]))


def estimate_zeta(u: np.ndarray, y: np.ndarray, t: np.ndarray, schedule: DelaySchedule, Ts: float,
                  u_lags: tuple[int, ...], y_lags: tuple[int, ...], rows: np.ndarray) -> float:  # fmt: skip
    """The echo's coefficient on the sample indices `rows`, by variable projection: for a trial `zeta` the
    undelayed output `w = y - zeta y(t - tau(t))` is regressed on its own lags `y_lags`, the input lags
    `u_lags` and a constant; `zeta` minimises that regression's residual (a grid over `(-1, 1)`, then Brent's
    method around its best point). Rows whose echo falls within one period are left out: there the echo
    holds `y_i` itself."""
    from scipy.optimize import minimize_scalar  # on use: the configuration check reads `DelaySchedule`

    unit = Echo(0.0, schedule, Ts)
    E = unit.echoes(y, t)
    j, _ = unit.taps(t)
    rows = np.asarray(rows, dtype=np.int64)
    m = max(*u_lags, *y_lags)
    rows = rows[(j[rows] >= 1) & (rows - m - unit.span >= 0)]
    if rows.size < 10 * (1 + len(u_lags) + 2 * len(y_lags)):
        raise ValueError(f"echo: too few samples ({rows.size}) to estimate zeta")
    inputs = [u[rows - i] for i in u_lags] + [np.ones(rows.size)]
    y_at, e_at = (np.stack([a[rows - k] for k in (0, *y_lags)], -1) for a in (y, E))

    def rss(zeta: float) -> float:
        w = y_at - zeta * e_at  # w at the rows, then at its lags
        A = np.column_stack([*inputs, w[:, 1:]])
        r = w[:, 0] - A @ np.linalg.lstsq(A, w[:, 0], rcond=None)[0]
        return float(r @ r)

    grid = np.linspace(-ZETA_MAX, ZETA_MAX, ZETA_GRID)
    i = int(np.argmin([rss(z) for z in grid]))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    return float(minimize_scalar(rss, bounds=(lo, hi), method="bounded", options={"xatol": 1e-7}).x)
