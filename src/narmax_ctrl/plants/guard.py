"""The boundary where a plant's values enter our code: every call checked, every fault one `PlantError` line.

A plant may be a user's plug-in: its `reset`, `step`, `state`, `t` or `simulate` may raise, or return what
the loop cannot use (`None`, a string, an array, NaN). `Guarded` is the plant as the closed loop and the
offline stage drive it: each such fault becomes a `PlantError` that names the class, the method and what
went wrong, so the caller can stop cleanly (the closed loop keeps the steps it has done).
"""

from __future__ import annotations

import math
import numbers
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from .base import Plant, SimResult


class PluginError(RuntimeError):
    """A user's plug-in (plant, controller, reference) raised, or returned what its interface does not promise."""


class PlantError(PluginError):
    """A plant's method raised, or returned a value that is not what the `Plant` interface promises."""


class ControllerError(PluginError):
    """A plug-in controller's `step` raised, or returned no real number."""


def plugin_step(controller: Any) -> Callable[[Any], float]:
    """The controller's `step` as the closed loop calls it: a plug-in's (a class outside narmax_ctrl) checked,
    its faults as a `ControllerError` naming it; the package's own controllers called as they are."""
    if type(controller).__module__.split(".")[0] == "narmax_ctrl":
        return controller.step
    name = type(controller).__name__

    def step(obs: Any) -> float:
        try:
            u = controller.step(obs)
        except Exception as exc:
            raise ControllerError(f"controller {name}.step raised {type(exc).__name__}: {exc}") from exc
        v = _number(u)
        if v is None:
            raise ControllerError(f"controller {name}.step returned {_kind(u)}, not a number")
        return v

    return step


def reference_values(reference: Any, t: np.ndarray) -> np.ndarray:
    """`reference(t)` for the times `t`, as finite floats of their shape; a plug-in's fault as a `PluginError`."""
    name = type(reference).__name__
    try:
        r = np.asarray(reference(t), dtype=float)
    except Exception as exc:
        raise PluginError(f"reference {name}(t) raised {type(exc).__name__}: {exc}") from exc
    if r.shape != np.shape(t):
        raise PluginError(f"reference {name}(t) returned an array of shape {r.shape} for {np.size(t)} times")
    if not np.isfinite(r).all():
        raise PluginError(f"reference {name}(t) is not finite at t = {float(np.asarray(t)[~np.isfinite(r)][0]):.6g} s")
    return r


def _kind(value: Any) -> str:
    """What `value` is, for a message: the value itself when short, else its type (and shape)."""
    if isinstance(value, np.ndarray):
        return f"an array of shape {value.shape}"
    text = repr(value)
    return text if len(text) <= 40 else f"a {type(value).__name__}"


def _number(value: Any) -> float | None:
    """`value` as a float when it is one real number (a bool is not), else None."""
    if type(value) is float:
        return value
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        return None
    return float(value)


class Guarded(Plant):
    """`plant` with each call checked: what it raises, or returns unusable, raises `PlantError` instead.

    The state's length is the plant's `state_names` where it names them, else what `reset` leaves.
    `during`: where the plant is driven, for the message (", in the step probe")."""

    def __init__(self, plant: Plant, during: str = "") -> None:
        plant = plant.plant if isinstance(plant, Guarded) else plant
        super().__init__(plant.Ts)
        self.plant, self.during = plant, during
        self.name = type(plant).__name__
        self.state_names, self.output_name = plant.state_names, plant.output_name
        self.n_states: int | None = len(plant.state_names) or None

    def _raised(self, exc: Exception, method: str) -> PlantError:
        """`exc` as a `PlantError` naming the plant's method it came from and the line that raised it."""
        frames = list(traceback.walk_tb(exc.__traceback__))
        mine = [f.f_code.co_name for f, _ in frames if f.f_locals.get("self") is self.plant]
        where = ""
        if frames:
            last = traceback.extract_tb(exc.__traceback__)[-1]
            where = f" ({Path(last.filename).name}:{last.lineno})"
        return PlantError(f"plant {self.name}.{mine[-1] if mine else method} raised {type(exc).__name__}: {exc}"
                          f"{where}{self.during}")  # fmt: skip

    def _call(self, method: str, fn: Callable[..., Any], *args: Any) -> Any:
        try:
            return fn(*args)
        except Exception as exc:  # a plug-in's own fault, whatever it is
            raise self._raised(exc, method) from exc

    def _bad(self, method: str, what: str) -> PlantError:
        return PlantError(f"plant {self.name}.{method} returned {what}{self.during}")

    def _output(self, method: str, value: Any) -> float:
        y = _number(value)
        if y is None:
            raise self._bad(method, f"{_kind(value)}, not one real number")
        if not math.isfinite(y):
            raise self._bad(method, f"a non-finite output y = {y}")
        return y

    def reset(self) -> float:
        y = self._output("reset", self._call("reset", self.plant.reset))
        if self.n_states is None:
            self.n_states = len(self.state)
        return y

    def step(self, u: float) -> float:
        try:
            y = self.plant.step(u)
        except Exception as exc:
            raise self._raised(exc, "step") from exc
        return y if type(y) is float and math.isfinite(y) else self._output("step", y)

    @property
    def noise_free_output(self) -> float | None:  # type: ignore[override]
        """The plant's output before its measurement noise, where it gives one as a finite number."""
        v = _number(getattr(self.plant, "noise_free_output", None))
        return v if v is not None and math.isfinite(v) else None

    @property
    def t(self) -> float:
        t = _number(self._call("t", lambda: self.plant.t))
        if t is None or not math.isfinite(t):
            raise self._bad("t", "a time that is not a finite number")
        return t

    @property
    def state(self) -> tuple[float, ...]:
        try:
            x = self.plant.state
        except Exception as exc:
            raise self._raised(exc, "state") from exc
        if type(x) is tuple and len(x) == self.n_states:  # the common case first: a tuple of finite floats
            for v in x:
                if type(v) is not float or not math.isfinite(v):
                    break
            else:
                return x
        try:
            values = tuple(_number(v) for v in x)
        except TypeError:
            raise self._bad("state", f"{_kind(x)}, not a sequence of numbers") from None
        if any(v is None or not math.isfinite(v) for v in values):
            raise self._bad("state", f"{_kind(x)}, not finite numbers")
        if self.n_states is not None and len(values) != self.n_states:
            names = self.plant.state_names
            expected = f"its state_names {names}" if names else "after reset"
            raise self._bad("state", f"{len(values)} values where {expected} gave {self.n_states}")
        return values  # type: ignore[return-value]

    def simulate(self, u_sequence: np.ndarray, reset: bool = True) -> SimResult:
        """The interface's loop over the checked `step` and `state`; a plant's own `simulate` checked on its result."""
        if type(self.plant).simulate is Plant.simulate:
            return super().simulate(u_sequence, reset)
        res = self._call("simulate", self.plant.simulate, u_sequence, reset)
        y = getattr(res, "y", None)
        try:
            y = np.asarray(y, dtype=float)
        except (TypeError, ValueError):
            raise self._bad("simulate", f"outputs {_kind(y)}, not numbers") from None
        n = np.size(u_sequence)
        if y.shape != (n,):
            raise self._bad("simulate", f"outputs of shape {y.shape} for {n} inputs")
        bad = np.flatnonzero(~np.isfinite(y))
        if bad.size:
            raise self._bad("simulate", f"a non-finite output y = {y[bad[0]]} at sample {bad[0]} of {n}")
        return res

    def steady_input(self, y: np.ndarray | float) -> np.ndarray | float:
        """The plant's steady inputs for `y`, of its shape (NotImplementedError where it has no inverse)."""
        try:
            need = self.plant.steady_input(y)
        except NotImplementedError:
            raise
        except Exception as exc:
            raise self._raised(exc, "steady_input") from exc
        try:
            need = np.asarray(need, dtype=float)
        except (TypeError, ValueError):
            raise self._bad("steady_input", f"{_kind(need)}, not numbers") from None
        if need.shape != np.shape(y):
            raise self._bad("steady_input", f"shape {need.shape} for outputs of shape {np.shape(y)}")
        return need
