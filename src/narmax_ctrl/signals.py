"""Reference signals `r(t)`; vectorised over time arrays.

By the index convention `r_k = r(t_{k+1})`, the desired value of `y_k`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import arguments as arg
from .artifacts import open_error


class Reference:
    """A reference trajectory; `period` is `None` when it is not periodic."""

    period: float | None = None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class Sine(Reference):
    """`offset + amplitude * sin(omega t + phase)`; the paper's is `12 sin 30t`."""

    amplitude: float = 12.0
    omega: float = 30.0
    offset: float = 0.0
    phase: float = 0.0

    def __post_init__(self) -> None:
        for name in ("amplitude", "offset", "phase"):
            object.__setattr__(self, name, arg.number(getattr(self, name), name))
        object.__setattr__(self, "omega", arg.positive(self.omega, "omega"))  # a constant is a Step

    @property
    def period(self) -> float | None:  # type: ignore[override]
        return 2.0 * math.pi / self.omega

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self.omega * np.asarray(t, float) + self.phase)


@dataclass(frozen=True)
class Step(Reference):
    """`initial` before `time`, `final` from `time` on."""

    initial: float = 0.0
    final: float = 12.0
    time: float = 0.0

    def __post_init__(self) -> None:
        for name in ("initial", "final"):
            object.__setattr__(self, name, arg.number(getattr(self, name), name))
        object.__setattr__(self, "time", arg.nonnegative(self.time, "time"))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(t, float) < self.time, self.initial, self.final)


class Tabulated(Reference):
    """A user-supplied trajectory, linearly interpolated and held at its last value."""

    def __init__(self, t: np.ndarray, r: np.ndarray) -> None:
        t, r = arg.array(t, "t", min_size=2), arg.array(r, "r", min_size=2)
        if t.size != r.size:
            raise ValueError(f"t and r must have the same length (got {t.size}, {r.size})")
        if np.any(np.diff(t) <= 0):
            raise ValueError("the time column of a tabulated reference must increase strictly")
        self.t, self.r = t, r

    @classmethod
    def from_csv(cls, path: str | Path) -> Tabulated:
        """Exactly two columns `t, r` (a header line is allowed), comma or whitespace separated.

        Blank lines and `#` comments are skipped; every problem is one `ValueError` line naming the file and
        the row."""
        path = Path(path).expanduser().resolve()
        err = open_error(path)
        if isinstance(err, FileNotFoundError | IsADirectoryError):
            raise FileNotFoundError(f"reference file not found: {path}" + (" (a folder)" if path.is_dir() else ""))
        if err is not None:  # permission denied: the OS's words
            raise OSError(f"reference file {path} cannot be read ({err.strerror or err})")
        try:
            lines = path.read_text(encoding="utf-8-sig").splitlines()  # -sig: a byte-order mark is no header
        except UnicodeDecodeError as exc:
            raise ValueError(f"reference file {path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
        rows = [(i, ln.split("#", 1)[0].strip()) for i, ln in enumerate(lines, 1)]
        rows = [(i, ln) for i, ln in rows if ln]
        semi = next(((i, ln) for i, ln in rows if ";" in ln and "," not in ln), None)
        if semi is not None:
            raise ValueError(f"reference file {path}, line {semi[0]}: the columns are separated by ';' "
                             f"({semi[1]!r}); separate them with commas or spaces")  # fmt: skip
        if rows and not _is_numeric_row(rows[0][1]):
            rows = rows[1:]  # the header
        if len(rows) < 2:
            raise ValueError(f"reference file {path} has {len(rows)} data rows; it needs at least 2 (t, r)")
        comma = "," in rows[0][1]
        values = []
        for i, ln in rows:
            cells = [c.strip() for c in ln.split(",")] if comma else ln.split()
            if len(cells) != 2:  # a third column would be ignored silently
                raise ValueError(f"reference file {path} has {len(cells)} column(s); it takes exactly two, t and r "
                                 f"(line {i}: {ln!r})")  # fmt: skip
            try:
                values.append([float(c) for c in cells])
            except ValueError:
                raise ValueError(f"reference file {path}, line {i}: not two numbers ({ln!r})") from None
        data = np.asarray(values)
        try:
            return cls(data[:, 0], data[:, 1])
        except ValueError as exc:
            raise ValueError(f"reference file {path}: {exc}") from None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, float), self.t, self.r)


def _is_numeric_row(line: str) -> bool:
    try:
        [float(v) for v in line.replace(",", " ").split()]
    except ValueError:
        return False
    return True
