"""Configuration -> objects: the one place that constructs plants, references, controllers and models.

Every component is a class named by `_target_` (the shipped ones in their schema, a user's plug-in in
the user's YAML file) and built with Hydra's `instantiate` from the other keys. Values only the run
knows (the period the plant is stepped at, the seed, the input bounds, the plant and the reference a
controller may need) are passed to a constructor only when it asks for them by name. A constructor's
`ValueError` / `TypeError` (a value out of range, an argument it does not take), or any other exception a
plug-in's constructor raises, becomes a one-line `ConfigError` that names the configuration group.
"""

from __future__ import annotations

import dataclasses
import inspect
from typing import Any

import torch
from hydra.utils import get_class, instantiate

from . import rlo
from .config import (
    RESERVED,
    Case3Cfg,
    CaseCfg,
    ConfigError,
    ControllerCfg,
    ModelCfg,
    PlantCfg,
    PluginCaseCfg,
    PluginPlantCfg,
    PluginReferenceCfg,
    ReferenceCfg,
    RLOCfg,
    ScenarioCfg,
)
from .controllers import Controller
from .models import FuzzyController, NarxPlant
from .online.settings import Case3Settings
from .plants import Plant
from .pso import PSOSettings
from .signals import Reference, Sine, Step, Tabulated

#: what a run can hand to a constructor that asks for it by name, besides the configured arguments
SCENARIO_CHANGES = ("load_step", "vin_step")


def target_and_kwargs(cfg: Any) -> tuple[str, dict[str, Any]]:
    """The class path and the constructor's keyword arguments of a component's configuration."""
    if isinstance(cfg, PluginPlantCfg | PluginCaseCfg | PluginReferenceCfg):
        return cfg._target_, dict(cfg.kwargs)
    kwargs = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg) if f.name not in RESERVED}
    return cfg._target_, kwargs


def accepted(cls: Any) -> tuple[set[str], bool]:
    """The keyword arguments `cls` takes, and whether it takes any (`**kwargs`)."""
    params = inspect.signature(cls).parameters.values()
    names = {p.name for p in params if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
    return names, any(p.kind == p.VAR_KEYWORD for p in params)


def locate(group: str, target: str, base: type) -> type:
    """The class `target` names; it must derive from `base`."""
    try:
        cls = get_class(target)
    except (ImportError, ValueError, AttributeError) as exc:
        lines = [line for line in str(exc).splitlines() if line.strip()]
        raise ConfigError(f"{group}._target_: cannot import {target!r} ({lines[-1] if lines else exc}); "
                          "is its module on PYTHONPATH?") from exc  # fmt: skip
    if not issubclass(cls, base):
        raise ConfigError(f"{group}._target_: {target} is not a {base.__module__}.{base.__name__}")
    return cls


def component(group: str, cls: type, kwargs: dict[str, Any], runtime: dict[str, Any]) -> Any:
    """Instantiate `cls(**kwargs, **the runtime values it names)` (`cls` from `locate`)."""
    names, any_kwargs = accepted(cls)
    unknown = sorted(set(kwargs) - names) if not any_kwargs else []
    if unknown:
        raise ConfigError(f"{group}.{unknown[0]}: {cls.__name__} takes no such argument "
                          f"(it takes {', '.join(sorted(names - set(runtime))) or 'none'})")  # fmt: skip
    extra = {k: v for k, v in runtime.items() if k in names}
    # the configured arguments through Hydra; the run's objects passed as they are (Hydra would turn a
    # dataclass, such as a reference, into a config node)
    make = instantiate({"_target_": f"{cls.__module__}.{cls.__qualname__}", "_partial_": True, **kwargs},
                       _convert_="all")  # fmt: skip
    try:
        return make(**extra)
    except (ValueError, TypeError) as exc:
        raise ConfigError(keyed(group, exc)) from exc
    except Exception as exc:  # a plug-in's constructor (or what it calls, such as its reset) failed otherwise
        raise ConfigError(f"{group}: building {cls.__name__} raised {type(exc).__name__}: {exc}") from exc


def plant(cfg: PlantCfg, Ts: float, seed: int, scenario: ScenarioCfg | None = None) -> Plant:
    """The configured plant, stepped every `Ts`, with the scenario's online-only changes when given."""
    target, kwargs = target_and_kwargs(cfg)
    changes = {k: getattr(scenario, k) for k in SCENARIO_CHANGES if scenario is not None and getattr(scenario, k)}
    cls = locate("plant", target, Plant)
    names, any_kwargs = accepted(cls)
    missing = [k for k in changes if k not in names and not any_kwargs]
    if missing:
        raise ConfigError(f"scenario.{' / scenario.'.join(missing)} change the buck converter's load and supply; "
                          f"plant={cfg.name} has neither (set them to null)")  # fmt: skip
    return component("plant", cls, kwargs, {"Ts": Ts, "seed": seed, **changes})


def reference(cfg: ReferenceCfg | PluginReferenceCfg) -> Reference:
    """The scenario's reference `r(t)`."""
    key = "scenario.reference"
    if isinstance(cfg, PluginReferenceCfg):
        return component(key, locate(key, cfg._target_, Reference), dict(cfg.kwargs), {})
    if cfg.kind == "sine":
        return Sine(cfg.amplitude, cfg.omega, cfg.offset, cfg.phase)
    if cfg.kind == "step":
        return Step(cfg.step_initial, cfg.step_final, cfg.step_time)
    try:
        if cfg.kind == "table":
            return Tabulated(cfg.table_t, cfg.table_r)
        if cfg.kind == "file":
            if not cfg.file:
                raise ValueError("kind=file needs scenario.reference.file, a CSV path with columns t, r")
            return Tabulated.from_csv(cfg.file)
    except (ValueError, OSError) as exc:
        raise ConfigError(f"{key}: {exc}") from exc
    raise ConfigError(f"{key}.kind must be one of ('sine', 'step', 'table', 'file') (got {cfg.kind!r})")


def controller(cfg: CaseCfg, Ts: float, u_bounds: tuple[float, float], plant: Plant | None = None,
               ref: Reference | None = None) -> Controller:  # fmt: skip
    """The controller of a case that needs no offline stage (Case 1, Case 2, PI, the oracle, a plug-in)."""
    if isinstance(cfg, Case3Cfg):
        raise ConfigError("case=case3 is built around its offline stage (narmax_ctrl.experiment.case3)")
    target, kwargs = target_and_kwargs(cfg)
    cls = locate("case", target, Controller)
    reads = tuple(cls.reads_state)
    if reads and plant is not None and tuple(plant.state_names) != reads:
        has = f"the state {tuple(plant.state_names)}" if plant.state_names else "no named state"
        raise ConfigError(f"case={cfg.name}: {cls.__name__} feeds back the plant state {reads}; plant "
                          f"{type(plant).__name__} has {has}. Choose a case that reads only the output "
                          "(such as case=pi)")  # fmt: skip
    runtime = {"Ts": Ts, "u_bounds": u_bounds, "plant": plant, "reference": ref}
    return component("case", cls, kwargs, runtime)


def keyed(group: str, exc: Exception) -> str:
    """A constructor's refusal under its configuration group: `group.arg ...` where it names its argument
    first (`Kp must be > 0`), else `group: ...`."""
    text = str(exc)
    return f"{group}.{text}" if text.split(" ", 1)[0].isidentifier() else f"{group}: {text}"


def case3_settings(c: Case3Cfg) -> Case3Settings:
    """Case 3's online settings from its configuration (the same fields)."""
    names = {f.name for f in dataclasses.fields(Case3Settings)}
    try:
        settings = Case3Settings(**{k: getattr(c, k) for k in names if k != "b0_band"}, b0_band=tuple(c.b0_band))
        settings.check()
    except (ValueError, TypeError) as exc:
        raise ConfigError(keyed("case", exc)) from exc
    return settings


def rlo_settings(c: RLOCfg, seed: int, key: str) -> rlo.RLOSettings:
    """RLO's settings, the PSO variant expanded and its explicit overrides applied."""
    try:
        base = PSOSettings.variant(c.pso.variant, v_max=c.pso.v_max)
        keys = ("inertia", "c1", "c2", "per_dimension")
        given = {k: getattr(c.pso, k) for k in keys if getattr(c.pso, k) is not None}
        s = rlo.RLOSettings(
            particles=c.particles, iterations=c.iterations, epochs=c.epochs, lr=c.lr, rho=c.rho, mode=c.mode,
            final_epochs=c.final_epochs, final_optimizer=c.final_optimizer, final_lr_ratio=c.final_lr_ratio,
            pso=dataclasses.replace(base, **given), seed=seed,
        )  # fmt: skip
        s.check()
    except ValueError as exc:
        raise ConfigError(f"{key}.{exc}") from exc
    return s


def narx_model(c: ModelCfg) -> NarxPlant:
    """`NarxPlant` (28) of the configured structure (`c.S_u`, `c.S_y` resolved, `offline.scales`)."""
    try:
        return NarxPlant(c.u_lags, c.y_lags, c.hidden, c.S_u, c.S_y, c.activation)
    except ValueError as exc:
        raise ConfigError(f"offline.model.{exc}") from exc


def fuzzy_controller(c: ControllerCfg, S_u: float, S_y: float, u_bounds: tuple[float, float],
                     generator: torch.Generator | None = None) -> FuzzyController:  # fmt: skip
    """`FuzzyController` (6a) of the configured structure."""
    try:
        return FuzzyController(c.p, c.q, c.n, c.M, S_u, S_y, u_bounds, c.width_floor, generator=generator)
    except ValueError as exc:
        raise ConfigError(f"offline.controller.{exc}") from exc
