"""Typed configuration schemas (Hydra structured configs) and their range checks.

The YAML files under `configs/` fill these dataclasses; a mistyped key or a
wrong type is rejected by Hydra while composing, and `validate` rejects
out-of-range values with one line that names the key. Library code receives
the dataclass instances (`OmegaConf.to_object`), never an OmegaConf node.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, is_dataclass
from typing import Any

from omegaconf import MISSING

from .controllers.case1 import PAPER_K1, PAPER_K2
from .plants.buck import BuckParams


class ConfigError(ValueError):
    """A configuration value is out of its allowed range."""


def _require(ok: bool, key: str, rule: str, value: Any) -> None:
    if not ok:
        raise ConfigError(f"{key} must be {rule} (got {value!r})")


# -- plant --------------------------------------------------------------------------
@dataclass
class PlantCfg:
    name: str = MISSING
    #: sampling period every case uses unless `case.Ts` overrides it [s]
    Ts: float = 1e-4


@dataclass
class BuckCfg(PlantCfg):
    """`narmax_ctrl.plants.BuckConverter`; circuit values from Section 2 of the paper."""

    name: str = "buck"
    integrator: str = "zoh"  # zoh | solve_ivp
    uncertainty: bool = True  # Delta(t) on the load
    delay: bool = True  # the zeta v_o(t - tau) term
    noise_std: float = 0.0  # measurement noise on v_o [V]
    x0: list[float] = field(default_factory=lambda: [0.0, 0.0])
    #: spacing of the plant's internal output history (accuracy of the delayed term)
    history_dt: float = 2.5e-5
    delay_rtol: float = 1e-9
    L: float = BuckParams.L
    C: float = BuckParams.C
    R_nom: float = BuckParams.R_nom
    R_L: float = BuckParams.R_L
    R_C: float = BuckParams.R_C
    R_M: float = BuckParams.R_M
    V_in: float = BuckParams.V_in
    V_D: float = BuckParams.V_D
    delta_amp: float = BuckParams.delta_amp
    delta_period: float = BuckParams.delta_period
    zeta: float = BuckParams.zeta
    tau0: float = BuckParams.tau0
    tau_omega: float = BuckParams.tau_omega


# -- scenario ----------------------------------------------------------------------
@dataclass
class ReferenceCfg:
    kind: str = "sine"  # sine | step | table | file
    amplitude: float = 12.0
    omega: float = 30.0
    offset: float = 0.0
    phase: float = 0.0
    step_initial: float = 0.0
    step_final: float = 12.0
    step_time: float = 0.0
    table_t: list[float] = field(default_factory=list)
    table_r: list[float] = field(default_factory=list)
    file: str | None = None  # CSV with columns t, r


@dataclass
class ScenarioCfg:
    name: str = "paper"
    u_min: float = -1.0
    u_max: float = 1.0
    reference: ReferenceCfg = field(default_factory=ReferenceCfg)


# -- cases ---------------------------------------------------------------------------
@dataclass
class CaseCfg:
    name: str = MISSING
    #: controller period [s]; None means `plant.Ts`
    Ts: float | None = None


@dataclass
class Case1Cfg(CaseCfg):
    """Eq. (38): two-rule T-S state feedback with integral term."""

    name: str = "case1"
    K1: list[list[float]] = field(default_factory=lambda: [list(row) for row in PAPER_K1])
    K2: list[float] = field(default_factory=lambda: list(PAPER_K2))
    premise: str = "v_C"  # i_L | v_C | y
    premise_lo: float = -30.0
    premise_hi: float = 30.0


@dataclass
class Case3Cfg(CaseCfg):
    """The paper's two-stage adaptive predictive controller (online stage to come)."""

    name: str = "case3"


# -- logging and the run ---------------------------------------------------------------
@dataclass
class LogCfg:
    tensorboard: bool = True
    tb_every: int = 100  # reporting samples between TensorBoard points
    figures: bool = True
    progress: bool = True  # progress bar (only shown on a terminal)


@dataclass
class RunOnlineConfig:
    plant: PlantCfg = MISSING
    scenario: ScenarioCfg = MISSING
    case: CaseCfg = MISSING
    duration: float = 1.0  # simulated time [s]
    report_dt: float = 1e-4  # grid of every metric and saved trajectory [s]
    seed: int = 0
    #: |y| beyond this counts as divergence [V]
    y_bound: float = 500.0
    #: metrics skip the first reference period; None: the reference's own period (0 if aperiodic)
    settle_s: float | None = None
    log: LogCfg = field(default_factory=LogCfg)


@dataclass
class TrainOfflineConfig:
    plant: PlantCfg = MISSING
    scenario: ScenarioCfg = MISSING
    seed: int = 0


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


def validate(cfg: RunOnlineConfig | TrainOfflineConfig) -> None:
    """Raise `ConfigError` on the first out-of-range value."""
    _check_finite(cfg, "")
    _require(cfg.plant.Ts > 0, "plant.Ts", "> 0", cfg.plant.Ts)
    _require(
        cfg.scenario.u_min < cfg.scenario.u_max,
        "scenario.u_min",
        f"< scenario.u_max = {cfg.scenario.u_max}",
        cfg.scenario.u_min,
    )
    if isinstance(cfg, RunOnlineConfig):
        _require(cfg.case.Ts is None or cfg.case.Ts > 0, "case.Ts", "> 0 (or null for plant.Ts)", cfg.case.Ts)
        _require(cfg.duration > 0, "duration", "> 0", cfg.duration)
        _require(cfg.report_dt > 0, "report_dt", "> 0", cfg.report_dt)
        _require(cfg.y_bound > 0, "y_bound", "> 0", cfg.y_bound)
        _require(cfg.settle_s is None or cfg.settle_s >= 0, "settle_s", ">= 0 (or null)", cfg.settle_s)
        _require(cfg.log.tb_every >= 1, "log.tb_every", ">= 1", cfg.log.tb_every)


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (the YAML files extend them)."""
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    cs.store(name="base_run_online", node=RunOnlineConfig)
    cs.store(name="base_train_offline", node=TrainOfflineConfig)
    cs.store(group="plant", name="base_buck", node=BuckCfg)
    cs.store(group="scenario", name="base_scenario", node=ScenarioCfg)
    cs.store(group="case", name="base_case1", node=Case1Cfg)
    cs.store(group="case", name="base_case3", node=Case3Cfg)
