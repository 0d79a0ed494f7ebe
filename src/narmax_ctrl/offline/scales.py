"""What the offline stage must know of a plant's scale: from the plant where it says, else derived.

- input scale (the scaler `S_u` is its inverse; excitation amplitudes are multiples of it): the plant's
  `input_scale`, else the span of the scenario's input bounds;
- output scale (`S_y` its inverse): the plant's `output_scale`, else twice the reference's largest magnitude;
- time scale (the excitation's holds and blocks are multiples of it): the plant's `time_scale`, else the
  2 % settling time of the output after an input step, measured by a probe (`settling_time`).

So a plug-in plant needs nothing beyond its class: the buck converter states the paper's scales.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..config import ConfigError, ExcitationCfg, ModelCfg
from ..plants import Plant
from ..plants.guard import Guarded
from ..records import Record

log = logging.getLogger(__name__)

#: a probe holds each of its two input levels this many periods
PROBE_STEPS = 5_000
#: settled: within this fraction of the step's size from the final value
SETTLE_BAND = 0.02
#: derived durations are rounded to this many significant digits (so 8 x 12.5 ms is 0.1 s exactly)
SIGNIFICANT = 12


@dataclass(frozen=True)
class Scales:
    input: float
    output: float


def _round(x: float) -> float:
    return float(f"{x:.{SIGNIFICANT}g}")


def scales(plant: Plant, r: np.ndarray, u_bounds: tuple[float, float]) -> Scales:
    """The plant's input and output scales (`r`: one period of the reference)."""
    u_in = plant.input_scale or (u_bounds[1] - u_bounds[0])
    peak = float(np.max(np.abs(r))) if np.size(r) else 0.0
    y_out = plant.output_scale or (2.0 * peak if peak > 0 else 1.0)
    return Scales(float(u_in), float(y_out))


def record_scales(records: Sequence[Record]) -> Scales:
    """Scales of measured records (no plant to ask): the largest input and twice the largest output magnitude."""
    u_peak = max(float(np.max(np.abs(r.u))) for r in records)
    y_peak = max(float(np.max(np.abs(r.y))) for r in records)
    return Scales(u_peak if u_peak > 0 else 1.0, 2.0 * y_peak if y_peak > 0 else 1.0)


def model_scalers(c: ModelCfg, s: Scales) -> ModelCfg:
    """The model settings with `S_u`, `S_y` filled in where left null."""
    return dataclasses.replace(c, S_u=c.S_u if c.S_u is not None else 1.0 / s.input,
                               S_y=c.S_y if c.S_y is not None else 1.0 / s.output)  # fmt: skip


def settling_time(plant: Plant, u0: float, u1: float, steps: int = PROBE_STEPS, hold: int = PROBE_STEPS) -> float:
    """2 % settling time [s] of the output after a step from `u0` (held `hold` periods from rest) to `u1`
    (held `steps` periods). A fault of the plant is a `PlantError`."""
    probe = Guarded(plant, f", in the offline stage's step probe from u = {u0:g} to {u1:g}")
    y0 = probe.reset()
    res = probe.simulate(np.r_[np.full(hold, u0), np.full(steps, u1)], reset=False)
    y = res.y[hold - 1 :] if hold > 0 else np.r_[y0, res.y]
    final = float(np.mean(y[-max(1, steps // 20) :]))
    size = abs(final - y[0])
    if size == 0:
        raise ConfigError(f"plant {type(plant).__name__}: the step probe from u = {u0:g} to {u1:g} gave a constant "
                          "output; set the excitation's durations in seconds "
                          "(offline.excitation.block_s, ...)")  # fmt: skip
    outside = np.flatnonzero(np.abs(y - final) > SETTLE_BAND * size)
    k = int(outside[-1]) + 1 if outside.size else 1
    if k >= steps - steps // 20:
        log.warning("the step probe did not settle within %d periods; the time scale may be too short", steps)
    return k * plant.Ts


def time_scale(plant: Plant, levels: tuple[float, float]) -> float:
    """The plant's `time_scale`, else its settling time between the two excitation levels."""
    if plant.time_scale:
        return float(plant.time_scale)
    lo, hi = levels
    T = settling_time(plant, lo + 0.25 * (hi - lo), lo + 0.75 * (hi - lo))
    log.info("time scale of %s from a step probe: %.4g s", type(plant).__name__, T)
    return T


def excitation_seconds(c: ExcitationCfg, T: float, s: Scales) -> ExcitationCfg:
    """The excitation with its durations in seconds and its amplitudes in input units."""

    def sec(given: float | None, multiple: float) -> float:
        return given if given is not None else _round(multiple * T)

    return dataclasses.replace(
        c, block_s=sec(c.block_s, c.block), slow_hold_min_s=sec(c.slow_hold_min_s, c.slow_hold_min),
        slow_hold_max_s=sec(c.slow_hold_max_s, c.slow_hold_max), lp_tau_s=sec(c.lp_tau_s, c.lp_tau),
        fast_amp=None if c.fast_amp is None else _round(c.fast_amp * s.input), margin=_round(c.margin * s.input),
    )  # fmt: skip
