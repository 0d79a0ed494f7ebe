"""The `Controller` interface and what it observes each period."""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

from .. import arguments as arg


class Observation(NamedTuple):
    """What a digital controller knows at the start of period `k` (at `t_k = k Ts`).

    `r` is the target for the next output sample (`r_k = r(t_{k+1})`), `y_prev`
    the latest measured output `y_{k-1} = v_o(t_k)`, `x` the measured state
    `x(t_k)`, `u_prev` the input applied on the previous period (after
    saturation).
    """

    k: int
    t: float
    r: float
    r_prev: float
    y_prev: float
    x: tuple[float, ...]
    u_prev: float


class Controller(ABC):
    """A discrete controller: `step(obs) -> u_k` once per period `Ts`."""

    #: names of the internal signals recorded after every step (see `signals`)
    signal_names: tuple[str, ...] = ()
    #: the plant state `obs.x` this controller reads, by name and in order (the plant's `state_names` must be
    #: these; `build.controller` refuses another plant before the run); () for a controller that reads none
    reads_state: tuple[str, ...] = ()

    def __init__(self, Ts: float) -> None:
        self.Ts = arg.positive(Ts, "Ts")

    @abstractmethod
    def reset(self) -> None:
        """Clear every internal state."""

    @abstractmethod
    def step(self, obs: Observation) -> float:
        """The input to hold over `[t_k, t_{k+1})` (before saturation)."""

    def signals(self) -> tuple[float, ...]:
        """Values of `signal_names` after the latest step."""
        return ()

    def summary(self) -> dict[str, float | int]:
        """Run statistics for `metrics.json` (counts of events, final parameters...)."""
        return {}
