"""Argument checks at the boundary of the Python API, shared with the configuration checks (`config.checks`).

Each checker returns the value in its canonical type (`float`, `int`, `bool`, a float64 array) or raises
before any work: a `TypeError` where the value is of the wrong kind (a string, `None`, a bool where a
number is meant), a `ValueError` where it is out of range (NaN, inf, a bound pair with `lo >= hi`). Every
message names the argument and the value: `Ts must be a number > 0 (got -1.0)`.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

#: seeds are handed to NumPy, torch and numba, which take unsigned 32-bit values
MAX_SEED = 2**32 - 1
#: torch threads of the offline stage
MAX_THREADS = 1024


def require(ok: bool, name: str, rule: str, value: Any, error: type[Exception] = ValueError) -> None:
    """Raise `error("<name> must be <rule> (got <value>)")` unless `ok`."""
    if not ok:
        raise error(f"{name} must be {rule} (got {value!r})")


def _is_number(value: Any) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def number(value: Any, name: str, rule: str = "finite", *, finite: bool = True) -> float:
    """`value` as a float: a real number, not a bool; finite unless `finite=False` (NaN is never allowed).

    `rule`: the range in words, for the message of a value out of it."""
    require(_is_number(value), name, "a number", value, TypeError)
    v = float(value)
    require(math.isfinite(v) if finite else not math.isnan(v), name, rule, value)
    return v


def positive(value: Any, name: str, *, finite: bool = True) -> float:
    """A number > 0 (finite unless `finite=False`)."""
    v = number(value, name, "> 0 and finite" if finite else "> 0", finite=finite)
    require(v > 0, name, "> 0", value)
    return v


def nonnegative(value: Any, name: str) -> float:
    """A finite number >= 0."""
    v = number(value, name, ">= 0 and finite")
    require(v >= 0, name, ">= 0", value)
    return v


def within(value: Any, name: str, lo: float, hi: float, *, closed: tuple[bool, bool] = (True, True)) -> float:
    """A finite number in the interval from `lo` to `hi` (`closed`: whether each end belongs to it)."""
    rule = f"in {'[' if closed[0] else '('}{lo:g}, {hi:g}{']' if closed[1] else ')'}"
    v = number(value, name, rule)
    require((v >= lo if closed[0] else v > lo) and (v <= hi if closed[1] else v < hi), name, rule, value)
    return v


def integer(value: Any, name: str, lo: int | None = None, hi: int | None = None) -> int:
    """An integer (not a bool, not a float) in `[lo, hi]` (either end open where None)."""
    ends = {(True, True): f" in [{lo}, {hi}]", (True, False): f" >= {lo}", (False, True): f" <= {hi}"}
    rule = "an integer" + ends.get((lo is not None, hi is not None), "")
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)
    require(ok, name, rule, value, TypeError)
    v = int(value)
    require((lo is None or v >= lo) and (hi is None or v <= hi), name, rule, value)
    return v


def seed(value: Any, name: str = "seed", *, optional: bool = False) -> int | None:
    """A random seed: an integer in `[0, MAX_SEED]` (None too where `optional`)."""
    if optional and value is None:
        return None
    return integer(value, name, 0, MAX_SEED)


def flag(value: Any, name: str) -> bool:
    """A bool (`True` / `False`; not 0, 1 or a string)."""
    require(isinstance(value, bool | np.bool_), name, "True or False", value, TypeError)
    return bool(value)


def choice(value: Any, name: str, options: Sequence[str]) -> str:
    """One of the strings `options`."""
    rule = f"one of {tuple(options)}"
    require(isinstance(value, str), name, rule, value, TypeError)
    require(value in options, name, rule, value)
    return value


def pair(value: Any, name: str, what: str = "two numbers (lo, hi)") -> tuple[float, float]:
    """Two finite numbers (a tuple, list or array of two; `what`: their meaning, for the message)."""
    require(isinstance(value, Sequence | np.ndarray) and not isinstance(value, str), name, what, value, TypeError)
    require(len(value) == 2, name, what, value)
    return number(value[0], f"{name}[0]"), number(value[1], f"{name}[1]")


def bounds(value: Any, name: str) -> tuple[float, float]:
    """Two finite numbers `(lo, hi)` with `lo < hi`."""
    lo, hi = pair(value, name)
    require(lo < hi, name, "(lo, hi) with lo < hi", tuple(value))
    return lo, hi


def ordered(lo: Any, hi: Any, lo_name: str, hi_name: str) -> tuple[float, float]:
    """Two finite numbers given apart, `lo < hi`."""
    a, b = number(lo, lo_name), number(hi, hi_name)
    require(a < b, lo_name, f"< {hi_name} = {b:g}", lo)
    return a, b


def instance(value: Any, name: str, cls: type | tuple[type, ...], what: str) -> Any:
    """`value` unchanged where it is an instance of `cls` (`what`: the kind in words, for the message)."""
    require(isinstance(value, cls), name, what, value, TypeError)
    return value


def array(value: Any, name: str, *, min_size: int = 1) -> np.ndarray:
    """A 1-D float64 array of at least `min_size` finite numbers (a copy)."""
    try:
        kind = np.asarray(value).dtype if not isinstance(value, str | bytes) and value is not None else None
    except ValueError:  # a ragged nesting
        kind = np.dtype(object)
    if kind is None or kind.kind not in "iuf":
        what = type(value).__name__ if kind is None or kind.kind == "O" else f"{kind} values"
        raise TypeError(f"{name} must be a 1-D array of numbers (got {what})")
    a = np.array(value, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f"{name} must be a 1-D array (got shape {a.shape})")
    if a.size < min_size:
        raise ValueError(f"{name} must hold at least {min_size} samples (got {a.size})")
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ValueError(f"{name} must hold finite numbers only (got {a[bad[0]]} at index {bad[0]})")
    return a
