"""The configuration: typed schemas (`schema`, `offline_schema`), the nodes typed (`nodes`), range checks
(`checks`, by what they configure: `scenario_checks`, `case_checks`, `offline_checks`; their rules in `rules`),
the command line's side (`overrides`), and their registration with Hydra."""

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from ..records import dataset_path
from .checks import MAX_SEED, offline_folder, unused_keys, validate
from .nodes import controller_period, normalize, resolve
from .offline_checks import check_controller, check_model, check_poly
from .overrides import composition_message, given_unused, in_schema
from .rules import ConfigError
from .schema import (
    RESERVED,
    BuckCfg,
    Case1Cfg,
    Case2Cfg,
    Case3Cfg,
    CaseCfg,
    ColumnsCfg,
    ControllerCfg,
    DataCfg,
    EchoEstimateCfg,
    ExcitationCfg,
    ExportCfg,
    ExportConfig,
    LogCfg,
    ModelCfg,
    OfflineCfg,
    OnlineCfg,
    OracleCfg,
    PICfg,
    PlantCfg,
    PluginCaseCfg,
    PluginPlantCfg,
    PluginReferenceCfg,
    PolyCfg,
    ProgressCfg,
    PSOCfg,
    ReferenceCfg,
    RLOCfg,
    RunOnlineConfig,
    ScenarioCfg,
    StabilityCfg,
    StageCfg,
    TankCfg,
    TrainOfflineConfig,
    TsAnalysisConfig,
    ValidateModelConfig,
)

__all__ = [
    "MAX_SEED",
    "RESERVED",
    "BuckCfg",
    "Case1Cfg",
    "Case2Cfg",
    "Case3Cfg",
    "CaseCfg",
    "ColumnsCfg",
    "ConfigError",
    "ControllerCfg",
    "DataCfg",
    "EchoEstimateCfg",
    "ExcitationCfg",
    "ExportCfg",
    "ExportConfig",
    "LogCfg",
    "ModelCfg",
    "OfflineCfg",
    "OnlineCfg",
    "OracleCfg",
    "PICfg",
    "PSOCfg",
    "PlantCfg",
    "PluginCaseCfg",
    "PluginPlantCfg",
    "PluginReferenceCfg",
    "PolyCfg",
    "ProgressCfg",
    "RLOCfg",
    "ReferenceCfg",
    "RunOnlineConfig",
    "ScenarioCfg",
    "StabilityCfg",
    "StageCfg",
    "TankCfg",
    "TrainOfflineConfig",
    "TsAnalysisConfig",
    "ValidateModelConfig",
    "check_controller",
    "check_model",
    "check_poly",
    "composition_message",
    "controller_period",
    "given_unused",
    "in_schema",
    "normalize",
    "offline_folder",
    "register_configs",
    "resolve",
    "unused_keys",
    "validate",
]


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (the YAML files extend them)."""
    OmegaConf.register_new_resolver("dataset", lambda name: str(dataset_path(name)), replace=True)
    cs = ConfigStore.instance()
    cs.store(name="base_run_online", node=RunOnlineConfig)
    cs.store(name="base_train_offline", node=TrainOfflineConfig)
    cs.store(name="base_export_c", node=ExportConfig)
    cs.store(name="base_ts_analysis", node=TsAnalysisConfig)
    cs.store(name="base_validate_model", node=ValidateModelConfig)
    cs.store(group="plant", name="base_buck", node=BuckCfg)
    cs.store(group="plant", name="base_tank", node=TankCfg)
    cs.store(group="scenario", name="base_scenario", node=ScenarioCfg)
    cs.store(group="reference", name="base_reference", node=ReferenceCfg)  # pulled into the shipped scenarios
    cs.store(group="case", name="base_case1", node=Case1Cfg)
    cs.store(group="case", name="base_case2", node=Case2Cfg)
    cs.store(group="case", name="base_pi", node=PICfg)
    cs.store(group="case", name="base_oracle", node=OracleCfg)
    cs.store(group="case", name="base_case3", node=Case3Cfg)
