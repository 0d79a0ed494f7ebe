"""What the numbered steps of one Case 3 period (`case3.AdaptivePredictive.step`) hand each other."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(slots=True)
class Period:
    """What the controller knows at the start of period `k` (after the echo filter, where the model carries one)."""

    y1: float  # y_{k-1}, measured
    r_k: float  # this period's target
    r1: float  # r_{k-1}
    yh1: float  # yhat_{k-1}, the model's prediction of y_{k-1}
    started: bool  # a period ran before this one
    noise: float  # the measurement noise's estimate (std of the error's differences / sqrt 2)
    zone: float  # the dead zone's factor on Theorem 4's rate
    quiet: bool  # learning pauses (learn_band, jump_hold)


@dataclass(slots=True)
class Feedforward:
    """Step 3's `u_F` (31), its gradients in its inputs `d` and in `W_C`, `d`, and `u_{k-1}` recomputed with the
    updated `W_C` (None: no Theorem 3 update this period)."""

    u_F: float
    gd: np.ndarray
    gth: np.ndarray
    d: np.ndarray
    u_prev: float | None


@dataclass(slots=True)
class Predictive:
    """Step 4's predictive term `u_X` and the switch `s` (1: `u_X` applied)."""

    u_X: float
    s: int
