"""Reading measured records from CSV and NPZ files into raw columns (`records` checks them).

Every problem is a `RecordError` whose one-line message names the file and the row or the column.
"""

from __future__ import annotations

import csv
import math
import zipfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .artifacts import open_error

#: Column names tried, in order, for each role when `columns` does not name one.
DEFAULT_COLUMNS: dict[str, tuple[str, ...]] = {
    "u": ("u", "input"),
    "y": ("y", "output"),
    "t": ("t", "time", "sampling_time"),
}


class RecordError(ValueError):
    """A record file that cannot be used; the message is one line naming the file and the row or column."""

    def __init__(self, message: str) -> None:
        super().__init__(" ".join(str(message).split()))  # one line, whatever an underlying error said


@dataclass
class Raw:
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


def read_file(path: Path, names: Mapping[str, str]) -> list[Raw]:
    err = open_error(path)
    if isinstance(err, FileNotFoundError):
        raise RecordError(f"{path}: no such file")
    if isinstance(err, IsADirectoryError):
        raise RecordError(f"{path}: not a file")
    if err is not None:  # permission denied (the file's mode or a folder's): the OS's words, not a format error
        raise RecordError(f"{path}: cannot be read ({err.strerror or err})")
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


def _read_csv(path: Path, names: Mapping[str, str]) -> list[Raw]:
    try:
        with path.open(newline="", encoding="utf-8-sig") as f:  # -sig: a byte-order mark is not in the header
            reader = csv.reader(f)
            header = next(reader, None)
            while header is not None and not any(cell.strip() for cell in header):
                header = next(reader, None)  # leading blank lines
            if header is None:
                raise RecordError(f"{path}: empty file (no header row)")
            header_line = reader.line_num
            header = [cell.strip() for cell in header]
            if len(header) == 1 and any(sep in header[0] for sep in ";\t| "):
                raise RecordError(f"{path}: the header {header[0]!r} is one column: separate the columns with commas")
            u_col = _pick(path, header, names, "u", "column")
            y_col = _pick(path, header, names, "y", "column")
            t_col = _pick(path, header, names, "t", "column")
            r_col = _pick(path, header, names, "record", "column")
            wanted = [c for c in (u_col, y_col, t_col) if c is not None]
            _distinct(path, {"u": u_col, "y": y_col, "t": t_col, "record": r_col}, "column")
            twice = [c for c in [*wanted, r_col] if c is not None and header.count(c) > 1]
            if twice:
                raise RecordError(f"{path}: the header names column {twice[0]!r} {header.count(twice[0])} times; "
                                  "which one is meant is ambiguous (rename the others)")  # fmt: skip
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
        Raw(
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


def _distinct(path: Path, roles: Mapping[str, str | None], what: str) -> None:
    """Two roles may not read the same column (u = y would identify y from itself)."""
    used = [(role, c) for role, c in roles.items() if c is not None]
    for i, (role, c) in enumerate(used):
        for other, d in used[i + 1 :]:
            if c == d:
                raise RecordError(f"{path}: {what} {c!r} is both {role} and {other}; name one {what} for each")


def _number(path: Path, cell: str, where: str) -> float:
    text = cell.strip()
    if text == "":
        raise RecordError(f"{path}: {where}: empty cell")
    if "_" in text:  # float() reads 1_000 as 1000; a measured file does not mean that
        raise RecordError(f"{path}: {where}: not a number ({text!r})")
    try:
        return float(text)
    except ValueError:
        raise RecordError(f"{path}: {where}: not a number ({text!r})") from None


def _read_npz(path: Path, names: Mapping[str, str]) -> list[Raw]:
    if not zipfile.is_zipfile(path):  # np.load would read a lone .npy, or try a pickle
        raise RecordError(f"{path}: unreadable .npz: not a zip archive of .npy arrays (as numpy.savez writes)")
    _check_npz_sizes(path)
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {key: data[key] for key in data.files}
    except (zipfile.BadZipFile, ValueError, EOFError) as exc:
        raise RecordError(f"{path}: unreadable .npz ({exc})") from None
    except OSError as exc:
        raise RecordError(f"{path}: unreadable ({exc.strerror or exc})") from None
    other = sorted(key for key, a in arrays.items() if not isinstance(a, np.ndarray))
    if other:  # a member that is not an .npy file comes back as bytes
        raise RecordError(f"{path}: member {other[0]!r} is not a NumPy array (.npy); not an .npz of arrays")
    if not arrays:
        raise RecordError(f"{path}: empty .npz (no arrays)")
    if "record" in names:
        raise RecordError(f"{path}: a record column applies to CSV; an .npz numbers its records (u_0, y_0, ...)")

    # the base names present: plain ("u") and numbered ("u_0" -> "u")
    bases = sorted({key.rsplit("_", 1)[0] if _numbered(key) else key for key in arrays})
    u_base = _pick(path, bases, names, "u", "array")
    y_base = _pick(path, bases, names, "y", "array")
    t_base = _pick(path, bases, names, "t", "array")
    _distinct(path, {"u": u_base, "y": y_base, "t": t_base}, "array")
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
            if key == t_key:
                cols[key] = _seconds(path, key, a)
                continue
            if not (np.issubdtype(a.dtype, np.number) or a.dtype == np.bool_) or np.iscomplexobj(a):
                raise RecordError(f"{path}: array {key!r}: not numeric (dtype {a.dtype})")
            cols[key] = a.astype(np.float64)
        n = cols[u_key].size
        for key, a in cols.items():
            if a.size != n:
                raise RecordError(f"{path}: array {key!r} has {a.size} samples, {u_key!r} has {n}")
        raws.append(
            Raw(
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


def _seconds(path: Path, key: str, a: np.ndarray) -> np.ndarray:
    """A time array in seconds: numbers as they are, `timedelta64` in its own unit, `datetime64` from its
    first sample; booleans, strings, complex numbers and NaT are refused."""
    if np.issubdtype(a.dtype, np.timedelta64) or np.issubdtype(a.dtype, np.datetime64):
        nat = np.flatnonzero(np.isnat(a))
        if nat.size:
            raise RecordError(f"{path}: sample {nat[0] + 1}, array {key!r}: NaT (not a time)")
        span = a - a[0] if np.issubdtype(a.dtype, np.datetime64) else a
        return span / np.timedelta64(1, "s") if a.size else np.zeros(0)
    if a.dtype == np.bool_ or not np.issubdtype(a.dtype, np.number) or np.iscomplexobj(a):
        raise RecordError(f"{path}: array {key!r}: not a time (dtype {a.dtype}); give seconds as numbers, or "
                          "timedelta64 / datetime64")  # fmt: skip
    return a.astype(np.float64)


_HEADER_READERS = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}


def _check_npz_sizes(path: Path) -> None:
    """Each member's .npy header against the member's size, before any array is read: a header that claims
    more data than the member holds is refused (reading it would allocate what it claims)."""
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                if not info.filename.endswith(".npy"):
                    continue
                with z.open(info) as f:
                    try:
                        read = _HEADER_READERS.get(np.lib.format.read_magic(f))
                        shape, _, dtype = read(f) if read is not None else (None, None, None)
                    except (ValueError, EOFError):
                        continue  # not an .npy: reported when the arrays are read
                    header = f.tell()
                if shape is None:
                    continue  # a format numpy checks itself
                if dtype.hasobject:
                    continue  # refused when read (allow_pickle=False)
                claimed = math.prod(shape) * dtype.itemsize
                if claimed > info.file_size - header:
                    raise RecordError(f"{path}: member {info.filename!r} claims shape {shape} of {dtype} "
                                      f"({claimed:.3g} bytes) but holds {info.file_size - header} bytes: a "
                                      "corrupt or truncated .npz")  # fmt: skip
    except RecordError:
        raise
    except (zipfile.BadZipFile, ValueError, EOFError, OSError) as exc:
        raise RecordError(f"{path}: unreadable .npz ({exc})") from None


def _numbered(key: str) -> bool:
    base, _, tail = key.rpartition("_")
    return bool(base) and tail.isdigit()


def _index(key: str) -> int:
    return int(key.rpartition("_")[2])


# --- checks ----------------------------------------------------------------------------------------------------


def num(x: float) -> str:
    """A time value as written in the file (the shortest text that reads back to the same float)."""
    return repr(float(x))
