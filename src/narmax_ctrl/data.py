"""Identification data (Section 3.2, Step 1): records, regressors, splits, loaders, checks.

Index convention (docs/interpretation.md): `u_k` is held on `[t_k, t_{k+1})`
and `y_k` is the output sampled at `t_{k+1}`, so a record is the pair of
arrays `(u[k], y[k])`, `k = 0..N-1`, with `y[k]` the first output `u[k]`
affects.

Column orders (the model and controller code rely on them):

* `regressors` (plant model, eq. (28)): `[S_u u_{k-i} for i in lags.u]` then
  `[S_y y_{k-j} for j in lags.y]`, each in the order the lags are listed; the
  default `Lags()` gives `[S_u u_k, S_u u_{k-1}, S_u u_{k-3}, S_y y_{k-1},
  S_y y_{k-2}]`; target `y_k` unscaled.
* `inverse_pairs` (inverse controller, eq. (29)): `[S_y y_k, S_y y_{k-1}, ...,
  S_y y_{k-p}, S_u u_{k-1}, ..., S_u u_{k-q}]`; target `u_k` unscaled.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch.utils.data import BatchSampler, DataLoader, RandomSampler, TensorDataset

from .plants.base import Plant
from .plants.guard import Guarded

log = logging.getLogger(__name__)

#: default output scaler `S_y` of eqs. (28)/(29)
S_Y = 1.0 / 24.0
#: default input scaler `S_u`
S_U = 1.0


def _record(u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.ndim != 1 or y.ndim != 1 or u.shape != y.shape:
        raise ValueError(f"u and y must be 1-D arrays of equal length (got shapes {u.shape}, {y.shape})")
    return u, y


def collect(plant: Plant, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Simulate `plant` from rest under the input sequence `u`; return the record `(u, y)`.

    A fault of the plant (a method that raises, an output that is not a finite number) is a `PlantError`."""
    u = np.asarray(u, dtype=float).ravel()
    if u.size == 0:
        raise ValueError("the excitation is empty")
    if not np.all(np.isfinite(u)):
        raise ValueError("the excitation holds non-finite values")
    res = Guarded(plant, ", under the offline stage's excitation").simulate(u, reset=True)
    y = np.asarray(res.y, dtype=float)
    log.info("collected %d samples: u in [%.4g, %.4g], y in [%.4g, %.4g]", u.size, u.min(), u.max(), y.min(), y.max())
    return np.array(res.u, dtype=float), y


def _int_tuple(values: Sequence[int], name: str, minimum: int) -> tuple[int, ...]:
    if isinstance(values, (str, bytes)) or not isinstance(values, Iterable):
        raise ValueError(f"Lags.{name} must be a sequence of integers (got {values!r})")
    out = []
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
            raise ValueError(f"Lags.{name} must hold integers >= {minimum} (got {list(values)})")
        out.append(int(v))
    if len(set(out)) != len(out):
        raise ValueError(f"Lags.{name} holds duplicates (got {out})")
    return tuple(out)


@dataclass(frozen=True)
class Lags:
    """Which past samples the plant model sees, eq. (28): `u_{k-i}` for `i in u`, `y_{k-j}` for `j in y`.

    `u` lags are >= 0 (lag 0 is the input being applied), `y` lags are >= 1
    (the measured past; `y_k` itself is the target). No duplicates; at least
    one `u` lag. Lists (e.g. from a config file) are accepted and stored as tuples.
    """

    u: tuple[int, ...] = (0, 1, 3)
    y: tuple[int, ...] = (1, 2)

    def __post_init__(self) -> None:
        object.__setattr__(self, "u", _int_tuple(self.u, "u", 0))
        object.__setattr__(self, "y", _int_tuple(self.y, "y", 1))
        if not self.u:
            raise ValueError("Lags.u must hold at least one lag (the model has to see the input)")

    @property
    def max_lag(self) -> int:
        """Largest lag: the first regressor row is at `k = max_lag`."""
        return max(self.u + self.y)


def regressors(
    u: np.ndarray, y: np.ndarray, lags: Lags | None = None, S_u: float = S_U, S_y: float = S_Y
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Series-parallel regressors of eq. (28).

    Returns `(X, target, k)`: row `X[m]` is `[S_u u_{k-i} for i in lags.u] +
    [S_y y_{k-j} for j in lags.y]` (u columns first, each group in the order of
    its lags) for `k = k[m]`, `target[m] = y_k` in output units (unscaled), and
    `k = max_lag, ..., N-1` (no zero padding before the record).
    """
    u, y = _record(u, y)
    lags = Lags() if lags is None else lags
    n, m = u.size, lags.max_lag
    if n <= m:
        raise ValueError(f"the record has {n} samples; the lags need more than max_lag = {m}")
    k = np.arange(m, n)
    cols = [S_u * u[k - i] for i in lags.u] + [S_y * y[k - j] for j in lags.y]
    return np.stack(cols, axis=1), y[k].copy(), k


def inverse_pairs(
    u: np.ndarray, y: np.ndarray, p: int = 2, q: int = 3, S_u: float = S_U, S_y: float = S_Y
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exchanged input/output pairs of eq. (29) for training the inverse controller.

    Returns `(D, target, k)`: row `D[m]` is the data vector `d_k = [S_y y_k,
    S_y y_{k-1}, ..., S_y y_{k-p}, S_u u_{k-1}, ..., S_u u_{k-q}]` (`p + 1` y
    columns, then `q` u columns, newest first), `target[m] = u_k` unscaled, and
    `k = max(p, q), ..., N-1`.
    """
    u, y = _record(u, y)
    for name, v in (("p", p), ("q", q)):
        if isinstance(v, bool) or int(v) != v or v < 0:
            raise ValueError(f"{name} must be an integer >= 0 (got {v!r})")
    p, q = int(p), int(q)
    n, m = u.size, max(p, q)
    if n <= m:
        raise ValueError(f"the record has {n} samples; p = {p}, q = {q} need more than {m}")
    k = np.arange(m, n)
    cols = [S_y * y[k - j] for j in range(p + 1)] + [S_u * u[k - i] for i in range(1, q + 1)]
    return np.stack(cols, axis=1), u[k].copy(), k


def split(n: int, fractions: Sequence[float] = (0.6, 0.2, 0.2)) -> tuple[slice, slice, slice]:
    """Time-ordered, contiguous `(train, val, test)` slices of `n` rows.

    The train and validation lengths are `round(f * n)`; the test part takes the
    rest. Every part must be non-empty. Validation (`Xi_2` of the RLO fitness)
    uses the middle part; reported accuracies use the last, which no selection saw.
    """
    if isinstance(n, bool) or int(n) != n or n < 3:
        raise ValueError(f"n must be an integer >= 3 (got {n!r})")
    f = [float(x) for x in fractions]
    if len(f) != 3 or not all(x > 0 for x in f) or not math.isclose(sum(f), 1.0, abs_tol=1e-9):
        raise ValueError(f"fractions must be three positive numbers summing to 1 (got {list(fractions)})")
    n = int(n)
    n_train, n_val = round(f[0] * n), round(f[1] * n)
    if n_train < 1 or n_val < 1 or n - n_train - n_val < 1:
        raise ValueError(f"split of {n} rows by {f} leaves an empty part")
    return slice(0, n_train), slice(n_train, n_train + n_val), slice(n_train + n_val, n)


def make_loader(
    X: np.ndarray | torch.Tensor,
    Y: np.ndarray | torch.Tensor,
    batch_size: int,
    seed: int,
    dtype: torch.dtype = torch.float32,
) -> DataLoader:
    """Shuffled mini-batches of the training pairs (the "training-data-shuffle method").

    `shuffle=True` with a generator seeded by `seed`, so the batch order is
    reproducible; every pair appears once per epoch. `Y` keeps its shape.
    Validation and test parts are evaluated in full and need no loader.
    """
    Xt = torch.as_tensor(np.asarray(X), dtype=dtype)
    Yt = torch.as_tensor(np.asarray(Y), dtype=dtype)
    if Xt.shape[0] != Yt.shape[0] or Xt.shape[0] == 0:
        raise ValueError(f"X and Y must have the same, non-zero number of rows (got {Xt.shape[0]}, {Yt.shape[0]})")
    if isinstance(batch_size, bool) or int(batch_size) != batch_size or batch_size < 1:
        raise ValueError(f"batch_size must be a positive integer (got {batch_size!r})")
    return shuffled_batches((Xt, Yt), int(batch_size), seed)


class _Rows(TensorDataset):
    """A `TensorDataset` whose item is a batch: the rows of a list of indices, the list made a tensor once."""

    def __getitem__(self, index: list[int]) -> tuple[torch.Tensor, ...]:
        i = torch.as_tensor(index)
        return tuple(t[i] for t in self.tensors)


def shuffled_batches(tensors: Sequence[torch.Tensor], batch_size: int, seed: int) -> DataLoader:
    """Shuffled mini-batches of the rows of `tensors`: the batches of `DataLoader(shuffle=True)` with a
    generator seeded by `seed`, each fetched by one index per tensor instead of row by row."""
    data, g = _Rows(*tensors), torch.Generator().manual_seed(int(seed))
    rows = BatchSampler(RandomSampler(data, generator=g), batch_size, drop_last=False)
    return DataLoader(data, batch_size=None, sampler=rows, generator=g)


# -- condition (27) and input coverage ------------------------------------------------------------


class DataCoverageError(ValueError):
    """The identification data do not cover what the reference needs; `report` holds the ranges."""

    def __init__(self, message: str, report: ExcitationReport) -> None:
        super().__init__(message)
        self.report = report


@dataclass(frozen=True)
class ExcitationReport:
    """Ranges behind condition (27) and the input-coverage check.

    Margins are positive when the check passes (by how much) and negative when
    it fails (by how much it falls short).
    """

    y_range: tuple[float, float]
    r_range: tuple[float, float]
    u_range: tuple[float, float]
    u_needed_range: tuple[float, float]
    u_bounds: tuple[float, float]
    y_tol: float
    u_tol: float
    margins: dict[str, float] = field(default_factory=dict)
    failures: tuple[str, ...] = ()

    @property
    def ok(self) -> bool:
        return not self.failures

    def as_dict(self) -> dict:
        """Plain dict (for logs, JSON summaries)."""
        d = asdict(self)
        d["ok"] = self.ok
        return d


def excitation_report(
    u: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    u_needed: np.ndarray,
    u_bounds: tuple[float, float],
    y_tol: float | None = None,
    y_tol_frac: float = 0.05,
    u_tol: float = 0.0,
    y_unit: str = "V",
) -> ExcitationReport:
    """Evaluate condition (27) and the input coverage without raising; see `check_excitation`."""
    u, y = _record(u, y)
    r = np.asarray(r, dtype=float).ravel()
    u_needed = np.asarray(u_needed, dtype=float).ravel()
    if r.size == 0 or u_needed.size == 0:
        raise ValueError("r and u_needed must not be empty")
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(u_needed))):
        raise ValueError("r and u_needed must be finite")
    u_L, u_U = float(u_bounds[0]), float(u_bounds[1])
    if not u_L < u_U:
        raise ValueError(f"u_bounds must satisfy u_L < u_U (got {u_bounds})")
    if not (y_tol_frac >= 0 and u_tol >= 0 and (y_tol is None or y_tol >= 0)):
        raise ValueError("tolerances must be >= 0")
    r_min, r_max = float(r.min()), float(r.max())
    tol = y_tol_frac * (r_max - r_min) if y_tol is None else float(y_tol)
    un_min, un_max = float(u_needed.min()), float(u_needed.max())
    finite = bool(np.all(np.isfinite(u)) and np.all(np.isfinite(y)))
    u_min, u_max = (float(u.min()), float(u.max())) if finite else (math.nan, math.nan)
    y_min, y_max = (float(y.min()), float(y.max())) if finite else (math.nan, math.nan)
    eps = 1e-12 * max(1.0, abs(u_L), abs(u_U))  # rounding slack for data exactly at a bound
    U = y_unit
    margins = {
        "y_max": y_max - (r_max - tol),
        "y_min": (r_min + tol) - y_min,
        "u_max_bound": u_U - u_max,
        "u_min_bound": u_min - u_L,
        "u_max_cover": u_max - (un_max - u_tol),
        "u_min_cover": (un_min + u_tol) - u_min,
        "u_needed_max_bound": u_U - un_max,
        "u_needed_min_bound": un_min - u_L,
    }
    failures: list[str] = []
    if not finite:
        failures.append("the data hold non-finite values (the plant diverged?): lower the excitation's levels")
    else:
        m = margins
        if m["y_max"] < 0:
            failures.append(
                f"condition (27): data max y = {y_max:.4g} {U} is below max r = {r_max:.4g} {U} minus tolerance "
                f"{tol:.3g} {U} (short by {-m['y_max']:.3g} {U}): raise the excitation's upper level "
                "`offline.excitation.hi`"
            )
        if m["y_min"] < 0:
            failures.append(
                f"condition (27): data min y = {y_min:.4g} {U} is above min r = {r_min:.4g} {U} plus tolerance "
                f"{tol:.3g} {U} (short by {-m['y_min']:.3g} {U}): lower the excitation's lower level "
                "`offline.excitation.lo`"
            )
        if m["u_max_bound"] < -eps:
            failures.append(
                f"condition (27): data max u = {u_max:.4g} exceeds the upper input bound u_U = {u_U:.4g} "
                f"by {-m['u_max_bound']:.3g}: lower `offline.excitation.hi` to at most {u_U:.4g}"
            )
        if m["u_min_bound"] < -eps:
            failures.append(
                f"condition (27): data min u = {u_min:.4g} is below the lower input bound u_L = {u_L:.4g} "
                f"by {-m['u_min_bound']:.3g}: raise `offline.excitation.lo` to at least {u_L:.4g}"
            )
        if m["u_max_cover"] < 0:
            failures.append(
                f"input coverage: data max u = {u_max:.4g} is below the largest steady-state input the reference "
                f"needs, {un_max:.4g} (tolerance {u_tol:.3g}; short by {-m['u_max_cover']:.3g}): raise "
                f"`offline.excitation.hi` above {un_max:.4g} (a plain APRBS sized to the output range covers too "
                "little input range: use excitation kind 'blocks')"
            )
        if m["u_min_cover"] < 0:
            failures.append(
                f"input coverage: data min u = {u_min:.4g} is above the smallest steady-state input the reference "
                f"needs, {un_min:.4g} (tolerance {u_tol:.3g}; short by {-m['u_min_cover']:.3g}): lower "
                f"`offline.excitation.lo` below {un_min:.4g} (a plain APRBS sized to the output range covers too "
                "little input range: use excitation kind 'blocks')"
            )
    if margins["u_needed_max_bound"] < -eps:
        failures.append(
            f"reachability: the reference needs u up to {un_max:.4g} at steady state, beyond u_U = {u_U:.4g}: "
            "no excitation can fix this; lower the reference or widen the scenario's input bounds"
        )
    if margins["u_needed_min_bound"] < -eps:
        failures.append(
            f"reachability: the reference needs u down to {un_min:.4g} at steady state, below u_L = {u_L:.4g}: "
            "no excitation can fix this; raise the reference or widen the scenario's input bounds"
        )
    return ExcitationReport(
        y_range=(y_min, y_max),
        r_range=(r_min, r_max),
        u_range=(u_min, u_max),
        u_needed_range=(un_min, un_max),
        u_bounds=(u_L, u_U),
        y_tol=tol,
        u_tol=float(u_tol),
        margins=margins,
        failures=tuple(failures),
    )


def check_excitation(
    u: np.ndarray,
    y: np.ndarray,
    r: np.ndarray,
    u_needed: np.ndarray,
    u_bounds: tuple[float, float],
    y_tol: float | None = None,
    y_tol_frac: float = 0.05,
    u_tol: float = 0.0,
    y_unit: str = "V",
) -> ExcitationReport:
    """Check condition (27) and the input coverage it implies; raise `DataCoverageError` if either fails.

    * (27), output: `max y >= max r - tol` and `min y <= min r + tol` (exceeding
      the reference's range is fine). `tol = y_tol` if given, else `y_tol_frac`
      (default 5 %) of the reference's peak-to-peak range (1.2 V for `12 sin 30t`).
    * (27), input: every `u` in `[u_L, u_U] = u_bounds` (no tolerance).
    * Coverage: the steady-state inputs the reference needs, `u_needed` (e.g.
      `plant.steady_input(r)`), lie in `[min u - u_tol, max u + u_tol]`;
      default `u_tol = 0`, since neither the network nor the singleton fuzzy
      consequents extrapolate.
    * Reachability: `u_needed` lies in `u_bounds` (else no data can help).

    The error message lists every failed bound, by how much, and what to change.
    Returns the `ExcitationReport` (logged at INFO) when all pass.
    """
    rep = excitation_report(u, y, r, u_needed, u_bounds, y_tol, y_tol_frac, u_tol, y_unit)
    log.info(
        "excitation check: y in [%.4g, %.4g] vs r in [%.4g, %.4g] (tol %.3g); u in [%.4g, %.4g], "
        "needed [%.4g, %.4g], bounds [%.4g, %.4g]: %s",
        *rep.y_range,
        *rep.r_range,
        rep.y_tol,
        *rep.u_range,
        *rep.u_needed_range,
        *rep.u_bounds,
        "ok" if rep.ok else f"{len(rep.failures)} failure(s)",
    )
    if not rep.ok:
        raise DataCoverageError("excitation data rejected:\n  - " + "\n  - ".join(rep.failures), rep)
    return rep
