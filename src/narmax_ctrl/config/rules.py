"""What every range check of the configuration shares: `ConfigError`, one validator per key, and the checks
of every key's shape (finite numbers, list lengths and orders).

A validator registers the keys it checks with `owns`; a key (and every key under it) has exactly one, and
`require` / `shared` / `refuse` refuse, as a programming error, a key that the validator running them does
not own. A validator of a node (`offline_checks`: the `offline:` node) names its keys relative to it;
`under("offline")` makes the messages name them in full.
"""

from __future__ import annotations

import functools
import itertools
import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import fields, is_dataclass
from typing import Any, TypeVar

from .. import arguments as arg
from ..online.settings import Case3Settings


class ConfigError(ValueError):
    """A configuration value is out of its allowed range."""


F = TypeVar("F", bound=Callable[..., Any])

#: every validated key (relative to the node its validator is given) -> the validator that owns it
OWNERS: dict[str, str] = {}
#: the validator running now: its name and the keys it owns
_running: ContextVar[tuple[str, tuple[str, ...]] | None] = ContextVar("running", default=None)
#: the path of the node the running validators are given ("" at the top, "offline." for the offline stage's)
_prefix: ContextVar[str] = ContextVar("prefix", default="")


def _covers(owned: str, key: str) -> bool:
    return key == owned or key.startswith(owned + ".")


def owns(*keys: str) -> Callable[[F], F]:
    """Register the decorated function as the one validator of `keys` (each with every key under it)."""

    def register(fn: F) -> F:
        name = f"{fn.__module__}.{fn.__qualname__}"
        for key in keys:
            clash = next((k for k in OWNERS if _covers(k, key) or _covers(key, k)), None)
            if clash is not None:
                raise RuntimeError(f"{key}: {OWNERS[clash]} validates {clash} already; one validator per key")
            OWNERS[key] = name

        @functools.wraps(fn)
        def run(*args: Any, **kwargs: Any) -> Any:
            token = _running.set((name, keys))
            try:
                return fn(*args, **kwargs)
            finally:
                _running.reset(token)

        return run  # type: ignore[return-value]

    return register


@contextmanager
def under(node: str) -> Iterator[None]:
    """Inside: the keys the validators check are those of the node `node` (named `<node>.<key>`)."""
    token = _prefix.set(f"{_prefix.get()}{node}.")
    try:
        yield
    finally:
        _prefix.reset(token)


def full_key(key: str) -> str:
    """`key` as the configuration names it; a programming error where the running validator does not own it."""
    running = _running.get()
    if running is not None and not any(_covers(k, key) for k in running[1]):
        owner = next((v for k, v in OWNERS.items() if _covers(k, key)), "no validator")
        raise AssertionError(f"{running[0]} checks {key}, which {owner} owns (one validator per key)")
    return _prefix.get() + key


def named(key: str) -> str:
    """Another key as the configuration names it, for a message (a rule that compares with it)."""
    return _prefix.get() + key


def require(ok: bool, key: str, rule: str, value: Any) -> None:
    """A `ConfigError` "<key> must be <rule> (got <value>)" unless `ok`."""
    arg.require(ok, full_key(key), rule, value, ConfigError)


def refuse(key: str, why: str) -> None:
    """A `ConfigError` "<key><why>" (`why` starts with its own separator)."""
    raise ConfigError(f"{full_key(key)}{why}")


def shared(check: Any, value: Any, key: str, *args: Any) -> Any:
    """The Python API's check `check` (`narmax_ctrl.arguments`) of `value` under the key `key`, its refusal a
    `ConfigError`: a configuration and a constructor share their range rules."""
    try:
        return check(value, full_key(key), *args)
    except (TypeError, ValueError) as exc:
        raise ConfigError(str(exc)) from None


def is_count(value: Any, lo: int) -> bool:
    """`value` is an integer (not a bool) >= `lo`."""
    return isinstance(value, int) and not isinstance(value, bool) and value >= lo


# -- the shape of every key ----------------------------------------------------------------------------------
def check_finite(node: Any, prefix: str = "") -> None:
    """Every float in the tree is finite."""
    for f in fields(node):
        value, key = getattr(node, f.name), f"{prefix}{f.name}"
        if is_dataclass(value):
            check_finite(value, key + ".")
        elif isinstance(value, float):
            require(math.isfinite(value), key, "a finite number", value)
        elif isinstance(value, list):
            flat = [v for row in value for v in (row if isinstance(row, list) else [row])]
            require(all(math.isfinite(v) for v in flat if isinstance(v, float)), key, "finite numbers", value)


#: the list-valued keys of fixed length: how many values, what they are (for messages), the order they must be
#: in ("increasing": strictly; None: any); a tuple default of Case 3's settings (`_case3_lists`) is one too
FIXED_LISTS: dict[str, tuple[int, str, str | None]] = {
    "plant.x0": (2, "i_L, v_C", None),
    "case.K1": (2, "a row of gains for each of the two rules", None),
    "case.K2": (2, "one integral gain per rule", None),
    "scenario.load_step": (2, "time, value", None),
    "scenario.vin_step": (2, "time, value", None),
    "offline.data.split": (3, "train, validation, test", None),
    "offline.model.echo_estimate.simplex": (4, "tau0, tau1 / tau0, omega, phi", None),
    "offline.model.echo_estimate.fine_simplex": (4, "tau0, tau1 / tau0, omega, phi", None),
}
#: the list-valued keys of any length whose values must increase strictly (times)
INCREASING_LISTS = ("scenario.reference.table_t",)


def _case3_lists() -> dict[str, tuple[int, str, str | None]]:
    """Case 3's tuple-valued settings (bands: [lo, hi]) as fixed-length, increasing lists."""
    return {f"case.{f.name}": (len(f.default), "lo, hi", "increasing") for f in fields(Case3Settings)
            if isinstance(f.default, tuple)}  # fmt: skip


def value_at(cfg: Any, key: str) -> Any:
    """The value of a dotted key, or None where a part of it is absent (a plug-in, another case)."""
    node = cfg
    for part in key.split("."):
        node = node.get(part) if isinstance(node, dict) else getattr(node, part, None)
        if node is None:
            return None
    return node


def check_lists(cfg: Any) -> None:
    """Every list-valued key: its length (where fixed), its order (where one is required), finite numbers."""
    shapes = FIXED_LISTS | _case3_lists() | dict.fromkeys(INCREASING_LISTS, (None, "", "increasing"))
    for key, (length, names, order) in shapes.items():
        value = value_at(cfg, key)
        if not isinstance(value, list | tuple):
            continue
        if length is not None and len(value) != length:
            refuse(key, f" must have {length} values ({names}) (got {len(value)}: {list(value)!r})")
        flat = [v for row in value for v in (row if isinstance(row, list | tuple) else [row])]
        numbers = all(isinstance(v, int | float) and not isinstance(v, bool) for v in flat)
        require(numbers and all(math.isfinite(v) for v in flat), key, "a list of finite numbers", list(value))
        if order == "increasing" and any(b <= a for a, b in itertools.pairwise(value)):
            refuse(key, f" must increase strictly (got {list(value)!r})")
