"""A composed configuration made ready for its checks and its command: the plug-in nodes and the reference
typed (`normalize`), the run-level values left to the scenario filled in (`resolve`), and the controller's
period (`controller_period`: the one place that says a case's `Ts` defaults to the plant's)."""

from __future__ import annotations

import dataclasses
from dataclasses import fields
from typing import Any

from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from .. import arguments as arg
from .overrides import composition_message
from .rules import ConfigError
from .schema import PluginCaseCfg, PluginPlantCfg, PluginReferenceCfg, ReferenceCfg, RunOnlineConfig


def _plugin(group: str, node: Any, cls: type) -> Any:
    """A user's component (a plain mapping with `_target_`) as its typed plug-in configuration."""
    if not isinstance(node, dict):
        return node
    d = dict(node)
    if "_target_" not in d:
        raise ConfigError(f"{group}: a plug-in names its class with _target_: module.Class (got the keys {sorted(d)})")
    target = d.pop("_target_")
    own = {f.name for f in fields(cls)}
    common = {k: d.pop(k) for k in ("name", "Ts") if k in d and k in own}
    if "name" in own:
        common.setdefault("name", target.rsplit(".", 1)[-1])
    if cls is PluginPlantCfg:  # a case may leave its period to the plant; a plant cannot
        arg.require("Ts" in common, "plant.Ts", "given in a plug-in plant's YAML (its sampling period [s])", None,
                    ConfigError)  # fmt: skip
    return cls(_target_=target, kwargs=d, **common)


def _reference(node: Any) -> Any:
    """A scenario's reference typed: a built-in kind (a mapping without `_target_`, as a user's scenario file
    writes it: `{kind: sine, amplitude: 2}`) as a `ReferenceCfg`, a plug-in (with `_target_`) as its own."""
    if node is None:
        return ReferenceCfg()
    if isinstance(node, ReferenceCfg | PluginReferenceCfg):
        return node
    if not isinstance(node, dict):
        raise ConfigError(f"scenario.reference must be a mapping: kind: sine | step | table | file with its keys, or "
                          f"a plug-in's _target_: module.Class with its arguments (got {node!r})")  # fmt: skip
    if "_target_" in node:
        return _plugin("scenario.reference", node, PluginReferenceCfg)
    keys = {f.name for f in fields(ReferenceCfg)}
    unknown = sorted(set(node) - keys)
    if unknown:
        raise ConfigError(f"scenario.reference.{unknown[0]}: a built-in reference has no such key (it has "
                          f"{', '.join(sorted(keys))}); a plug-in reference names its class with _target_: "
                          "module.Class")  # fmt: skip
    try:
        return OmegaConf.to_object(OmegaConf.merge(OmegaConf.structured(ReferenceCfg), node))
    except OmegaConfBaseException as exc:
        raise ConfigError(f"scenario.reference.{composition_message(exc)}") from exc


def normalize(cfg: Any) -> Any:
    """The configuration with every plug-in node typed and the reference typed (its default where missing)."""
    changes: dict[str, Any] = {"plant": _plugin("plant", cfg.plant, PluginPlantCfg)}
    ref = _reference(cfg.scenario.reference)
    changes["scenario"] = dataclasses.replace(cfg.scenario, reference=ref)
    if hasattr(cfg, "case"):
        changes["case"] = _plugin("case", cfg.case, PluginCaseCfg)
    return dataclasses.replace(cfg, **changes)


def resolve(cfg: RunOnlineConfig) -> RunOnlineConfig:
    """The plug-ins typed (`normalize`), and the run-level values left to the scenario (`duration`, `report_dt`)."""
    cfg = normalize(cfg)
    return dataclasses.replace(
        cfg,
        duration=cfg.duration if cfg.duration is not None else cfg.scenario.duration,
        report_dt=cfg.report_dt if cfg.report_dt is not None else cfg.scenario.report_dt,
    )


def controller_period(cfg: Any) -> float:
    """The case's `Ts`, else the plant's: the period a run controls at and its offline stage is identified at
    (train-offline's `case` is optional: none, or one without a period, leaves the plant's)."""
    case_ts = getattr(getattr(cfg, "case", None), "Ts", None)
    return case_ts if case_ts is not None else cfg.plant.Ts


def period_key(cfg: Any) -> str:
    """The key `controller_period` takes its value from (for messages)."""
    return "plant.Ts" if getattr(getattr(cfg, "case", None), "Ts", None) is None else "case.Ts"
