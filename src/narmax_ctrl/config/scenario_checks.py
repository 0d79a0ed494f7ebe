"""Range checks of the plant's period and the scenario (its reference, input bounds and online-only changes),
and the reference keys its kind does not read."""

from __future__ import annotations

from typing import Any

from .. import arguments as arg
from .rules import ConfigError, full_key, owns, require, shared
from .schema import ReferenceCfg, ScenarioCfg

#: the keys of the shipped reference each kind reads
REFERENCE_KEYS: dict[str, tuple[str, ...]] = {
    "sine": ("amplitude", "omega", "offset", "phase"),
    "step": ("step_initial", "step_final", "step_time"),
    "table": ("table_t", "table_r"),
    "file": ("file",),
}


@owns("plant.Ts")
def check_plant(plant: Any) -> None:
    """The plant's sampling period (its other values are its constructor's business: `build.plant`)."""
    shared(arg.positive, plant.Ts, "plant.Ts")


@owns("scenario.load_step", "scenario.vin_step", "scenario.u_min", "scenario.u_max")
def check_scenario(scenario: ScenarioCfg) -> None:
    """The input bounds and the plant changes applied online; the reference (`check_reference`)."""
    for key in ("load_step", "vin_step"):
        step = getattr(scenario, key)
        require(step is None or (len(step) == 2 and step[0] >= 0 and step[1] > 0), f"scenario.{key}",
                "[time >= 0, value > 0] or null", step)  # fmt: skip
    try:
        arg.ordered(scenario.u_min, scenario.u_max, full_key("scenario.u_min"), full_key("scenario.u_max"))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    check_reference(scenario.reference)


@owns("scenario.reference")
def check_reference(ref: Any) -> None:
    """The shipped reference's keys of its kind (a plug-in's are its constructor's business)."""
    if not isinstance(ref, ReferenceCfg):
        return
    kinds = tuple(REFERENCE_KEYS)
    require(ref.kind in kinds, "scenario.reference.kind", f"one of {kinds}", ref.kind)
    if ref.kind == "sine":  # a constant is kind=step; a negative frequency is a phase shift
        require(ref.omega > 0, "scenario.reference.omega", "> 0 [rad/s]", ref.omega)
    if ref.kind == "step":  # a step before the run starts is a constant: say so with step_time=0
        require(ref.step_time >= 0, "scenario.reference.step_time", ">= 0 [s]", ref.step_time)
    if ref.kind == "file":
        require(bool(ref.file and ref.file.strip()), "scenario.reference.file",
                "a CSV file with the columns t, r (for kind=file)", ref.file)  # fmt: skip


def reference_unused(ref: Any) -> dict[str, str]:
    """The keys of the shipped reference its kind does not read, each with why (none for a plug-in)."""
    if not isinstance(ref, ReferenceCfg):
        return {}
    return {f"scenario.reference.{k}": f"scenario.reference.kind={ref.kind} does not read it"
            for ks in REFERENCE_KEYS.values() for k in ks if k not in REFERENCE_KEYS.get(ref.kind, ks)}  # fmt: skip
