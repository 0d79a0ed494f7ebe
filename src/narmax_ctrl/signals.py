"""Reference signals `r(t)`; vectorised over time arrays.

By the index convention `r_k = r(t_{k+1})`, the desired value of `y_k`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np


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

    @property
    def period(self) -> float | None:  # type: ignore[override]
        return 2.0 * math.pi / abs(self.omega) if self.omega else None

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return self.offset + self.amplitude * np.sin(self.omega * np.asarray(t, float) + self.phase)


@dataclass(frozen=True)
class Step(Reference):
    """`initial` before `time`, `final` from `time` on."""

    initial: float = 0.0
    final: float = 12.0
    time: float = 0.0

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.where(np.asarray(t, float) < self.time, self.initial, self.final)


class Tabulated(Reference):
    """A user-supplied trajectory, linearly interpolated and held at its last value."""

    def __init__(self, t: np.ndarray, r: np.ndarray) -> None:
        t, r = np.asarray(t, float).ravel(), np.asarray(r, float).ravel()
        if t.size < 2 or t.size != r.size:
            raise ValueError(f"a tabulated reference needs >= 2 matching (t, r) points (got {t.size}, {r.size})")
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(r))):
            raise ValueError("a tabulated reference must hold finite numbers only")
        if np.any(np.diff(t) <= 0):
            raise ValueError("the time column of a tabulated reference must increase strictly")
        self.t, self.r = t, r

    @classmethod
    def from_csv(cls, path: str | Path) -> Tabulated:
        """Exactly two columns `t, r` (a header line is allowed), comma or whitespace separated."""
        path = Path(path).expanduser().resolve()
        if not path.is_file():
            raise FileNotFoundError(f"reference file not found: {path}")
        text = [line for line in path.read_text().splitlines() if line.strip()]
        skip = 0 if text and _is_numeric_row(text[0]) else 1
        if len(text) - skip < 2:
            raise ValueError(
                f"reference file {path} has {max(len(text) - skip, 0)} data rows; it needs at least 2 (t, r)"
            )
        delimiter = "," if "," in text[skip] else None
        data = np.loadtxt(path, delimiter=delimiter, skiprows=skip, ndmin=2)
        if data.shape[1] != 2:  # a third column would be ignored silently
            raise ValueError(f"reference file {path} has {data.shape[1]} column(s); it takes exactly two, t and r")
        return cls(data[:, 0], data[:, 1])

    def __call__(self, t: np.ndarray) -> np.ndarray:
        return np.interp(np.asarray(t, float), self.t, self.r)


def _is_numeric_row(line: str) -> bool:
    try:
        [float(v) for v in line.replace(",", " ").split()]
    except ValueError:
        return False
    return True
