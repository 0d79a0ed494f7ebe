"""Step 1 of the offline stage: excite the plant, check condition (27) and the input coverage, build regressors."""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from .. import correlation, data, excitation, limits
from ..config import ConfigError, ExcitationCfg, ModelCfg
from ..echo import Echo, estimate_zeta
from ..models.kinds import kind_of
from ..plants import Plant
from ..plants.guard import Guarded, reference_values
from ..records import Record, despike
from ..signals import Reference
from . import echo_estimate, scales
from .settings import OfflineSettings

log = logging.getLogger(__name__)

PARTS = ("train", "val", "test")


def model_lags(c: ModelCfg) -> data.Lags:
    """The regressors Step 1 builds for the model of `c.kind` (`PlantKind.lags`)."""
    return kind_of(c.kind).lags(c)


def check_data_size(n_samples: float, lags: data.Lags, what: str, advice: str) -> None:
    """Refuse a record whose data would not fit: the record, its regressors (float64 and a float32 copy) and
    the split's tensors, estimated before any is allocated."""
    n_in = len(lags.u) + len(lags.y)
    limits.check_memory(n_samples * (4 * 8.0 + n_in * (8.0 + 2 * 4.0)), what, "identification data", advice)


def excitation_signal(c: ExcitationCfg, rng: np.random.Generator, Ts: float, levels: tuple[float, float]) -> np.ndarray:
    """The excitation of `c` (durations in seconds, `scales.excitation_seconds`) between `levels`."""
    lo, hi = levels
    params: dict[str, Any] = {"lo": lo, "hi": hi}
    if c.kind == "blocks":
        params |= {k: getattr(c, k) for k in ("block_s", "fast_hold_min", "fast_hold_max", "fast_amp",
                                              "slow_hold_min_s", "slow_hold_max_s", "lp_tau_s")}  # fmt: skip
    elif c.kind == "aprbs":
        params |= {"hold_min": c.hold_min, "hold_max": c.hold_max}
    elif c.kind == "multisine":
        params |= {"f_min": c.f_min, "f_max": c.f_max, "n_freqs": c.n_freqs}
    elif c.kind == "chirp":
        params |= {"f0": c.f_min, "f1": c.f_max}
    try:
        return excitation.make(c.kind, rng, c.n_samples, Ts, **params)
    except ValueError as exc:
        raise ConfigError(f"excitation: {exc}") from exc


def tensors(arrays: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    return {k: torch.as_tensor(v, dtype=torch.float32) for k, v in arrays.items()}


def split_parts(n: int, fractions: list[float]) -> dict[str, slice]:
    """Train / validation / test slices of `n` rows, in time order."""
    return dict(zip(PARTS, data.split(n, fractions), strict=True))


def check_test_part(parts: dict[str, slice]) -> None:
    """The test part must be long enough for the correlation tests train-offline runs on it."""
    n = parts["test"].stop - parts["test"].start
    if n <= 2 * correlation.DEFAULT_MAX_LAG:
        raise ConfigError(
            f"offline.data: the test part has {n} rows, too few for the correlation tests (lags up to "
            f"{correlation.DEFAULT_MAX_LAG}): use a longer record or a larger test share of offline.data.split"
        )


def reference_period(reference: Reference, Ts: float, n_samples: int) -> np.ndarray:
    """One period of the reference on the sample grid (the whole excitation's length if aperiodic)."""
    period = reference.period or n_samples * Ts
    return reference_values(reference, np.arange(1, round(period / Ts) + 1) * Ts)


def needed_inputs(plant: Plant, r: np.ndarray) -> np.ndarray | None:
    """The steady inputs the reference needs, or None for a plant without a steady-state inverse."""
    try:
        return np.asarray(Guarded(plant).steady_input(r), dtype=float)
    except NotImplementedError:
        return None


@dataclass
class IdentificationData:
    """The record of Step 1 and the model's regressors, split in time order."""

    u: np.ndarray  # the records one after the other (no regressor spans two)
    y: np.ndarray
    r: np.ndarray  # one period of the reference the data were checked against (empty for measured records)
    u_needed: np.ndarray | None
    levels: tuple[float, float]
    report: data.ExcitationReport | None  # condition (27) (None for measured records)
    lags: data.Lags
    X: np.ndarray
    Y: np.ndarray
    k: np.ndarray
    parts: dict[str, slice]
    Xs: dict[str, torch.Tensor]
    Ys: dict[str, torch.Tensor]
    #: the output samples `data.despike` replaced, by record (0-based; measured records only)
    despiked: dict[str, list[int]] = dataclasses.field(default_factory=dict)
    #: with `model.echo`: the echo, the measured output (`y` is then the undelayed one) and the samples' times
    echo: Echo | None = None
    output: np.ndarray | None = None
    t: np.ndarray | None = None
    #: with `model.echo: estimate`: what the search found (`echo_estimate.estimate`'s report)
    echo_estimate: dict[str, Any] | None = None

    def measured(self) -> np.ndarray:
        """The measured output (`y`, unless it holds the undelayed output of `model.echo`)."""
        return self.y if self.output is None else self.output

    def times(self, Ts: float) -> np.ndarray:
        """The time of every sample: `y_k` at `t_{k+1}` of a record from rest, unless given."""
        return (np.arange(len(self.y)) + 1) * Ts if self.t is None else self.t


def levels(s: OfflineSettings, u_needed: np.ndarray | None, sc: scales.Scales) -> tuple[float, float]:
    """The excitation's level bounds: given, or the needed steady inputs widened by the margin."""
    ex, (u_lo, u_hi) = s.excitation, s.u_bounds
    margin = ex.margin * sc.input
    lo = ex.lo if ex.lo is not None else (u_lo if u_needed is None else max(u_lo, float(u_needed.min()) - margin))
    hi = ex.hi if ex.hi is not None else (u_hi if u_needed is None else min(u_hi, float(u_needed.max()) + margin))
    return lo, hi


def identification_data(plant: Plant, reference: Reference, s: OfflineSettings,
                        rng: np.random.Generator) -> IdentificationData:  # fmt: skip
    """Step 1: excite the plant, check condition (27) and the input coverage, build the regressors (28).

    `s.model` must have its scalers resolved (`scales.model_scalers`)."""
    Ts, ex = plant.Ts, s.excitation
    lags = model_lags(s.model)
    check_data_size(ex.n_samples, lags, f"offline.excitation.n_samples = {ex.n_samples}",
                    "Lower offline.excitation.n_samples")  # fmt: skip
    r = reference_period(reference, Ts, ex.n_samples)
    u_needed = needed_inputs(plant, r)
    sc = scales.scales(plant, r, s.u_bounds)
    lo, hi = levels(s, u_needed, sc)
    timed = ("block_s", "slow_hold_min_s", "slow_hold_max_s", "lp_tau_s")
    probe = ex.kind == "blocks" and any(getattr(ex, k) is None for k in timed)
    T = scales.time_scale(plant, (lo, hi)) if probe else 1.0
    ex = scales.excitation_seconds(ex, T, sc)
    u, y = data.collect(plant, excitation_signal(ex, rng, Ts, (lo, hi)))
    if u_needed is None:
        log.info("%s has no steady-state inverse: the input coverage is not checked", type(plant).__name__)
    covered = u_needed if u_needed is not None else np.clip([u.min(), u.max()], *s.u_bounds)
    try:
        report = data.check_excitation(u, y, r, covered, s.u_bounds, y_tol_frac=s.data.y_tol_frac,
                                       u_tol=s.data.u_tol)  # fmt: skip
    except data.DataCoverageError as exc:
        raise ConfigError(f"excitation: {exc}") from exc
    log.info("excitation %s in [%.3f, %.3f]: y in [%.2f, %.2f]", ex.kind, lo, hi, y.min(), y.max())
    X, Y, k = data.regressors(u, y, lags, s.model.S_u, s.model.S_y)
    parts = split_parts(len(k), s.data.split)
    check_test_part(parts)
    Xs, Ys = tensors({p: X[sl] for p, sl in parts.items()}), tensors({p: Y[sl] for p, sl in parts.items()})
    return IdentificationData(u, y, r, u_needed, (lo, hi), report, lags, X, Y, k, parts, Xs, Ys)


def undelayed(d: IdentificationData, plant: Plant | None, s: OfflineSettings,
              Ts: float | None = None) -> IdentificationData:  # fmt: skip
    """With `model.echo: plant` and a plant with a delayed output term (`Plant.output_delay`), or with
    `model.echo: estimate` and an echo found in the record (`echo_estimate`, nothing from the plant; `plant`
    may be None): the data of the undelayed output `w = y - zeta y(t - tau(t))` (`narmax_ctrl.echo`), `zeta`
    estimated on the training part, the samples whose echo reaches before the record left out (the parts
    lose them from the front, the test part stays). `d` unchanged otherwise (its `echo_estimate` report set
    with `estimate`). `Ts`: the record's period (default the plant's)."""
    Ts = plant.Ts if Ts is None and plant is not None else Ts
    if Ts is None:
        raise ValueError("undelayed: give the record's period Ts where there is no plant")
    if s.model.echo == "estimate":
        est = echo_estimate.estimate(d.u, d.y, d.times(Ts), Ts, d.k[d.parts["train"]], d.k[d.parts["val"]],
                                     tuple(s.model.echo_u_lags), tuple(s.model.echo_y_lags),
                                     s.model.echo_estimate)  # fmt: skip
        d = dataclasses.replace(d, echo_estimate=est.report)
        return d if est.echo is None else with_echo(d, est.echo, s)
    schedule = plant.output_delay() if s.model.echo == "plant" and plant is not None else None
    if schedule is None:
        if s.model.echo == "plant":
            log.info("offline.model.echo: %s has no delayed output term; the model describes y", type(plant).__name__)
        return d
    t = d.times(Ts)
    try:
        zeta = estimate_zeta(d.u, d.y, t, schedule, Ts, tuple(s.model.echo_u_lags),
                             tuple(s.model.echo_y_lags), d.k[d.parts["train"]])  # fmt: skip
    except ValueError as exc:
        raise ConfigError(f"offline.model.{exc}: the delay reaches {Echo(0.0, schedule, Ts).span} samples back; "
                          "raise offline.excitation.n_samples, or set offline.model.echo=off") from exc  # fmt: skip
    return with_echo(d, Echo(zeta, schedule, Ts), s)


def with_echo(d: IdentificationData, echo: Echo, s: OfflineSettings) -> IdentificationData:
    """The data of the undelayed output of `echo` (`undelayed`)."""
    t, m = d.times(echo.Ts), d.lags.max_lag
    n0 = echo.span  # the first sample whose echo the record holds
    dropped = int(np.sum(d.k < n0 + m))
    if dropped >= d.parts["train"].stop - d.parts["train"].start:
        raise ConfigError(f"offline.model.echo: the delay reaches {n0} samples back, more than the training part "
                          "holds: raise offline.excitation.n_samples")  # fmt: skip
    u, w = d.u[n0:], echo.remove(d.y, t)[n0:]
    X, Y, k = data.regressors(u, w, d.lags, s.model.S_u, s.model.S_y)
    parts = {p: slice(max(sl.start - dropped, 0), sl.stop - dropped) for p, sl in d.parts.items()}
    log.info("offline.model.echo: zeta %.4f; the model describes the undelayed output (delay up to %.3g s)", echo.zeta,
             echo.schedule.max)  # fmt: skip
    return dataclasses.replace(d, u=u, y=w, X=X, Y=Y, k=k, parts=parts, echo=echo, output=d.y[n0:], t=t[n0:],
                               Xs=tensors({p: X[sl] for p, sl in parts.items()}),
                               Ys=tensors({p: Y[sl] for p, sl in parts.items()}))  # fmt: skip


def record_data(records: Sequence[Record], s: OfflineSettings) -> IdentificationData:
    """Step 1 from measured records: the regressors (28) of each record (none spans a break), one after the
    other in file order, split in time order (`s.model` with its scalers resolved)."""
    lags = model_lags(s.model)
    short = [r.name for r in records if len(r.u) <= 2 * lags.max_lag]
    if short:
        raise ConfigError(f"data: record {short[0]} is too short for the model's lags (max lag {lags.max_lag})")
    starts = np.cumsum([0] + [len(r.u) for r in records])
    k = np.concatenate([np.arange(lags.max_lag, len(r.u)) + a for r, a in zip(records, starts, strict=False)])
    try:
        parts = split_parts(len(k), s.data.split)
    except ValueError as exc:
        raise ConfigError(f"offline.data.split: {exc}") from exc
    check_test_part(parts)
    ys, spikes = [np.array(r.y) for r in records], {}
    if s.data.despike is not None:  # before the test part's first regressor: it is scored as measured
        ys, spikes = despiked(records, starts, int(k[parts["test"].start]) - lags.max_lag, s.data.despike)
    rows = [data.regressors(r.u, y_r, lags, s.model.S_u, s.model.S_y) for r, y_r in zip(records, ys, strict=True)]
    X, Y = (np.concatenate([row[i] for row in rows]) for i in range(2))
    u, y = np.concatenate([r.u for r in records]), np.concatenate(ys)
    Xs, Ys = tensors({p: X[sl] for p, sl in parts.items()}), tensors({p: Y[sl] for p, sl in parts.items()})
    return IdentificationData(u, y, np.empty(0), None, (float(u.min()), float(u.max())), None, lags, X, Y, k,
                              parts, Xs, Ys, spikes)  # fmt: skip


def despiked(records: Sequence[Record], starts: np.ndarray, end: int,
             threshold: float) -> tuple[list[np.ndarray], dict[str, list[int]]]:  # fmt: skip
    """Each record's output with its single-sample spikes (`records.despike`) replaced before the sample
    `end` of the records laid one after the other (`starts`: where each begins); and the replaced
    samples (0-based) of each record that had any."""
    ys, replaced = [], {}
    for rec, a in zip(records, starts, strict=False):
        y, spikes = despike(rec.y, threshold, end - a)
        if spikes.size:
            replaced[rec.name] = [int(i) for i in spikes]
            log.info("offline.data.despike: %d spike(s) of %s replaced (samples %s)", spikes.size, rec.name,
                     ", ".join(map(str, replaced[rec.name])))  # fmt: skip
        ys.append(y)
    return ys, replaced
