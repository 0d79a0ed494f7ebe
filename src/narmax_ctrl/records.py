"""Measured input/output records: loading, checking, and the records shipped with the package.

A record is one experiment: an input `u`, an output `y` and the sampling period `Ts`. Files are CSV
(with a header row) or NPZ; `load_records` checks every value and reports any problem as a
`RecordError` whose one-line message names the file and the row or the column.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from os import PathLike
from pathlib import Path

import numpy as np

from .readers import DEFAULT_COLUMNS, Raw, RecordError, num, read_file

__all__ = ["DEFAULT_COLUMNS", "Record", "RecordError", "dataset_path", "despike", "load_records"]

log = logging.getLogger(__name__)

#: Largest relative deviation of a time step from the median step for the time column to count as uniform,
#: and largest relative disagreement between a stated `Ts` and the period of the time column.
TS_REL_TOL = 1e-3
#: A step longer than this many median steps is reported as a gap (a missing stretch of samples).
GAP_FACTOR = 1.5
#: Default for the fewest samples a record may have.
MIN_SAMPLES = 50
#: The largest magnitude of a value and the smallest spread (max - min) of a column or period: beyond them the
#: products of up to six values the identification forms (squares of cubic polynomial terms, summed over the
#: record) overflow or underflow float64.
MAX_MAGNITUDE = 1e30
MIN_SPREAD = 1e-30
#: A cell farther from its column's median than this many times the column's central range (1st to 99th
#: percentile) is refused as a corrupt cell: beyond the dynamic range of any measurement.
OUTLIER_FACTOR = 1e6
DATASETS_PACKAGE = "narmax_ctrl.datasets"
_ROLES = ("u", "y", "t", "record")
_NON_DATA_SUFFIXES = (".py", ".pyc")


@dataclass(frozen=True, eq=False)
class Record:
    """One measured experiment: input `u`, output `y` (1-D float64, equal length), period `Ts` [s].

    The arrays are made read-only. Equality is identity (arrays do not compare as one bool).
    """

    u: np.ndarray
    y: np.ndarray
    Ts: float
    name: str

    def __post_init__(self) -> None:
        u = np.array(self.u, dtype=np.float64)
        y = np.array(self.y, dtype=np.float64)
        if u.ndim != 1 or y.ndim != 1 or u.size != y.size:
            raise ValueError(f"record {self.name!r}: u and y must be 1-D of equal length (got {u.shape}, {y.shape})")
        if not (math.isfinite(self.Ts) and self.Ts > 0):
            raise ValueError(f"record {self.name!r}: Ts must be a positive number (got {self.Ts!r})")
        u.setflags(write=False)
        y.setflags(write=False)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "Ts", float(self.Ts))

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.u.size)

    def __len__(self) -> int:
        return self.n_samples


def load_records(
    path: str | PathLike[str] | Sequence[str | PathLike[str]],
    columns: Mapping[str, str] | None = None,
    Ts: float | None = None,
    min_samples: int = MIN_SAMPLES,
    record_column: str | None = None,
) -> list[Record]:
    """Load and check the measured records in one file or a list of files.

    Args:
        path: a `.csv` or `.npz` file, or a list of them (each holds one or more records; the result
            lists the records file by file, in order).
        columns: maps the roles `u`, `y`, `t` (time, optional) and `record` (experiment id, optional) to
            column names. A role left out is looked up under `DEFAULT_COLUMNS` (u: `u`/`input`,
            y: `y`/`output`, t: `t`/`time`/`sampling_time`); `record` has no default.
        Ts: the sampling period [s]. Needed when the file has no time column; when it has one, the two
            must agree within `TS_REL_TOL`.
        min_samples: the fewest samples a record may have.
        record_column: shorthand for `columns["record"]`.

    CSV: a header row, then one sample per row; extra columns are ignored. With a record column, each
    run of consecutive rows with the same id is one record, named `<file stem>/<id>`; records are
    never joined across a break (an id that comes back after another one starts a new record, named
    `<file stem>/<id>@row<N>`). Rows are numbered as a user counts them: row 1 is the first line
    after the header.

    NPZ: arrays named like the columns. Either 1-D `u`, `y` (and optionally `t`): one record named
    after the file; or numbered arrays `u_0, y_0, u_1, y_1, ...` (and optionally `t_0, t_1, ...`),
    numbered from 0 without holes: one record each, named `<file stem>/<i>`. Records may differ in
    length. 2-D arrays are refused (use the numbered form). Messages name the array and the 1-based
    sample.

    The period comes from the time column (its steps must be uniform within `TS_REL_TOL` of the
    median step, increasing, and without gaps; the period is then `(t[-1] - t[0]) / (n - 1)`) or from
    `Ts` (which, when the time column agrees with it, is the value returned); an NPZ time array may be numbers
    [s], `timedelta64` or `datetime64`. Each record is checked: finite numbers within +/-`MAX_MAGNITUDE`,
    columns spread over at least `MIN_SPREAD`, no cell `OUTLIER_FACTOR` central ranges from its column's
    median, a period in [`MIN_SPREAD`, `MAX_MAGNITUDE`] s, at least `min_samples` samples, an input and an
    output that are not constant.

    Raises:
        RecordError: one line naming the file and the row or column at fault.
    """
    if Ts is not None and not (math.isfinite(Ts) and Ts > 0):
        raise ValueError(f"Ts must be a positive number (got {Ts!r})")
    if min_samples < 1:
        raise ValueError(f"min_samples must be >= 1 (got {min_samples})")
    names = dict(columns or {})
    unknown = set(names) - set(_ROLES)
    if unknown:
        raise ValueError(f"columns: unknown roles {sorted(unknown)} (roles are {list(_ROLES)})")
    if record_column is not None:
        if names.get("record", record_column) != record_column:
            raise ValueError(f"record_column={record_column!r} and columns['record']={names['record']!r} disagree")
        names["record"] = record_column

    paths = [path] if isinstance(path, str | PathLike) else list(path)
    if not paths:
        raise ValueError("no file given")
    records: list[Record] = []
    for p in paths:
        p = Path(p)
        for raw in read_file(p, names):
            records.append(_check(p, raw, Ts, min_samples))
    log.info("loaded %d record(s) from %d file(s)", len(records), len(paths))
    return records


def despike(y: np.ndarray, threshold: float, end: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Single-sample spikes of `y` (before the sample `end`, if given) replaced by the median of the sample
    and its two neighbours.

    A sample is a spike when it lies more than `threshold` (in `y`'s units) from that median, which
    differs from the sample only where the sample is a peak or a trough of one sample: ramps, steps and
    plateaus of two or more samples are left as they are, and so are the first and last samples. The
    samples are judged left to right against their left neighbour as already cleaned, so that spikes on
    consecutive samples in alternate directions are all removed. Returns the cleaned copy and the
    indices of the replaced samples.
    """
    if not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"despike threshold must be a positive number (got {threshold!r})")
    y = np.array(y, dtype=np.float64)
    if y.ndim != 1:
        raise ValueError(f"despike needs a 1-D output (got shape {y.shape})")
    if y.size < 3:
        return y, np.zeros(0, dtype=np.int64)
    left, right = y[:-2], y[2:]
    median = np.clip(y[1:-1], np.minimum(left, right), np.maximum(left, right))  # median of three
    out, replaced = y.copy(), []
    candidates = np.flatnonzero(np.abs(y[1:-1] - median) > threshold) + 1
    for k in candidates[candidates < end] if end is not None else candidates:  # few: a loop
        m = min(max(y[k], min(out[k - 1], y[k + 1])), max(out[k - 1], y[k + 1]))
        if abs(y[k] - m) > threshold:
            out[k] = m
            replaced.append(k)
    return out, np.array(replaced, dtype=np.int64)


def dataset_path(name: str) -> Path:
    """Path of a data file shipped in `narmax_ctrl.datasets`, e.g. `dataset_path("buck_id.csv")`.

    Raises:
        RecordError: no shipped file has that name (the message lists those that are shipped).
    """
    root = resources.files(DATASETS_PACKAGE)
    shipped = sorted(
        entry.name for entry in root.iterdir() if entry.is_file() and not entry.name.endswith(_NON_DATA_SUFFIXES)
    )
    if name not in shipped:
        raise RecordError(f"no shipped data set {name!r}; shipped: {', '.join(shipped)}")
    return Path(str(root.joinpath(name)))


# --- reading ---------------------------------------------------------------------------------------------------


def _check(path: Path, raw: Raw, Ts: float | None, min_samples: int) -> Record:
    what = "column" if raw.where == "row" else "array"
    label = f"{path}" if raw.name == path.stem else f"{path} (record {raw.name})"
    for col, a in ((raw.u_col, raw.u), (raw.y_col, raw.y), (raw.t_col, raw.t)):
        if a is None:
            continue
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            kind = "NaN" if math.isnan(a[bad[0]]) else "infinite value"
            raise RecordError(f"{path}: {raw.where} {raw.rows[bad[0]]}, {what} {col!r}: {kind}")
    for col, a in ((raw.u_col, raw.u), (raw.y_col, raw.y), (raw.t_col, raw.t)):
        if a is not None:
            _check_magnitudes(path, label, raw, col, a, what, is_time=col == raw.t_col)
    n = raw.u.size
    if n < min_samples:
        raise RecordError(f"{label}: {n} samples, fewer than min_samples = {min_samples}")
    for col, a, role in ((raw.u_col, raw.u, "input"), (raw.y_col, raw.y, "output")):
        if np.all(a == a[0]):
            raise RecordError(
                f"{label}: {what} {col!r} has the single value {a[0]:g}: a constant {role}, nothing to identify"
            )
    period = _period(path, label, raw, Ts)
    if not MIN_SPREAD <= period <= MAX_MAGNITUDE:
        raise RecordError(f"{label}: the period {period:g} s lies outside [{MIN_SPREAD:g}, {MAX_MAGNITUDE:g}] s: "
                          "products of it overflow or underflow float64 (give the time in seconds)")  # fmt: skip
    return Record(u=raw.u, y=raw.y, Ts=period, name=raw.name)


def _check_magnitudes(path: Path, label: str, raw: Raw, col: str, a: np.ndarray, what: str, is_time: bool) -> None:
    """No value beyond `MAX_MAGNITUDE`; a data column spread over at least `MIN_SPREAD` and without a cell
    `OUTLIER_FACTOR` central ranges from its median (the time column's steps are checked by `_period`)."""
    big = np.flatnonzero(np.abs(a) > MAX_MAGNITUDE)
    if big.size:
        k = big[0]
        raise RecordError(f"{path}: {raw.where} {raw.rows[k]}, {what} {col!r}: {a[k]:g} is beyond "
                          f"+/-{MAX_MAGNITUDE:g}: products of such values overflow float64 (a corrupt cell, or a "
                          "unit far too small?)")  # fmt: skip
    if is_time or a.size < 2:
        return
    spread = float(a.max() - a.min())
    if 0 < spread < MIN_SPREAD:
        raise RecordError(f"{label}: {what} {col!r} spans only {spread:g} (max - min), below {MIN_SPREAD:g}: "
                          "products of its differences underflow float64; rescale it (e.g. to volts)")  # fmt: skip
    lo, mid, hi = np.percentile(a, [1, 50, 99])
    far = np.flatnonzero(np.abs(a - mid) > OUTLIER_FACTOR * (hi - lo)) if hi > lo else np.zeros(0, dtype=int)
    if far.size:
        k = far[0]
        raise RecordError(f"{path}: {raw.where} {raw.rows[k]}, {what} {col!r}: {a[k]:g} lies more than "
                          f"{OUTLIER_FACTOR:g} times the column's central range ({hi - lo:g}, 1st to 99th "
                          f"percentile) from its median {mid:g}: a corrupt cell (fix or remove the row)")  # fmt: skip


def _period(path: Path, label: str, raw: Raw, Ts: float | None) -> float:
    if raw.t is None:
        if Ts is None:
            tried = ", ".join(repr(c) for c in DEFAULT_COLUMNS["t"])
            raise RecordError(
                f"{path}: no time column (tried {tried}) and no Ts: state the sampling period with Ts=... "
                "or name the time column with columns={'t': ...}"
            )
        return float(Ts)
    t, rows = raw.t, raw.rows
    if t.size < 2:
        if Ts is None:
            raise RecordError(f"{label}: a single sample: the time column gives no period; state Ts=...")
        return float(Ts)
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        k = back[0] + 1
        verb = "goes back" if dt[back[0]] < 0 else "stands still"
        raise RecordError(f"{label}: {raw.where} {rows[k]}: time {verb} from {num(t[k - 1])} to {num(t[k])}")
    step = float(np.median(dt))
    gaps = np.flatnonzero(dt > GAP_FACTOR * step)
    if gaps.size:
        k = gaps[0] + 1
        raise RecordError(f"{label}: gap at {raw.where} {rows[k]}: t jumps from {num(t[k - 1])} to {num(t[k])}")
    dev = np.abs(dt - step) / step
    off = np.flatnonzero(dev > TS_REL_TOL)
    if off.size:
        k = off[0] + 1
        raise RecordError(
            f"{label}: {raw.where} {rows[k]}: time step {dt[off[0]]:g} differs from the median step {step:g} "
            f"by {dev[off[0]]:.2g} (relative; tolerance {TS_REL_TOL:g}): the time column is not uniform"
        )
    from_file = float((t[-1] - t[0]) / (t.size - 1))
    if Ts is not None and abs(from_file - Ts) > TS_REL_TOL * Ts:
        raise RecordError(
            f"{label}: stated Ts = {Ts:g} disagrees with the time column {raw.t_col!r} (period {from_file:g})"
        )
    return from_file if Ts is None else float(Ts)
