"""Range checks of a composed configuration, and the plug-in nodes typed.

Library code receives the dataclass instances (`OmegaConf.to_object`), never an OmegaConf node;
`validate` rejects an out-of-range value with one line that names the key.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import fields, is_dataclass
from typing import Any

from omegaconf.errors import OmegaConfBaseException

from .schema import (
    DataCfg,
    PluginCaseCfg,
    PluginPlantCfg,
    PluginReferenceCfg,
    ReferenceCfg,
    RunOnlineConfig,
    TrainOfflineConfig,
)


class ConfigError(ValueError):
    """A configuration value is out of its allowed range."""


def composition_message(exc: BaseException) -> str:
    """A Hydra or OmegaConf composition error as one line: the key, what is wrong, what is available."""
    src = exc if isinstance(exc, OmegaConfBaseException) else exc.__cause__
    if isinstance(src, OmegaConfBaseException) and src.full_key and src.msg:
        return f"{src.full_key}: {src.msg.splitlines()[0]}"
    options = [o for o in getattr(exc, "options", None) or [] if not o.startswith("base_")]
    parts = [ln.strip().rstrip(".") for ln in str(exc).splitlines() if ln.strip() and not ln.startswith("See https")]
    line = ": ".join(parts[: 1 if options else 2]) or type(exc).__name__
    if options:
        line += f" (available: {', '.join(options)})"
    elif line.startswith("Error parsing override"):
        line += " (write key=value)"
    return line


def _require(ok: bool, key: str, rule: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key} must be {rule} (got {value!r})")


# -- validation ----------------------------------------------------------------------------
# Values that belong to one component (plant parameters, controller gains,
# reference shape) are checked by that component's constructor; the builders
# in `experiment.py` prefix its message with the config group. Here: the
# run-level values, and that every number is finite.


def _check_finite(node: Any, prefix: str) -> None:
    """Every float in the tree is finite."""
    for f in fields(node):
        value, key = getattr(node, f.name), f"{prefix}{f.name}"
        if is_dataclass(value):
            _check_finite(value, key + ".")
        elif isinstance(value, float):
            _require(math.isfinite(value), key, "a finite number", value)
        elif isinstance(value, list):
            flat = [v for row in value for v in (row if isinstance(row, list) else [row])]
            _require(all(math.isfinite(v) for v in flat if isinstance(v, float)), key, "finite numbers", value)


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
        _require("Ts" in common, "plant.Ts", "given in a plug-in plant's YAML (its sampling period [s])", None)
    return cls(_target_=target, kwargs=d, **common)


def normalize(cfg: Any) -> Any:
    """The configuration with every plug-in node typed and a missing reference set to its default."""
    changes: dict[str, Any] = {"plant": _plugin("plant", cfg.plant, PluginPlantCfg)}
    ref = cfg.scenario.reference
    ref = ReferenceCfg() if ref is None else _plugin("scenario.reference", ref, PluginReferenceCfg)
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


#: seeds are handed to NumPy, torch and numba, which take unsigned 32-bit values
MAX_SEED = 2**32 - 1


def validate_data(d: DataCfg) -> None:
    """The record-file settings (`data.path`, `data.Ts`, `data.min_samples`)."""
    _check_finite(d, "data.")
    _require(d.Ts is None or d.Ts > 0, "data.Ts", "> 0 (or null: from the time column)", d.Ts)
    _require(d.min_samples >= 3, "data.min_samples", ">= 3", d.min_samples)


def _validate_offline_inputs(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """The data and lag settings both commands share (the offline stage is trained by either)."""
    d, n = cfg.data, cfg.excitation.n_samples
    validate_data(d)
    _require(d.batch_size >= 1, "data.batch_size", ">= 1", d.batch_size)
    _require(d.y_tol_frac >= 0, "data.y_tol_frac", ">= 0", d.y_tol_frac)
    _require(d.u_tol >= 0, "data.u_tol", ">= 0", d.u_tol)
    _require(len(d.split) == 3 and all(f > 0 for f in d.split) and abs(sum(d.split) - 1) < 1e-9, "data.split",
             "three positive fractions (train, validation, test) that sum to 1", d.split)  # fmt: skip
    _require(n >= 100, "excitation.n_samples", ">= 100", n)
    if d.path:  # the records' lengths are checked when they are read
        return
    part = int(n * min(d.split))
    lags = {"model.u_lags": max(cfg.model.u_lags, default=0), "model.y_lags": max(cfg.model.y_lags, default=0),
            "controller.p": cfg.controller.p, "controller.q": cfg.controller.q}  # fmt: skip
    key, longest = max(lags.items(), key=lambda kv: kv[1])
    _require(longest < part // 2, key, f"a lag below half the smallest data part ({part} samples of "
             f"excitation.n_samples = {n} x data.split)", longest)  # fmt: skip


def validate(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """Raise `ConfigError` on the first out-of-range value."""
    cfg = normalize(cfg)
    _check_finite(cfg, "")
    _require(isinstance(cfg.seed, int) and 0 <= cfg.seed <= MAX_SEED, "seed", f"an integer in [0, {MAX_SEED}]",
             cfg.seed)  # fmt: skip
    _require(cfg.plant.Ts > 0, "plant.Ts", "> 0", cfg.plant.Ts)
    for key in ("load_step", "vin_step"):
        step = getattr(cfg.scenario, key)
        _require(step is None or (len(step) == 2 and step[0] >= 0 and step[1] > 0), f"scenario.{key}",
                 "[time >= 0, value > 0] or null", step)  # fmt: skip
    _validate_offline_inputs(cfg)
    _require(bool(cfg.cache_dir.strip()), "cache_dir", "a folder (empty would write into the working directory)",
             cfg.cache_dir)  # fmt: skip
    _require(
        cfg.scenario.u_min < cfg.scenario.u_max,
        "scenario.u_min",
        f"< scenario.u_max = {cfg.scenario.u_max}",
        cfg.scenario.u_min,
    )
    if isinstance(cfg, RunOnlineConfig):
        _require(cfg.case.Ts is None or cfg.case.Ts > 0, "case.Ts", "> 0 (or null for plant.Ts)", cfg.case.Ts)
        cfg = resolve(cfg)
        _require(cfg.duration > 0, "duration", "> 0", cfg.duration)
        _require(cfg.report_dt > 0, "report_dt", "> 0", cfg.report_dt)
        _require(cfg.y_bound > 0, "y_bound", "> 0", cfg.y_bound)
        _require(cfg.settle_s is None or cfg.settle_s >= 0, "settle_s", ">= 0 (or null)", cfg.settle_s)
        _require(cfg.settle_s is None or cfg.settle_s < cfg.duration, "settle_s",
                 f"< duration = {cfg.duration:g} s (the metrics are taken after settle_s)", cfg.settle_s)  # fmt: skip
        _require(cfg.log.tb_every >= 1, "log.tb_every", ">= 1", cfg.log.tb_every)
        _require(cfg.online.backend in ("python", "c"), "online.backend", "'python' or 'c'", cfg.online.backend)
        _require(cfg.online.c_dtype in ("double", "float"), "online.c_dtype", "'double' or 'float'",
                 cfg.online.c_dtype)  # fmt: skip
