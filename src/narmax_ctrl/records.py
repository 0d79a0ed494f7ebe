"""Measured input/output records: loading, checking, and the records shipped with the package.

A record is one experiment: an input `u`, an output `y` and the sampling period `Ts`. Files are CSV
(with a header row) or NPZ; `load_records` checks every value and reports any problem as a
`RecordError` whose one-line message names the file and the row or the column.
"""

from __future__ import annotations

import csv
import logging
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from os import PathLike
from pathlib import Path

import numpy as np

__all__ = ["DEFAULT_COLUMNS", "Record", "RecordError", "dataset_path", "load_records"]

log = logging.getLogger(__name__)

#: Column names tried, in order, for each role when `columns` does not name one.
DEFAULT_COLUMNS: dict[str, tuple[str, ...]] = {
    "u": ("u", "input"),
    "y": ("y", "output"),
    "t": ("t", "time", "sampling_time"),
}
#: Largest relative deviation of a time step from the median step for the time column to count as uniform,
#: and largest relative disagreement between a stated `Ts` and the period of the time column.
TS_REL_TOL = 1e-3
#: A step longer than this many median steps is reported as a gap (a missing stretch of samples).
GAP_FACTOR = 1.5
#: Default for the fewest samples a record may have.
MIN_SAMPLES = 50
DATASETS_PACKAGE = "narmax_ctrl.datasets"
_ROLES = ("u", "y", "t", "record")
_NON_DATA_SUFFIXES = (".py", ".pyc")


class RecordError(ValueError):
    """A record file that cannot be used; the message is one line naming the file and the row or column."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))  # one line, whatever an underlying error said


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


@dataclass
class _Raw:
    """Columns of one record as read from a file, before the checks common to CSV and NPZ."""

    name: str
    u: np.ndarray
    y: np.ndarray
    t: np.ndarray | None
    rows: np.ndarray  # the 1-based row (CSV) or sample (NPZ) number of each sample, for messages
    u_col: str
    y_col: str
    t_col: str | None
    where: str  # "row" (CSV) or "sample" (NPZ)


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
    `Ts` (which, when the time column agrees with it, is the value returned). Each record is checked: finite numbers
    only, at least `min_samples` samples, an input and an output that are not constant.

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
        for raw in _read_file(p, names):
            records.append(_check(p, raw, Ts, min_samples))
    log.info("loaded %d record(s) from %d file(s)", len(records), len(paths))
    return records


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


def _read_file(path: Path, names: Mapping[str, str]) -> list[_Raw]:
    if not path.exists():
        raise RecordError(f"{path}: no such file")
    if not path.is_file():
        raise RecordError(f"{path}: not a file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return _read_csv(path, names)
    if suffix == ".npz":
        return _read_npz(path, names)
    raise RecordError(f"{path}: unsupported file type {path.suffix!r} (use .csv or .npz)")


def _pick(path: Path, available: Sequence[str], names: Mapping[str, str], role: str, what: str) -> str | None:
    """The column (or array base name) for `role`: the one named in `names`, else the first default present."""
    if role in names:
        if names[role] not in available:
            raise RecordError(
                f"{path}: {what} {names[role]!r} ({role}) absent; {what}s there: {', '.join(map(repr, available))}"
            )
        return names[role]
    for candidate in DEFAULT_COLUMNS.get(role, ()):
        if candidate in available:
            return candidate
    if role in ("u", "y"):
        tried = " or ".join(repr(c) for c in DEFAULT_COLUMNS[role])
        raise RecordError(
            f"{path}: no {role} {what} (tried {tried}; name it with columns={{'{role}': ...}}); "
            f"{what}s there: {', '.join(map(repr, available))}"
        )
    return None


def _read_csv(path: Path, names: Mapping[str, str]) -> list[_Raw]:
    try:
        with path.open(newline="", encoding="utf-8") as f:
            reader = csv.reader(f)
            header = next(reader, None)
            while header is not None and not any(cell.strip() for cell in header):
                header = next(reader, None)  # leading blank lines
            if header is None:
                raise RecordError(f"{path}: empty file (no header row)")
            header_line = reader.line_num
            header = [cell.strip() for cell in header]
            u_col = _pick(path, header, names, "u", "column")
            y_col = _pick(path, header, names, "y", "column")
            t_col = _pick(path, header, names, "t", "column")
            r_col = _pick(path, header, names, "record", "column")
            wanted = [c for c in (u_col, y_col, t_col) if c is not None]
            index = {c: header.index(c) for c in [*wanted, *([r_col] if r_col else [])]}
            values: dict[str, list[float]] = {c: [] for c in wanted}
            ids: list[str] = []
            rows: list[int] = []
            for cells in reader:
                row = reader.line_num - header_line
                if not any(cell.strip() for cell in cells):
                    continue  # a blank line (e.g. at the end of the file)
                if len(cells) != len(header):
                    raise RecordError(f"{path}: row {row}: {len(cells)} fields, the header has {len(header)}")
                for c in wanted:
                    values[c].append(_number(path, cells[index[c]], f"row {row}, column {c!r}"))
                if r_col is not None:
                    ids.append(cells[index[r_col]].strip())
                rows.append(row)
    except UnicodeDecodeError as exc:
        raise RecordError(f"{path}: unreadable (not UTF-8 text: {exc.reason} at byte {exc.start})") from None
    except csv.Error as exc:
        raise RecordError(f"{path}: unreadable CSV ({exc})") from None
    except OSError as exc:
        raise RecordError(f"{path}: unreadable ({exc.strerror or exc})") from None
    if not rows:
        raise RecordError(f"{path}: no data rows after the header")

    cols = {c: np.asarray(v, dtype=np.float64) for c, v in values.items()}
    row_numbers = np.asarray(rows)
    blocks = [(path.stem, 0, len(rows))] if r_col is None else _blocks(path, ids, rows, r_col)
    return [
        _Raw(
            name=name,
            u=cols[u_col][a:b],
            y=cols[y_col][a:b],
            t=None if t_col is None else cols[t_col][a:b],
            rows=row_numbers[a:b],
            u_col=u_col,
            y_col=y_col,
            t_col=t_col,
            where="row",
        )
        for name, a, b in blocks
    ]


def _blocks(path: Path, ids: list[str], rows: list[int], r_col: str) -> list[tuple[str, int, int]]:
    """(name, start, stop) of each run of consecutive rows with the same record id."""
    blocks: list[tuple[str, int, int]] = []
    seen: set[str] = set()
    start = 0
    for i in range(1, len(ids) + 1):
        if i < len(ids) and ids[i] == ids[start]:
            continue
        rid = ids[start]
        if rid == "":
            raise RecordError(f"{path}: row {rows[start]}, column {r_col!r}: empty record id")
        name = f"{path.stem}/{rid}" if rid not in seen else f"{path.stem}/{rid}@row{rows[start]}"
        seen.add(rid)
        blocks.append((name, start, i))
        start = i
    return blocks


def _number(path: Path, cell: str, where: str) -> float:
    text = cell.strip()
    if text == "":
        raise RecordError(f"{path}: {where}: empty cell")
    try:
        return float(text)
    except ValueError:
        raise RecordError(f"{path}: {where}: not a number ({text!r})") from None


def _read_npz(path: Path, names: Mapping[str, str]) -> list[_Raw]:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: np.asarray(data[key]) for key in data.files}
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise RecordError(f"{path}: unreadable .npz ({exc})") from None
    except OSError as exc:
        raise RecordError(f"{path}: unreadable ({exc.strerror or exc})") from None
    if not arrays:
        raise RecordError(f"{path}: empty .npz (no arrays)")
    if "record" in names:
        raise RecordError(f"{path}: a record column applies to CSV; an .npz numbers its records (u_0, y_0, ...)")

    # the base names present: plain ("u") and numbered ("u_0" -> "u")
    bases = sorted({key.rsplit("_", 1)[0] if _numbered(key) else key for key in arrays})
    u_base = _pick(path, bases, names, "u", "array")
    y_base = _pick(path, bases, names, "y", "array")
    t_base = _pick(path, bases, names, "t", "array")
    if u_base in arrays:  # the single-record form
        keys = [(path.stem, u_base, y_base, t_base if t_base in arrays else None)]
        if y_base not in arrays:
            raise RecordError(f"{path}: array {u_base!r} is there but not {y_base!r}")
    else:
        keys = []
        i = 0
        while f"{u_base}_{i}" in arrays:
            t_key = f"{t_base}_{i}" if t_base is not None and f"{t_base}_{i}" in arrays else None
            if f"{y_base}_{i}" not in arrays:
                raise RecordError(f"{path}: array {u_base + '_' + str(i)!r} is there but not {y_base + '_' + str(i)!r}")
            keys.append((f"{path.stem}/{i}", f"{u_base}_{i}", f"{y_base}_{i}", t_key))
            i += 1
        if not keys:
            raise RecordError(f"{path}: no array {u_base!r} or {u_base}_0; arrays there: {', '.join(sorted(arrays))}")
        stray = sorted(k for k in arrays if _numbered(k) and k.rsplit("_", 1)[0] == u_base and _index(k) >= i)
        if stray:
            raise RecordError(
                f"{path}: array {stray[0]!r} does not follow {u_base}_0 ... {u_base}_{i - 1} without a hole"
            )

    raws = []
    for name, u_key, y_key, t_key in keys:
        cols = {}
        for key in (u_key, y_key, t_key):
            if key is None:
                continue
            a = arrays[key]
            if a.ndim != 1:
                raise RecordError(
                    f"{path}: array {key!r} has shape {a.shape}; arrays must be 1-D (several records: {key}_0, ...)"
                )
            if not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_):
                raise RecordError(f"{path}: array {key!r}: not numeric (dtype {a.dtype})")
            cols[key] = a.astype(np.float64)
        n = cols[u_key].size
        for key, a in cols.items():
            if a.size != n:
                raise RecordError(f"{path}: array {key!r} has {a.size} samples, {u_key!r} has {n}")
        raws.append(
            _Raw(
                name=name,
                u=cols[u_key],
                y=cols[y_key],
                t=None if t_key is None else cols[t_key],
                rows=np.arange(1, n + 1),
                u_col=u_key,
                y_col=y_key,
                t_col=t_key,
                where="sample",
            )
        )
    return raws


def _numbered(key: str) -> bool:
    base, _, tail = key.rpartition("_")
    return bool(base) and tail.isdigit()


def _num(x: float) -> str:
    """A time value as written in the file (the shortest text that reads back to the same float)."""
    return repr(float(x))


def _index(key: str) -> int:
    return int(key.rpartition("_")[2])


# --- checks ----------------------------------------------------------------------------------------------------


def _check(path: Path, raw: _Raw, Ts: float | None, min_samples: int) -> Record:
    what = "column" if raw.where == "row" else "array"
    label = f"{path}" if raw.name == path.stem else f"{path} (record {raw.name})"
    for col, a in ((raw.u_col, raw.u), (raw.y_col, raw.y), (raw.t_col, raw.t)):
        if a is None:
            continue
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            kind = "NaN" if math.isnan(a[bad[0]]) else "infinite value"
            raise RecordError(f"{path}: {raw.where} {raw.rows[bad[0]]}, {what} {col!r}: {kind}")
    n = raw.u.size
    if n < min_samples:
        raise RecordError(f"{label}: {n} samples, fewer than min_samples = {min_samples}")
    for col, a, role in ((raw.u_col, raw.u, "input"), (raw.y_col, raw.y, "output")):
        if np.all(a == a[0]):
            raise RecordError(
                f"{label}: {what} {col!r} has the single value {a[0]:g}: a constant {role}, nothing to identify"
            )
    period = _period(path, label, raw, Ts)
    return Record(u=raw.u, y=raw.y, Ts=period, name=raw.name)


def _period(path: Path, label: str, raw: _Raw, Ts: float | None) -> float:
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
        raise RecordError(f"{label}: {raw.where} {rows[k]}: time {verb} from {_num(t[k - 1])} to {_num(t[k])}")
    step = float(np.median(dt))
    gaps = np.flatnonzero(dt > GAP_FACTOR * step)
    if gaps.size:
        k = gaps[0] + 1
        raise RecordError(f"{label}: gap at {raw.where} {rows[k]}: t jumps from {_num(t[k - 1])} to {_num(t[k])}")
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
