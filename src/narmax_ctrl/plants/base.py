"""The `Plant` interface every simulated process implements.

Index convention (see docs/interpretation.md): the input `u_k` is held on
`[t_k, t_{k+1})` and `y_k` is the output sampled at `t_{k+1} = (k+1) Ts`, the
first sample that `u_k` affects.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from .. import arguments as arg
from ..echo import DelaySchedule


@dataclass(frozen=True)
class SimResult:
    """An open-loop simulation: `y[k]` and `x[k]` are sampled at `t[k] = (k+1) Ts`."""

    t: np.ndarray  # (N,)
    u: np.ndarray  # (N,) input held on [t[k] - Ts, t[k])
    y: np.ndarray  # (N,) measured output
    x: np.ndarray  # (N, n_states)


#: the tag of a plant's measurement-noise stream (`measurement_rng`)
MEASUREMENT_STREAM = 0x6E6F697365  # "noise"


def measurement_rng(seed: int | None) -> np.random.Generator:
    """The generator of a plant's measurement noise for the run seed `seed` (None: unseeded).

    The offline stage draws its excitation from `default_rng(seed)`; noise drawn from that same stream
    would be a function of the bits that chose the input's levels, so the record's noise would not be
    independent of its input (it failed the input-residual correlation tests on two seeds of five). The
    noise gets a stream of its own, `SeedSequence([seed, MEASUREMENT_STREAM])`.
    """
    return np.random.default_rng(None if seed is None else [int(seed), MEASUREMENT_STREAM])


#: a plant's internal history may have at most this many points per period (finer only costs time)
MAX_HISTORY_PER_PERIOD = 10_000


def history_points(Ts: float, history_dt: float) -> int:
    """The whole number of history points per period `Ts` for a spacing of at most `history_dt`."""
    arg.positive(history_dt, "history_dt")
    n = max(1, math.ceil(Ts / history_dt - 1e-9))
    if n > MAX_HISTORY_PER_PERIOD:
        raise ValueError(
            f"history_dt = {history_dt:g} s gives {n:.3g} history points per period Ts = {Ts:g} s; at most "
            f"{MAX_HISTORY_PER_PERIOD:,} are allowed (history_dt >= {Ts / MAX_HISTORY_PER_PERIOD:g})"
        )
    return n


#: a plant's output history may hold at most this many points (about 120 MB of float64 for the buck)
MAX_HISTORY_POINTS = 5_000_000


def history_size(span: float, Ts: float, history_dt: float, n_sub: int) -> int:
    """Points of a history that reaches `span` seconds back on the grid `Ts / n_sub`; refused above the cap.

    The message names `Ts` when the grid is the period itself (`n_sub = 1`), else `history_dt`.
    """
    h = Ts / n_sub
    n = span / h  # a float: 1e-300 s would overflow an index
    if n > MAX_HISTORY_POINTS:
        key, value = ("Ts", Ts) if n_sub == 1 else ("history_dt", history_dt)
        raise ValueError(
            f"{key} = {value:g} s: the output history reaches {span:.3g} s back, {n:.3g} points of {h:.3g} s; at "
            f"most {MAX_HISTORY_POINTS:,} are allowed ({key} >= about {span / MAX_HISTORY_POINTS:.3g} s)"
        )
    return math.ceil(n)


class Plant(ABC):
    """A sampled continuous-time process driven through a zero-order hold."""

    #: names of the entries of `state`, for logs and figures
    state_names: tuple[str, ...] = ()
    output_name: str = "y"
    #: the plant's scales, where it knows them (None: the offline stage derives them, `offline.scales`):
    #: a typical input and output magnitude (the scalers are their inverses) and the output's settling
    #: time after an input step [s] (the excitation's holds and blocks are multiples of it)
    input_scale: float | None = None
    output_scale: float | None = None
    time_scale: float | None = None
    #: the standard deviation of the measurement noise on the output, where the plant adds it (the offline
    #: stage does not read it: it learns from the record alone)
    noise_std: float = 0.0
    #: the last output before its measurement noise, where the plant adds noise (None: the output is noise-free)
    noise_free_output: float | None = None

    def __init__(self, Ts: float) -> None:
        self.Ts = arg.positive(Ts, "Ts")

    def measured(self, v: float, rng: np.random.Generator) -> float:
        """The output `v` as the sensor gives it: with `noise_std` of noise drawn from `rng` (`measurement_rng`),
        `v` itself kept as `noise_free_output`."""
        if not self.noise_std:
            return v
        self.noise_free_output = v
        return v + self.noise_std * float(rng.standard_normal())

    @abstractmethod
    def reset(self) -> float:
        """Return to the initial state at `t = 0`; returns the output at `t = 0`."""

    @abstractmethod
    def step(self, u: float) -> float:
        """Hold `u` for one period `Ts`; return the output at the end of it."""

    @property
    @abstractmethod
    def t(self) -> float:
        """Current time [s]."""

    @property
    @abstractmethod
    def state(self) -> tuple[float, ...]:
        """Current state `x(t)`."""

    def output_delay(self) -> DelaySchedule | None:
        """The delay schedule of a delayed self-term `zeta y(t - tau(t))` in the output, where the plant has
        one and knows it (`model.echo: plant` gives it to the model, `models.echo`); None otherwise."""
        return None

    def steady_input(self, y: np.ndarray | float) -> np.ndarray | float:
        """Constant input that holds output `y` at steady state (optional)."""
        raise NotImplementedError(f"{type(self).__name__} has no steady-state inverse")

    def simulate(self, u_sequence: np.ndarray, reset: bool = True) -> SimResult:
        """Apply `u_sequence` one period each (from rest when `reset`)."""
        u = arg.array(u_sequence, "u_sequence", min_size=0)
        if reset:
            self.reset()
        k0 = round(self.t / self.Ts)
        y = np.empty(u.size)
        x = np.empty((u.size, len(self.state)))
        for k, uk in enumerate(u):
            y[k] = self.step(float(uk))
            x[k] = self.state
        t = (k0 + 1 + np.arange(u.size)) * self.Ts
        return SimResult(t=t, u=u, y=y, x=x)
