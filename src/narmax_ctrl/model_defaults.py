"""The defaults of the trainable models' constructors (`NarxPlant`, `FuzzyController`), without torch: the
constructors and the configuration schema read them from here, so each is stated once."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class NarxDefaults:
    """`NarxPlant`: the regressor of eq. (28) and the 5-8-1 network."""

    u_lags: tuple[int, ...] = (0, 1, 3)
    y_lags: tuple[int, ...] = (1, 2)
    hidden: int = 8
    activation: str = "tanh"


@dataclass(frozen=True)
class FuzzyDefaults:
    """`FuzzyController`: eqs. (6a), (7), (8)."""

    p: int = 2  # output lags of the data vector
    q: int = 3  # input lags
    n: int = 3  # fuzzy inputs z = C d
    M: int = 5  # rules
    width_floor: float = 0.05


NARX = NarxDefaults()
FUZZY = FuzzyDefaults()
