"""Composition through Hydra's compose API, schema errors, and range checks."""

import dataclasses

import pytest
from hydra import compose, initialize_config_module
from hydra.errors import ConfigCompositionException
from omegaconf import OmegaConf

import narmax_ctrl.cli  # noqa: F401  registers the schemas
from narmax_ctrl import build
from narmax_ctrl.config import BuckCfg, Case1Cfg, ConfigError, RunOnlineConfig, validate
from narmax_ctrl.experiment import case3
from narmax_ctrl.online import Case3Settings


def load(*overrides: str) -> RunOnlineConfig:
    with initialize_config_module(version_base="1.3", config_module="narmax_ctrl.conf"):
        cfg = compose("run_online", overrides=list(overrides))
    return OmegaConf.to_object(cfg)


def test_defaults_compose_to_typed_objects():
    c = load()
    assert isinstance(c, RunOnlineConfig) and isinstance(c.plant, BuckCfg)
    assert c.case.name == "case3" and c.scenario.name == "paper" and c.plant.Ts == 1e-4
    assert c.scenario.reference.amplitude == 12.0 and (c.scenario.u_min, c.scenario.u_max) == (-1.0, 1.0)


@pytest.mark.parametrize("scenario", ["paper", "physical"])
def test_every_case_and_scenario_composes(scenario):
    for case in ("case1", "case2", "case3", "pi", "oracle"):
        c = load(f"case={case}", f"scenario={scenario}")
        validate(c)
        assert c.case.name == case and c.scenario.name == scenario


def test_case1_config_builds_the_papers_controller():
    c = load("case=case1", "case.Ts=1e-5")
    assert isinstance(c.case, Case1Cfg) and c.case.Ts == 1e-5 and c.case.K2 == [-426.4969, -426.4969]
    ctrl = build.controller(c.case, 1e-5, (-1.0, 1.0))
    assert ctrl.K1[0] == (0.0476, 0.9348)


def test_case3_presets_match_their_settings():
    """`case=case3` is `Case3Settings()`, `case=case3_paper` is `Case3Settings.paper()`: one source of values."""
    for preset, expected in (("case3", Case3Settings()), ("case3_paper", Case3Settings.paper())):
        case = load(f"case={preset}").case
        for f in dataclasses.fields(Case3Settings):
            got = getattr(case, f.name)
            assert (tuple(got) if f.name == "b0_band" else got) == getattr(expected, f.name), (preset, f.name)


@pytest.mark.parametrize(
    "override,message",
    [("case.alpha_P=1.5", "case.alpha_P must lie in"), ("case.predictive=pid", "case.predictive must be one of"),
     ("case.b0_band=[2.0,3.0]", "case.b0_band must be"), ("case.leak=-1", "case.leak must be >= 0"),
     ("case.switch_s=true", "case.switch_s and theorem4 exclude each other"),
     ("case.teach=all", "case.teach must be one of")],
)  # fmt: skip
def test_case3_settings_are_checked_before_any_training(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message):
        case3(load(override, f"offline.cache_dir={tmp_path}"), tmp_path)
    assert not any(tmp_path.iterdir())  # nothing trained


@pytest.mark.parametrize("override", ["case.kpp=1", "plant.Tss=1e-4", "duraton=2"])
def test_unknown_key_is_a_composition_error(override):
    with pytest.raises(ConfigCompositionException, match=override.split("=")[0].split(".")[-1]):
        load("case=case1", override)


@pytest.mark.parametrize("override", ["plant.Ts=fast", "duration=long", "plant.delay=maybe"])
def test_wrong_type_is_a_composition_error(override):
    with pytest.raises(ConfigCompositionException, match=override.split("=")[0]):
        load("case=case1", override)


@pytest.mark.parametrize(
    "override,message",
    [
        ("plant.Ts=0", "plant.Ts must be > 0"),
        ("case.Ts=-1e-5", "case.Ts must be > 0"),
        ("duration=0", "duration must be > 0"),
        ("report_dt=-1", "report_dt must be > 0"),
        ("scenario.u_min=2", "scenario.u_min must be < scenario.u_max"),
        ("plant.history_dt=nan", "plant.history_dt must be a finite number"),
        ("log.tb_every=0", "log.tb_every must be >= 1"),
    ],
)
def test_out_of_range_values(override, message):
    with pytest.raises(ConfigError, match=message):
        validate(load("case=case1", override))


@pytest.mark.parametrize(
    "override,message",
    [
        ("plant.L=-1", "plant.L must be > 0"),
        ("plant.zeta=1.5", "plant.zeta must lie in"),
        ("plant.integrator=euler", "plant.integrator must be one of"),
        ("plant.delta_amp=7", "plant.delta_amp must be below R_nom"),
    ],
)
def test_component_checks_name_the_key(override, message):
    c = load("case=case1", override)
    with pytest.raises(ConfigError, match=message):
        build.plant(c.plant, c.plant.Ts, 0)


def test_reference_errors_name_the_key(tmp_path):
    c = load("case=case1", "scenario.reference.kind=file", f"scenario.reference.file={tmp_path}/none.csv")
    with pytest.raises(ConfigError, match="scenario.reference: reference file not found"):
        build.reference(c.scenario.reference)
    c = load("case=case1", "scenario.reference.kind=wave")
    with pytest.raises(ConfigError, match="scenario.reference.kind must be one of"):
        build.reference(c.scenario.reference)
