"""Free-run stability of a polynomial model: does its simulation (30) stay bounded on the inputs it will get?

A one-step fit says nothing about the free run: a polynomial model whose one-step errors are small can
leave any bound when its own predictions are fed back (eq. (30)) on an input sequence it was not fitted
on. A model is accepted only if its free run stays within `Bound` on every probe:

- `record`: the identification record itself (each contiguous run, from its measured first outputs):
  the data it was fitted and chosen on;
- `blocks`: the record's input cut into blocks of `StabilityCfg.block` samples, in a shuffled order:
  the same amplitudes and the same local patterns in another order, as the user's next record would
  hold them;
- `steps`: staircases of `StabilityCfg.levels` levels evenly across the record's input range, in a
  shuffled order, each held `hold` samples (short holds excite the fast dynamics, long ones reach each
  level's steady state): the inputs a user gives to probe a model.

The probes stay inside the record's input range: outside it the model extrapolates, which
`validation.extrapolation` reports instead. The bound is the record output's mean +/- a multiple of its
range (`StabilityCfg.bound`): a stable model driven inside the input range stays near the output range;
a diverging one leaves it within a few dozen samples.
"""

from __future__ import annotations

import dataclasses
import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..config import StabilityCfg
from ..models.polynomial import SATURATION, free_runs
from .evaluation import segments

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class Bound:
    """The interval a free run must stay in."""

    lo: float
    hi: float

    @classmethod
    def of(cls, y: np.ndarray, factor: float) -> Bound:
        """`mean(y) +/- factor (max y - min y)`."""
        y = np.asarray(y, dtype=float)
        mid, span = float(np.mean(y)), float(np.ptp(y)) or 1.0
        return cls(mid - factor * span, mid + factor * span)

    def first_exit(self, y: np.ndarray) -> tuple[int, float] | None:
        """The first sample of `y` (1-D) outside the bound (or not finite) and its value; None if none."""
        out = ~(np.isfinite(y) & (y >= self.lo) & (y <= self.hi))
        if not out.any():
            return None
        i = int(np.argmax(out))
        return i, float(y[i])


@dataclasses.dataclass(frozen=True)
class Probes:
    """The probe inputs of a record: `record` runs (`(first sample, end)` windows of the record) and the
    synthetic ones, all of one length, with the record's first outputs as initial conditions."""

    u: np.ndarray  # the record's input (the `record` probe's)
    y: np.ndarray  # the record's output
    windows: list[tuple[int, int]]
    names: list[str]  # of the synthetic probes
    U: np.ndarray  # (n_probes, n) synthetic inputs, their first `m` samples the record's
    m: int

    @classmethod
    def of(cls, u: np.ndarray, y: np.ndarray, k: np.ndarray, m: int, cfg: StabilityCfg) -> Probes:
        """The probes of the rows `k` of the record `u`, `y` (model lags up to `m`)."""
        windows = segments(k, m)
        a = windows[0][0]
        u_rec = np.concatenate([u[s:e] for s, e in windows])
        n = max(len(u_rec), m + 2 * cfg.block)
        lo, hi = float(u_rec.min()), float(u_rec.max())
        rng = np.random.default_rng(cfg.seed)
        names, rows = [], []
        for i in range(cfg.shuffles):
            names.append(f"blocks {i + 1}")
            blocks = [u_rec[j : j + cfg.block] for j in range(0, len(u_rec), cfg.block)]
            rows.append(np.resize(np.concatenate([blocks[j] for j in rng.permutation(len(blocks))]), n - m))
        levels = np.linspace(lo, hi, cfg.levels)
        for hold in cfg.holds:
            for i in range(cfg.shuffles):
                names.append(f"steps of {hold} {i + 1}")
                order = np.concatenate([rng.permutation(levels) for _ in range(math.ceil((n - m) / hold / cfg.levels))])
                rows.append(np.repeat(order, hold)[: n - m])
        U = np.hstack([np.tile(u[a : a + m], (len(rows), 1)), np.array(rows).reshape(len(rows), n - m)])
        return cls(np.asarray(u, dtype=float), np.asarray(y, dtype=float), windows, names, U, m)


def first_exits(thetas: np.ndarray, index: np.ndarray, probes: Probes, u_lags: Sequence[int],
                y_lags: Sequence[int], S_u: float, S_y: float, bound: Bound) -> list[dict | None]:  # fmt: skip
    """Per model (row of `thetas`): None if every probe's free run stays within `bound`, else where the first
    probe that leaves it does so: `{"probe", "sample", "value"}` (the sample counted from the probe's start).
    Every model's free runs on every probe are one loop over time (`free_runs`): a `record` run from its
    window's first outputs, saturated as `free_run_poly` saturates it; a synthetic one from the record's first
    outputs, saturated at 10 times the bound (a diverging run stays finite)."""
    H, m, nw = len(thetas), probes.m, len(probes.windows)
    names = ["record"] * nw + probes.names
    starts = [a for a, _ in probes.windows] + [0] * len(probes.names)
    lengths = [b - a for a, b in probes.windows] + [probes.U.shape[1]] * len(probes.names)
    U, Y0, limits = np.zeros((len(names), max(lengths))), np.empty((len(names), m)), np.empty(len(names))
    for r, (a, b) in enumerate(probes.windows):
        U[r, : b - a], Y0[r] = probes.u[a:b], probes.y[a : a + m]
        limits[r] = SATURATION * (np.max(np.abs(Y0[r])) + 1.0)
    a0 = probes.windows[0][0]
    U[nw:, : probes.U.shape[1]], Y0[nw:] = probes.U, probes.y[a0 : a0 + m]
    limits[nw:] = 10 * max(abs(bound.lo), abs(bound.hi))
    P = len(names)
    with np.errstate(all="ignore"):  # past a record window's end its row runs on padding, never read
        Y = free_runs(np.repeat(thetas, P, 0), index, np.tile(U, (H, 1)), np.tile(Y0, (H, 1)), u_lags, y_lags, S_u,
                      S_y, np.tile(limits, H)).reshape(H, P, -1)  # fmt: skip
    out: list[dict | None] = [None] * H
    for h in range(H):
        for r, name in enumerate(names):
            if (hit := bound.first_exit(Y[h, r, : lengths[r] - m])) is not None:
                out[h] = {"probe": name, "sample": starts[r] + m + hit[0], "value": hit[1]}
                break
    return out


class Checker:
    """The stability check of one selection: the probes of its record, the bound, and what it rejected."""

    def __init__(self, cfg: StabilityCfg, probes: Probes | None, bound: Bound | None) -> None:
        self.cfg, self.probes, self.bound = cfg, probes, bound
        self.rejected: list[dict[str, Any]] = []

    @classmethod
    def of(cls, sr: Any, k: np.ndarray, cfg: StabilityCfg) -> Checker:
        """For the search `sr` (`structure.Search`: its record, lags and scalers) on the rows `k`; off (every
        model accepted) where `cfg.bound` is null."""
        if cfg.bound is None:
            return cls(cfg, None, None)
        y = np.concatenate([sr.y[a:b] for a, b in segments(k, sr.lags.max_lag)])
        return cls(cfg, Probes.of(sr.u, sr.y, k, sr.lags.max_lag, cfg), Bound.of(y, cfg.bound))

    def first_exits(self, sr: Any, cols: Sequence[int], thetas: np.ndarray) -> list[dict | None]:
        """`first_exits` of the models `thetas` (`(H, len(cols))`) on the candidates `cols` of `sr`."""
        if self.bound is None:
            return [None] * len(thetas)
        return first_exits(np.atleast_2d(thetas), sr.index[list(cols)], self.probes, sr.lags.u, sr.lags.y, sr.S_u,
                           sr.S_y, self.bound)  # fmt: skip

    def first_exit(self, sr: Any, cols: Sequence[int], theta: np.ndarray) -> dict | None:
        """`first_exits` of one model."""
        return self.first_exits(sr, cols, np.asarray(theta)[None])[0]

    def reject(self, what: dict[str, Any], hit: dict[str, Any]) -> None:
        """Record and log one rejected model (`what` describes it; `hit`: where its free run left the bound)."""
        self.rejected.append(what | hit)
        log.info("polynomial model: %s rejected: its free run leaves %s on probe '%s' at sample %d (%.4g)",
                 ", ".join(f"{k} {v}" for k, v in what.items()), self.describe(), hit["probe"], hit["sample"],
                 hit["value"])  # fmt: skip

    def describe(self) -> str:
        return "no bound" if self.bound is None else f"[{self.bound.lo:.4g}, {self.bound.hi:.4g}]"

    def report(self) -> dict[str, Any]:
        """What metrics.json records: the bound, the probes, the rejected models."""
        if self.bound is None:
            return {"bound": None}
        return {"bound": [self.bound.lo, self.bound.hi], "bound_factor": self.cfg.bound,
                "probes": ["record", *self.probes.names], "rejected": self.rejected}  # fmt: skip
