"""The configuration: typed schemas (`schema`), range checks (`checks`), and their registration with Hydra."""

from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from ..records import dataset_path
from .checks import (
    MAX_SEED,
    ConfigError,
    check_poly,
    composition_message,
    given_unused,
    in_schema,
    normalize,
    offline_folder,
    resolve,
    unused_keys,
    validate,
    validate_data,
)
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
    OnlineCfg,
    OracleCfg,
    PICfg,
    PlantCfg,
    PluginCaseCfg,
    PluginPlantCfg,
    PluginReferenceCfg,
    PolyCfg,
    PSOCfg,
    ReferenceCfg,
    RLOCfg,
    RunOnlineConfig,
    ScenarioCfg,
    StabilityCfg,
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
    "OnlineCfg",
    "OracleCfg",
    "PICfg",
    "PSOCfg",
    "PlantCfg",
    "PluginCaseCfg",
    "PluginPlantCfg",
    "PluginReferenceCfg",
    "PolyCfg",
    "RLOCfg",
    "ReferenceCfg",
    "RunOnlineConfig",
    "ScenarioCfg",
    "StabilityCfg",
    "TankCfg",
    "TrainOfflineConfig",
    "TsAnalysisConfig",
    "ValidateModelConfig",
    "check_poly",
    "composition_message",
    "given_unused",
    "in_schema",
    "normalize",
    "offline_folder",
    "register_configs",
    "resolve",
    "unused_keys",
    "validate",
    "validate_data",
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
